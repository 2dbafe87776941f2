"""The ROS-free core: model, transforms, filters, estimator, control law, reference, simulator.

Nothing in this package imports rclpy; the nodes in :mod:`crane_adaptive.nodes` wrap it.
"""
