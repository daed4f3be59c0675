"""Errors of the signal analysis: a pressure record, frame times or bin indices that cannot be analysed."""

from foundation.errors import CtcError


class SignalInputError(CtcError, ValueError):
    """An input signal is unusable (the message names it, its value and what is allowed)."""
