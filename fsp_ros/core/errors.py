"""Exceptions raised by the ROS-free core. Each message names the field and the bad value."""


class FspError(Exception):
    """Base class of every error raised by fsp_ros."""


class ConfigError(FspError, ValueError):
    """A platform description or parameter value is invalid."""


class PoseError(FspError, ValueError):
    """A pose (or a batch of poses) is malformed or cannot be reached."""


class LegLengthError(FspError, ValueError):
    """Leg lengths are malformed (wrong count, non-finite, non-positive)."""


class ModelFileError(FspError, ValueError):
    """A saved forward-kinematics model is missing, corrupt, unsafe or for another platform."""
