"""Errors of the reconstruction layer (user-facing: the CLI prints them as one line)."""

from ctc.errors import CtcError


class ReconstructionError(CtcError):
    """Reconstruction inputs or results are inconsistent."""


class ReconstructionInputError(ReconstructionError, ValueError):
    """An input array, camera or grid is unusable (the message names it and what is allowed)."""
