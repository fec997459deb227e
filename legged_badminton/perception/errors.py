"""Typed errors of the perception module (subclasses of the package's InputError / ConfigError)."""

from legged_badminton.errors import ConfigError, InputError


class PerceptionInputError(InputError):
    """A measurement, timestamp, pose or image given to the perception module is malformed."""


class PoseError(PerceptionInputError):
    """A pose is not a valid rigid transform (non-finite, or the quaternion is far from unit norm)."""


class TimestampError(PerceptionInputError):
    """A timestamp is not finite or does not increase."""


class ImageError(PerceptionInputError):
    """An image is empty, of the wrong shape or dtype, or the stereo pair does not match."""


class CalibrationFileError(PerceptionInputError):
    """A calibration-record file is missing, unreadable or lacks a field."""


class PerceptionConfigError(ConfigError):
    """A perception parameter is out of range."""


__all__ = [
    "PerceptionInputError",
    "PoseError",
    "TimestampError",
    "ImageError",
    "CalibrationFileError",
    "PerceptionConfigError",
]
