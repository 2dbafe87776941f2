"""
ROS 2 MCAP recordings on the mcap library, as rosbag2 writes them; reading and replaying them.

No rclpy here (a recording is written and read without ROS). It may import the core, the codec
and the topic names; not the nodes, the study or the CLI (import-linter contracts).
"""
