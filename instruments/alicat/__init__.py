"""Alicat mass flow controllers and meters.

Layers, each in its own module: :mod:`.transport` (a locked serial port shared by the units of one
bus) -> :mod:`.protocol` (framing: CR, NUL stripping, draining, timeouts, bounded retries, the reply's
unit check) -> :mod:`.frame` (parsing data frames and other replies of every firmware dialect) ->
:mod:`.device` (:class:`AlicatMFC`, the ASCII serial device) and :mod:`.modbus`
(:class:`AlicatModbusMFC`, the same interface over Modbus RTU/TCP). :mod:`.factory` opens a unit
from its rig-config entry.
"""

from instruments.alicat.device import AlicatMFC
from instruments.alicat.errors import (
    AlicatError,
    AlicatGarbledError,
    AlicatRefusedError,
    AlicatRejectedError,
    AlicatTimeoutError,
    AlicatUnsupportedError,
    AlicatWrongUnitError,
)
from instruments.alicat.modbus import AlicatModbusMFC

__all__ = [
    "AlicatError",
    "AlicatGarbledError",
    "AlicatMFC",
    "AlicatModbusMFC",
    "AlicatRefusedError",
    "AlicatRejectedError",
    "AlicatTimeoutError",
    "AlicatUnsupportedError",
    "AlicatWrongUnitError",
]
