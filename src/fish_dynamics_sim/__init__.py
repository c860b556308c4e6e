"""The N-link hydrodynamic fish of the paper's section III: model, integrator, offline tools + the sim node.

The core modules never import rclpy; :mod:`fish_dynamics_sim.node` is the ROS wrapper.
"""
