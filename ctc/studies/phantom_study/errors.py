"""Errors of the phantom study."""

from reconstruction.errors import ReconstructionError


class StudyError(ReconstructionError):
    """The phantom study cannot run as configured (the message names the study and the cause)."""
