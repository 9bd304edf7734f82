"""Exceptions raised by the ROS-free core. Each message names the field and the bad value."""

from collections.abc import Sized


class FspError(Exception):
    """Base class of every error raised by fsp_ros."""


class ConfigError(FspError, ValueError):
    """A platform description or parameter value is invalid."""


class PoseError(FspError, ValueError):
    """A pose (or a batch of poses) is malformed or cannot be reached."""


class TrajectoryError(FspError, ValueError):
    """A timed trajectory or a twist is malformed (shapes, non-finite values, times, too many points, too long)."""


class LegLengthError(FspError, ValueError):
    """Leg lengths are malformed (wrong count, non-finite, non-positive)."""


class ModelFileError(FspError, ValueError):
    """A saved forward-kinematics model is missing, corrupt, unsafe or for another platform."""


def length_of(value: object) -> int | None:
    """``len(value)`` of a sized value, None for anything else (a scalar, a 0-d array, an iterator):
    the shape check of a value before it is converted."""
    if not isinstance(value, Sized):
        return None
    try:
        return len(value)
    except TypeError:  # a 0-d array
        return None


#: Longest text of a value echoed in a message (characters), however long the value is.
MAX_ECHO = 80


def echo(value: object, limit: int = MAX_ECHO) -> str:
    """``repr(value)`` cut to about ``limit`` characters, saying how long the value was.

    Strings and sequences are cut before ``repr`` runs, so a 10 MB input costs no 10 MB copy.
    """
    if isinstance(value, (str, bytes)) and len(value) > limit:
        return f"{value[:limit]!r}... ({len(value)} characters)"
    if isinstance(value, (list, tuple)) and len(value) > 8:
        head = ", ".join(echo(item, limit // 4) for item in value[:4])
        return f"[{head}, ...] ({len(value)} items)"
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"
