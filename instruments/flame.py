"""Flame detection: the simulated rig's igniter and flame state over the simulator link.

This is the ``sim`` backend of the flame monitor (rig file ``[flame_monitor]``, ``docs/safety.md``);
the others are a detector on a DAQ input (:mod:`instruments.flame_daq`) and the combustion noise in the
pressures (:mod:`instruments.flame_acoustic`). A rig without any lets the operator light the flame and
confirm it. The simulated rig answers ``rig.ignite -> {lit}`` and ``rig.state -> {flame_lit, ...}`` on
its simulator link.
"""

from __future__ import annotations

from foundation.errors import CtcError
from foundation.simlink import SimLinkClient, SimLinkError


class FlameSensorError(CtcError):
    """The flame sensor could not be read."""


class SimLinkFlameSensor:
    """Igniter and flame state of a simulated rig (``rig.ignite``, ``rig.state``)."""

    def __init__(self, client: SimLinkClient) -> None:
        self.client = client

    @classmethod
    def connect(cls, address: str, timeout_s: float = 2.0) -> SimLinkFlameSensor:
        host, _, port = address.rpartition(":")
        try:
            return cls(SimLinkClient(host, int(port), timeout_s=timeout_s))
        except (OSError, ValueError) as exc:
            raise FlameSensorError(
                f"flame sensor: cannot reach the simulator link {address!r}: {exc}"
            ) from None

    def _call(self, method: str) -> dict:
        try:
            return self.client.call(method)[0]
        except SimLinkError as exc:
            raise FlameSensorError(f"flame sensor ({method}): {exc}") from None

    def ignite(self) -> bool | None:
        return bool(self._call("rig.ignite")["lit"])

    def flame_lit(self) -> bool | None:
        return bool(self._call("rig.state")["flame_lit"])

    def close(self) -> None:
        self.client.close()
