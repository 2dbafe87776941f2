"""ROS 2 MCAP recordings on the mcap library, as rosbag2 writes them."""
