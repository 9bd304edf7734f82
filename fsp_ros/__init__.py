"""fsp_ros: kinematics, piezo compensation and ROS 2 nodes for a flexible Stewart platform."""

__version__ = "0.1.0"
