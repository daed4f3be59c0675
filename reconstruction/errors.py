"""Errors raised by the reconstruction: bad grids, images, cameras or options."""

from analysis.errors import SignalInputError
from foundation.errors import CtcError


class ReconstructionError(CtcError):
    """The reconstruction cannot run with the given grid, images, cameras or options.

    The message names the offending input, its value and what is allowed.
    """


class ReconstructionInputError(ReconstructionError, SignalInputError):
    """An input array (pressure, frames, image) is unusable (the message names it and what is allowed)."""
