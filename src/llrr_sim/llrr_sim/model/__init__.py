"""The plant model of the LLRR: numpy/scipy only, no ROS."""
