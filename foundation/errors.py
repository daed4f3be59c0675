"""Exception hierarchy shared by every layer.

Anything derived from :class:`CtcError` is a user-facing condition (bad input, a device that answers
wrongly, a refused unsafe action): the CLI prints its message on one line and exits non-zero, never a
traceback.
"""


class CtcError(Exception):
    """Base class of every error that the CLI reports as one line."""


class ConfigError(CtcError):
    """A configuration file (rig, campaign, study) is missing, unreadable or invalid."""


class RunFileError(CtcError):
    """A run file cannot be written or read as the run-file format defines."""


class SafetyError(CtcError):
    """An action was refused because it would break a safety rule."""


class UsageError(CtcError):
    """A command-line argument is missing or has a value that is not allowed."""
