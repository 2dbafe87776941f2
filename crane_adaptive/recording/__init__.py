"""Fast, numpy-vectorised recording of fixed-size ROS 2 messages to MCAP files."""
