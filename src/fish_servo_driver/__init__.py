"""The servo driver: board protocols, calibration, a serial transport and a board emulator.

Everything here but :mod:`fish_servo_driver.node` is free of rclpy.
"""
