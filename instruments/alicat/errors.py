"""Typed errors of the Alicat drivers; each names the unit and the command."""

from __future__ import annotations

from foundation.errors import CtcError


class AlicatError(CtcError):
    """Something went wrong talking to an Alicat unit."""

    def __init__(self, message: str, unit: str = "", command: str = "") -> None:
        self.unit = unit
        self.command = command
        where = f"Alicat unit {unit}" if unit else "Alicat"
        what = f" command {command!r}" if command else " poll" if unit else ""
        super().__init__(f"{where}{what}: {message}")


class AlicatTimeoutError(AlicatError):
    """No (complete) reply within the timeout, after every retry."""


class AlicatRejectedError(AlicatError):
    """The unit answered ``?``: it does not accept the command or its argument."""


class AlicatGarbledError(AlicatError):
    """The reply could not be parsed (noise on the line, wrong baud, two programs on one port)."""


class AlicatWrongUnitError(AlicatError):
    """Only replies carrying another unit's ID arrived (a bus conflict or a stale reply)."""


class AlicatUnsupportedError(AlicatError):
    """The command does not exist for this unit (a meter's setpoint, ``LS`` on old firmware)."""


class AlicatRefusedError(AlicatError):
    """The driver refused to send the command (an out-of-range value, a tare with gas flowing)."""
