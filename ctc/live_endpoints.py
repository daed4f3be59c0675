"""Turning the chosen rig into live endpoints: the one place that knows a rig may be simulated.

A rig whose endpoints start with ``sim://`` (the embedded default simulated rig, ``--sim``) needs the
simulator running in this process: :func:`live_rig` starts it for the duration of a command and yields
the rig with live endpoints. A rig file written by ``ctc sim serve --write-rig`` already points at
live endpoints and is used as is, like a real rig.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from foundation.clock import Clock, ScaledClock, SystemClock
from foundation.config import RigConfig


def needs_embedded_sim(rig: RigConfig) -> bool:
    """True when some endpoint of ``rig`` is ``sim://...`` (served in-process)."""

    def walk(value: Any) -> bool:
        if isinstance(value, str):
            return value.startswith("sim://")
        if isinstance(value, dict):
            return any(walk(v) for v in value.values())
        if isinstance(value, list | tuple):
            return any(walk(v) for v in value)
        return False

    return rig.is_simulated and walk(rig.model_dump(mode="json"))


def rig_clock(rig: RigConfig) -> Clock:
    """The clock procedures use with ``rig``: scaled simulated time for a simulated rig, else real time."""
    return ScaledClock(rig.sim.clock_speed) if rig.sim is not None else SystemClock()


@contextmanager
def live_rig(rig: RigConfig, clock: Clock | None = None) -> Iterator[RigConfig]:
    """``rig`` with live endpoints, starting the in-process simulator when it needs one."""
    if not needs_embedded_sim(rig):
        yield rig
        return
    from sim.serve import running_sim_rig

    with running_sim_rig(rig, clock) as (live, _model):
        yield live
