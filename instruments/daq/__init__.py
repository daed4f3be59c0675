"""Pressure DAQ: the interface (:mod:`.base`) and its backends (NI-DAQmx, simulator link)."""

from foundation.config.pressure import Daq
from instruments.daq.base import (
    DaqError,
    DaqOverrunError,
    DaqTimeoutError,
    DaqTiming,
    DaqUnavailableError,
)
from instruments.protocols import PressureDaq

__all__ = [
    "DaqError",
    "DaqOverrunError",
    "DaqTimeoutError",
    "DaqTiming",
    "DaqUnavailableError",
    "open_daq",
]


def open_daq(daq: Daq) -> PressureDaq:
    """The backend the rig's ``daq`` section names: NI-DAQmx on ``daq.device``, or the simulator link
    at ``daq.endpoint`` (``host:port``; a ``sim://`` endpoint is resolved by the CLI layer first)."""
    if daq.backend == "nidaqmx":
        from instruments.daq.nidaqmx_backend import NidaqmxDaq

        return NidaqmxDaq(daq.device)
    host, sep, port = daq.endpoint.rpartition(":")
    if daq.endpoint.startswith("sim://") or not sep or not port.isdigit():
        raise DaqError(
            f"daq.endpoint = {daq.endpoint!r}: backend 'sim' needs a live 'host:port' "
            "(ctc sim serve --write-rig writes one)"
        )
    from instruments.daq.simlink_backend import SimLinkDaq

    return SimLinkDaq.connect(host, int(port))
