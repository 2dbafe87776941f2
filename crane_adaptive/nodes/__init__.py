"""The ROS 2 layer: thin rclpy nodes around the core, the recorder and the bringup."""
