"""The N-link hydrodynamic fish of section III: model, integrator, offline tools, sim node.

The core modules never import rclpy; :mod:`fish_dynamics_sim.node` is the ROS wrapper.
"""
