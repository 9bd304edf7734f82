"""The ROS-free core: the platform model and every decision about it, numpy only (SI units)."""
