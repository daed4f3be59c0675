"""Errors of the campaign pipeline (all :class:`~foundation.errors.CtcError`: one line, exit 2 in the CLI)."""

from foundation.errors import CtcError


class PipelineError(CtcError):
    """The campaign cannot be processed as asked (the message names the input, value and what is allowed)."""


class ViewSkipped(PipelineError):
    """One view cannot be used; the pipeline reports it and goes on with the others."""
