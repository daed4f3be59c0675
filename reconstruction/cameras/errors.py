"""Errors of camera models and calibration (user-facing: each is a :class:`foundation.errors.CtcError`)."""

from foundation.errors import CtcError


class CalibrationError(CtcError):
    """A camera model cannot be fitted: too few dots, a rank-deficient design, an unusable image."""


class CameraFileError(CtcError):
    """A stored camera (JSON file, HDF5 group) cannot be read as a known camera model."""
