"""The camera tracker: the head pose from two coloured markers in overhead frames.

Everything here but :mod:`fish_tracker.node` is free of rclpy and of the simulator.
"""
