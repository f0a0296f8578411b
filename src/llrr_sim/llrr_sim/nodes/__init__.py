"""ROS 2 nodes of the digital twin: plant, recorder, replayer."""
