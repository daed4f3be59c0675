"""Digital output lines (:class:`instruments.protocols.DigitalLine`): what the fuel solenoid's heartbeat writes.

Backends (``solenoid.backend``): ``sim``, :class:`SimLinkDigitalLine`, drives the simulated relay of
``ctc sim serve`` through the simulator link (method ``digital.write``); ``nidaqmx`` opens the line in
its own DAQmx task (:class:`instruments.daq.nidaqmx_backend.NidaqmxDigitalLine`, same two methods).
"""

from __future__ import annotations

from collections.abc import Callable

from foundation.config import RigConfig
from foundation.errors import ConfigError, CtcError
from foundation.simlink import SimLinkClient, SimLinkError
from instruments.protocols import DigitalLine


class DigitalLineError(CtcError):
    """A digital output could not be written."""


class SimLinkDigitalLine:
    """A simulated line reached over the simulator link (``digital.write {line, level}``)."""

    def __init__(self, client: SimLinkClient, name: str, owns_client: bool = True) -> None:
        self.client = client
        self.name = name
        self._owns_client = owns_client

    @classmethod
    def connect(cls, address: str, name: str, timeout_s: float = 2.0) -> SimLinkDigitalLine:
        """Open a line on the simulator link at ``address`` (``"host:port"``)."""
        host, _, port = address.rpartition(":")
        try:
            client = SimLinkClient(host, int(port), timeout_s=timeout_s)
        except (OSError, ValueError) as exc:
            raise DigitalLineError(
                f"digital line {name!r}: cannot reach the simulator link {address!r}: {exc}"
            ) from None
        return cls(client, name)

    def write(self, level: bool) -> None:
        try:
            self.client.call("digital.write", {"line": self.name, "level": bool(level)})
        except (SimLinkError, OSError, ValueError) as exc:  # ValueError: the link's file was closed
            raise DigitalLineError(f"digital line {self.name!r}: {exc}") from None

    def close(self) -> None:
        if self._owns_client:
            self.client.close()


def _sim_line(rig: RigConfig) -> DigitalLine:
    if rig.sim is None or rig.sim.link.startswith("sim://"):
        raise ConfigError(
            "solenoid.backend = 'sim' needs a running simulator: use --sim, or the rig file written by "
            "`ctc sim serve --write-rig` (its sim.link names the simulator link)"
        )
    return SimLinkDigitalLine.connect(rig.sim.link, rig.solenoid.line)


def _nidaqmx_line(rig: RigConfig) -> DigitalLine:
    from instruments.daq.nidaqmx_backend import open_digital_line  # nidaqmx is an optional extra

    return open_digital_line(rig.solenoid.line)


LINE_BACKENDS: dict[str, Callable[[RigConfig], DigitalLine]] = {"sim": _sim_line, "nidaqmx": _nidaqmx_line}
"""How to open the solenoid's heartbeat line per ``solenoid.backend`` (every value the schema allows)."""


def open_solenoid_line(rig: RigConfig) -> DigitalLine:
    """The heartbeat line of the rig's fuel solenoid."""
    try:
        opener = LINE_BACKENDS[rig.solenoid.backend]
    except KeyError:
        raise ConfigError(
            f"solenoid.backend = {rig.solenoid.backend!r}: no digital-line backend installed "
            f"(available: {', '.join(LINE_BACKENDS)})"
        ) from None
    return opener(rig)
