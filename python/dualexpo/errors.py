"""The exceptions dualexpo raises. Each message names the argument, what was expected and what came."""

__all__ = [
    "DualExpoError",
    "ShapeError",
    "InvalidValueError",
    "DTypeError",
    "WeightsError",
    "DataFormatError",
    "CameraError",
]


class DualExpoError(Exception):
    """Base of every error dualexpo raises on bad input."""


class ShapeError(DualExpoError, ValueError):
    """An array had the wrong number of dimensions, channels or size (or was empty)."""


class InvalidValueError(DualExpoError, ValueError):
    """A parameter or pixel value was outside its range, NaN or infinite."""


class DTypeError(DualExpoError, TypeError):
    """An argument had the wrong type or dtype."""


class WeightsError(DualExpoError, ValueError):
    """A weights or checkpoint file was missing, damaged or of another model."""


class DataFormatError(DualExpoError, ValueError):
    """A data file is missing, truncated or not what its name says."""


class CameraError(DualExpoError, RuntimeError):
    """A camera could not be opened, configured or read (not found, disconnected, timed out)."""
