"""LLRR digital twin: plant model, offline simulator, ROS 2 nodes and bag tools."""
