"""What the flame-safety tests measure on the simulated rig: the intervals when fuel flowed unburnt.

Fuel counts as flowing from the moment it is commanded on at the rig (a fuel setpoint above zero with the
solenoid's relay energised) until it is shut off at a valve (setpoint zero taken by the unit, or the relay
dropped out); unburnt while the flame is out. The intervals come from the rig model's own records
(fuel setpoints taken, relay switches, flame changes), so nothing is sampled and nothing is missed.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Unburnt:
    """One interval of unburnt fuel: why it began (``ignition`` or ``flameout``) and how long it lasted."""

    start_s: float
    end_s: float
    cause: str

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s


def unburnt_intervals(model, since_s: float = float("-inf"), until_s: float | None = None) -> list[Unburnt]:
    """Every interval after ``since_s`` when fuel was commanded on at the rig without a flame."""
    fuel = [n for n, u in model.config.mfc.items() if u.role == "fuel"]
    events: list[tuple[float, str, object]] = []
    for name in fuel:
        events += [(t, f"setpoint:{name}", v) for t, v in model.flows[name].setpoint_log]
    events += [(t, "relay", v) for t, v in model.relay.switches]
    events += [(t, "flame", v) for t, v in model.flame_events]
    events.sort(key=lambda e: e[0])
    setpoints = dict.fromkeys(fuel, 0.0)
    relay = lit = False
    out: list[Unburnt] = []
    start: tuple[float, str] | None = None
    for t, what, value in events:
        if what == "relay":
            relay = bool(value)
        elif what == "flame":
            lit = bool(value)
        else:
            setpoints[what.split(":", 1)[1]] = float(value)
        flowing = relay and any(v > 0 for v in setpoints.values()) and not lit
        if flowing and start is None:
            start = (t, "flameout" if what == "flame" else "ignition")
        elif not flowing and start is not None:
            if t >= since_s:
                out.append(Unburnt(max(start[0], since_s), t, start[1]))
            start = None
    if start is not None:
        end = model.now() if until_s is None else until_s
        out.append(Unburnt(max(start[0], since_s), end, start[1]))
    return out
