"""Pressure DAQ: the interface (:mod:`.base`) and its backends (NI-DAQmx, simulator link)."""

from instruments.daq.base import (
    DaqError,
    DaqOverrunError,
    DaqTimeoutError,
    DaqTiming,
    DaqUnavailableError,
    DigitalOutput,
    PressureDaq,
)

__all__ = [
    "DaqError",
    "DaqOverrunError",
    "DaqTimeoutError",
    "DaqTiming",
    "DaqUnavailableError",
    "DigitalOutput",
    "PressureDaq",
]
