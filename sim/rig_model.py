"""The physical state of the simulated rig, shared by every emulator.

One :class:`SimRig` holds the rig's physics; each wire-level emulator (the Alicat units on a pty, the
Alicat Modbus server, the simulated relay behind the simlink) reads and changes it. The physics lives
in small logic objects, each explained in comments, in the style of ophyd-async's simulated motor:

- :class:`FlowChannel`: one mass flow controller's gas path (first-order valve, noise, hold states,
  totalizer, an optional upstream shut-off valve).
- :class:`WatchdogRelay`: the fuel solenoid's relay with a heartbeat (watchdog) input.
- :class:`Combustion`: what the flows mean for the burners (equivalence ratio, bulk velocity, a flame
  that can be lit and blown out).
- :meth:`SimRig.inject_flameout`: the three ways a burning flame goes out on the rig (a fuel supply
  interruption, a lean blow-out, a spontaneous blow-off), for tests and the simulator link.

Other parts of the simulator (acoustics, flame emission, camera) add their own sub-models as attributes
of :class:`SimRig`. Everything is evaluated lazily at the injected clock's time: a reader calls
:meth:`SimRig.advance` (or a property that does) and each sub-model integrates itself up to ``now``.
Every public method is thread-safe (one re-entrant lock per rig), since emulators run in threads.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from foundation.clock import Clock, SystemClock, real_margin_s
from foundation.config import RigConfig
from foundation.gases import O2_MOLE_FRACTION_IN_AIR, STOICH_O2_PER_FUEL

if TYPE_CHECKING:
    from sim.annulus import AnnulusAcoustics
    from sim.flame_camera import CameraStand

STANDARD_PRESSURE_PSIA = 14.696
"""Atmospheric pressure: what the burners exhaust into and what the MFCs' inlets roughly see."""

ZERO_CELSIUS_K = 273.15


@dataclass
class FlowChannel:
    """The gas path through one mass flow controller.

    Physics: the controller's valve and PID loop settle like a first-order lag, so the mass flow obeys
    ``d(flow)/dt = (target - flow) / tau_s``, integrated exactly between two evaluation times
    (``flow += (target - flow) * (1 - exp(-dt / tau_s))``). The target is the setpoint, except when the
    valve is held: ``hold = "closed"`` drives it to zero, ``hold = "position"`` freezes the present flow.
    A shut-off valve in the line (``supply_closed_since(t)``: the fuel solenoid) stops the flow at the
    moment it closes, whatever the controller's valve does: the flow follows its lag up to that moment
    and is zero from then on (no lag: nothing passes a closed valve), until the valve opens again. The valve can pass at most ``max_flow_fraction`` of full scale. Readings carry Gaussian
    noise of ``noise_fraction`` of full scale (evaluated per reading, not integrated). The totalizer
    integrates the noise-free mass flow, in standard litres.
    """

    name: str
    gas: str
    full_scale_slpm: float
    controller: bool = True
    tau_s: float = 0.1
    noise_fraction: float = 2e-4
    max_flow_fraction: float = 1.25
    supply_closed_since: Callable[[float], float | None] | None = None
    """``t -> None`` while the line's shut-off valve is open at ``t``, else the time it closed."""
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    setpoint_slpm: float = 0.0
    hold: str = "none"
    flow_slpm: float = 0.0
    totalizer_sl: float = 0.0
    setpoint_log: list[tuple[float, float]] = field(default_factory=list)
    """``(time_s, setpoint SLPM)`` of every setpoint the unit took (when the fuel was shut off)."""
    _t_s: float | None = None
    _held_flow_slpm: float = 0.0

    def advance(self, t_s: float) -> None:
        """Integrate the flow up to time ``t_s`` (seconds of the rig clock)."""
        if self._t_s is None:
            self._t_s = t_s
            return
        if t_s <= self._t_s:
            return
        closed_s = self.supply_closed_since(t_s) if self.supply_closed_since is not None else None
        if closed_s is None:
            self._follow(t_s)
            return
        self._follow(min(max(closed_s, self._t_s), t_s))  # the flow until the valve closed
        self.flow_slpm = 0.0
        self._t_s = t_s

    def _follow(self, t_s: float) -> None:
        """The first-order response to the target from the last evaluation to ``t_s``."""
        dt = t_s - self._t_s
        if dt > 0:
            target = self._target()
            start = self.flow_slpm
            self.flow_slpm = target + (start - target) * math.exp(-dt / self.tau_s)
            # the exact integral of the first-order response over dt, for the totalizer
            self.totalizer_sl += (
                target * dt + (start - target) * self.tau_s * (1 - math.exp(-dt / self.tau_s))
            ) / 60.0
        self._t_s = t_s

    def _target(self) -> float:
        if not self.controller:
            return self.setpoint_slpm  # a meter measures whatever the rig pushes through it
        if self.hold == "closed":
            return 0.0
        if self.hold == "position":
            return self._held_flow_slpm
        return min(max(self.setpoint_slpm, 0.0), self.max_flow_fraction * self.full_scale_slpm)

    def set_setpoint(self, t_s: float, flow_slpm: float) -> None:
        """A new mass-flow setpoint (SLPM); a held valve keeps holding until cancelled."""
        self.advance(t_s)
        self.setpoint_slpm = float(flow_slpm)
        self.setpoint_log.append((t_s, self.setpoint_slpm))

    def set_hold(self, t_s: float, hold: str) -> None:
        """``"none"`` (control), ``"position"`` (freeze the valve) or ``"closed"``."""
        if hold not in ("none", "position", "closed"):
            raise ValueError(f"hold = {hold!r}: allowed none, position, closed")
        self.advance(t_s)
        self.hold = hold
        self._held_flow_slpm = self.flow_slpm

    def reading_slpm(self) -> float:
        """The mass flow a sensor reads now: the true flow plus noise (after :meth:`advance`)."""
        return self.flow_slpm + float(self.rng.normal(0.0, self.noise_fraction * self.full_scale_slpm))


@dataclass
class WatchdogRelay:
    """The relay that powers the normally closed fuel solenoid, with a heartbeat input.

    Physics (a retriggerable monostable): each rising edge on the heartbeat line energises the relay
    for ``timeout_s``; with no rising edge for longer than that the relay drops out and the solenoid
    closes. Nothing but a fresh train of edges re-energises it, so a process that dies, hangs or stops
    its heartbeat closes the fuel within ``timeout_s``. ``dropouts`` counts the times it dropped out.
    Times are the rig clock's; :class:`SimRig` sets ``timeout_s`` to the rig's watchdog of real time in
    clock time (``clock_speed`` times longer on a simulated clock).
    """

    timeout_s: float = 0.5
    level: bool = False
    last_rising_s: float | None = None
    dropouts: int = 0
    switches: list[tuple[float, bool]] = field(default_factory=list)
    """``(time_s, energised)`` at every change: each energising edge and each drop-out."""
    _was_open: bool = False

    def write(self, t_s: float, level: bool) -> None:
        """The heartbeat line changes to ``level`` at time ``t_s``."""
        self._update(t_s)
        if level and not self.level:
            self.last_rising_s = t_s
            if not self._was_open:
                self.switches.append((t_s, True))
            self._was_open = True
        self.level = bool(level)

    def is_open(self, t_s: float) -> bool:
        """True while the relay is energised (the solenoid lets fuel through)."""
        self._update(t_s)
        return self._was_open

    def closed_since(self, t_s: float) -> float | None:
        """``None`` while energised at ``t_s``; else when it dropped out (``-inf``: never energised)."""
        if self.is_open(t_s):
            return None
        return -math.inf if self.last_rising_s is None else self.last_rising_s + self.timeout_s

    def _update(self, t_s: float) -> None:
        open_now = self.last_rising_s is not None and t_s - self.last_rising_s <= self.timeout_s
        if self._was_open and not open_now:
            self.dropouts += 1
            self.switches.append((self.last_rising_s + self.timeout_s, False))
        self._was_open = open_now


@dataclass
class Combustion:
    """What the gas flows mean for the burners.

    Equivalence ratio: ``phi = (fuel / air) / (fuel / air)_stoich`` with molar (= standard volume)
    flows and ``(fuel / air)_stoich = x_O2 / nu_O2`` (``nu_O2`` = O2 per fuel molecule). Bulk velocity:
    the total standard flow converted to the actual volume at ``bulk_temperature_c`` and atmospheric
    pressure (ideal gas), divided by the open burners' annular gap area. The flame, once lit by
    :meth:`ignite`, burns while fuel flows and ``phi`` stays within the flammability band; otherwise it
    goes out (and must be lit again).
    """

    fuel: str
    flow_area_m2: float
    reference_temperature_c: float = 25.0
    reference_pressure_psia: float = STANDARD_PRESSURE_PSIA
    bulk_temperature_c: float = 20.0
    lean_limit_phi: float = 0.4
    rich_limit_phi: float = 3.0
    lit: bool = False

    @property
    def stoich_fuel_air(self) -> float:
        """Fuel-to-air molar ratio of a stoichiometric mixture."""
        return O2_MOLE_FRACTION_IN_AIR / STOICH_O2_PER_FUEL[self.fuel]

    def phi(self, air_slpm: float, fuel_slpm: float) -> float:
        """Equivalence ratio of the mixture (0 without fuel, inf without air)."""
        if fuel_slpm <= 0:
            return 0.0
        if air_slpm <= 0:
            return math.inf
        return fuel_slpm / air_slpm / self.stoich_fuel_air

    def bulk_velocity_m_s(self, total_slpm: float) -> float:
        """Mean velocity in the burners' annular gaps, m/s."""
        actual_l_min = (
            total_slpm
            * (self.bulk_temperature_c + ZERO_CELSIUS_K)
            / (self.reference_temperature_c + ZERO_CELSIUS_K)
            * self.reference_pressure_psia
            / STANDARD_PRESSURE_PSIA
        )
        return actual_l_min / 1000.0 / 60.0 / self.flow_area_m2

    def flammable(self, air_slpm: float, fuel_slpm: float) -> bool:
        phi = self.phi(air_slpm, fuel_slpm)
        return fuel_slpm > 1e-3 and self.lean_limit_phi <= phi <= self.rich_limit_phi

    def update(self, air_slpm: float, fuel_slpm: float) -> None:
        """Blow the flame out when the mixture stops burning."""
        if self.lit and not self.flammable(air_slpm, fuel_slpm):
            self.lit = False


FLAMEOUT_KINDS = ("fuel_interruption", "lean_blowout", "spontaneous")
"""The flame-outs :meth:`SimRig.inject_flameout` can cause."""


class SimRig:
    """The simulated rig's physical state; emulators read and drive it at the clock's time.

    Attributes: ``clock``; ``flows`` (a :class:`FlowChannel` per MFC name of the rig config);
    ``relay`` (:class:`WatchdogRelay`); ``combustion`` (:class:`Combustion`); ``acoustics`` and
    ``camera_stand``, typed sub-models that ``sim.serve`` attaches (``None`` until then);
    ``frame_source``.
    """

    def __init__(self, rig: RigConfig, clock: Clock | None = None, seed: int | None = None) -> None:
        self.config = rig
        self.clock: Clock = clock or SystemClock()
        self.lock = threading.RLock()
        base_seed = seed if seed is not None else (rig.sim.seed if rig.sim else 0)
        seeds = np.random.SeedSequence(base_seed).spawn(len(rig.mfc) + 1)
        # the relay's watchdog is real time, as on the rig: a process scheduled late by a busy machine is
        # not late by less because the simulation runs faster (docs/safety.md, heartbeat and watchdog)
        self.relay = WatchdogRelay(timeout_s=real_margin_s(self.clock, rig.solenoid.watchdog_timeout_s))
        self._supply_cut: tuple[float, float] | None = None
        """An injected fuel supply interruption: ``(from_s, until_s)`` of the rig clock."""
        self.flameouts: list[tuple[float, str]] = []
        """``(time_s, kind)`` of every flame-out injected (tests compare the trip with it)."""
        self.igniter_works = True
        """False: the igniter sparks in vain (a worn electrode): the flame never lights."""
        self.flame_events: list[tuple[float, bool]] = []
        """``(time_s, lit)`` at every change of the flame (lit by the igniter, out for any reason): also what
        a frame exposed at a given time saw (:meth:`lit_at`), however late it is read out."""
        self.flows: dict[str, FlowChannel] = {}
        tau_s = rig.sim.mfc_tau_s if rig.sim else 0.1
        for (name, unit), child in zip(rig.mfc.items(), seeds, strict=False):
            self.flows[name] = FlowChannel(
                name=name,
                gas=unit.gas,
                full_scale_slpm=unit.full_scale_slpm,
                controller=unit.controller,
                tau_s=tau_s,
                supply_closed_since=self._fuel_closed_since if unit.role == "fuel" else None,
                rng=np.random.default_rng(child),
            )
        area_m2 = rig.burners.open_count * rig.burners.annular_area_mm2 * 1e-6
        self.combustion = Combustion(
            fuel=rig.gases.fuel,
            flow_area_m2=area_m2,
            reference_temperature_c=rig.reference_conditions.temperature_c,
            reference_pressure_psia=rig.reference_conditions.pressure_psia,
        )
        self.acoustics: AnnulusAcoustics | None = None
        """The annulus acoustics; :meth:`advance` makes them hot while the flame burns (or always when
        ``chamber_always_hot``, the rig file's ``sim.chamber_hot``), so a DAQ read sees the present flame."""
        self.chamber_always_hot = False
        self.camera_stand: CameraStand | None = None
        """Where the camera stands and whether the calibration plate is in (the camera's view)."""
        self.frame_source: Callable[[np.ndarray, tuple[int, int]], np.ndarray] | None = None
        """What the simulated camera sees: ``frame_source(times_s, (rows, cols)) -> uint16 (n, rows, cols)``
        at each exposure centre (``sim.serve`` installs :class:`sim.flame_frames.SyntheticFlameFrames`;
        replace it to plug in another renderer). ``None``: dark frames."""

    def _fuel_closed_since(self, t_s: float) -> float | None:
        """When the fuel line closed (the relay, or an injected supply interruption), ``None`` if open."""
        cut = self._supply_cut
        if cut is not None and cut[0] <= t_s < cut[1]:
            return cut[0]
        return self.relay.closed_since(t_s)

    def inject_flameout(self, kind: str, *, duration_s: float = 0.3, phi: float = 0.381) -> float:
        """Put the burning flame out now; returns the clock time. Fuel keeps flowing afterwards unless the
        procedures shut it (that is what the interlocks must notice).

        - ``fuel_interruption``: the fuel supply upstream of the MFCs stops for ``duration_s`` (the flow
          is zero, the flame goes out), then comes back unburnt;
        - ``lean_blowout``: the fuel valves stick partly closed so that the mixture runs down to ``phi``
          (below the lean limit: the flame blows out as the mixture passes it, the fuel flows on);
        - ``spontaneous``: the flame blows off with the mixture unchanged.

        Without a flame burning, nothing happens.
        """
        if kind not in FLAMEOUT_KINDS:
            raise ValueError(f"flame-out kind {kind!r}: allowed {', '.join(FLAMEOUT_KINDS)}")
        with self.lock:
            now = self.advance()
            if not self.combustion.lit:
                return now  # nothing burns: nothing to put out
            if kind == "fuel_interruption":
                self._supply_cut = (now, now + duration_s)
            elif kind == "lean_blowout":
                air = self._role_flow("air")
                for name in self.config.mfc_units("fuel"):
                    channel = self.flows[name]
                    wanted = (
                        phi
                        * self.combustion.stoich_fuel_air
                        * air
                        * channel.flow_slpm
                        / max(self._role_flow("fuel"), 1e-9)
                    )
                    channel.max_flow_fraction = wanted / channel.full_scale_slpm
            if kind != "lean_blowout":  # a lean mixture blows out by itself once phi passes the lean limit
                self.combustion.lit = False
                self._note_flame(now)
            self.flameouts.append((now, kind))
            return now

    def clear_flameout_faults(self) -> None:
        """End an injected supply interruption or stuck fuel valve."""
        with self.lock:
            self.advance()
            self._supply_cut = None
            for name in self.config.mfc_units("fuel"):
                self.flows[name].max_flow_fraction = 1.25

    def now(self) -> float:
        return self.clock.now()

    def advance(self, t_s: float | None = None) -> float:
        """Bring every sub-model up to ``t_s`` (default: now); returns the time used."""
        with self.lock:
            t = self.clock.now() if t_s is None else t_s
            for channel in self.flows.values():
                channel.advance(t)
            self.combustion.update(self._role_flow("air"), self._role_flow("fuel"))
            self._note_flame(t)
            if self.acoustics is not None:
                self.acoustics.hot = self.chamber_always_hot or self.combustion.lit
            return t

    def _role_flow(self, role: str) -> float:
        names = self.config.mfc_units(role)
        return sum(self.flows[name].flow_slpm for name in names)

    # --- what the rest of the simulator (and tests) ask ---------------------------------------
    def air_slpm(self) -> float:
        """Total true air flow now, SLPM."""
        with self.lock:
            self.advance()
            return self._role_flow("air")

    def fuel_slpm(self) -> float:
        """Total true fuel flow now, SLPM (zero from the moment the solenoid closes)."""
        with self.lock:
            self.advance()
            return self._role_flow("fuel")

    def phi(self) -> float:
        """Equivalence ratio of the mixture now."""
        with self.lock:
            self.advance()
            return self.combustion.phi(self._role_flow("air"), self._role_flow("fuel"))

    def bulk_velocity_m_s(self) -> float:
        """Bulk velocity in the open burners now, m/s."""
        with self.lock:
            self.advance()
            return self.combustion.bulk_velocity_m_s(self._role_flow("air") + self._role_flow("fuel"))

    def solenoid_open(self) -> bool:
        """True while the fuel solenoid's relay is energised."""
        with self.lock:
            return self.relay.is_open(self.clock.now())

    def write_heartbeat(self, level: bool) -> None:
        """The heartbeat line of the relay changes to ``level`` now."""
        with self.lock:
            self.advance()
            self.relay.write(self.clock.now(), level)

    def ignite(self) -> bool:
        """Spark the igniter: the flame lights if the mixture burns. Returns whether it is lit."""
        with self.lock:
            self.advance()
            air, fuel = self._role_flow("air"), self._role_flow("fuel")
            if self.igniter_works and self.combustion.flammable(air, fuel) and not self.combustion.lit:
                self.combustion.lit = True
                self._note_flame(self.clock.now())
            return self.combustion.lit

    def _note_flame(self, t_s: float) -> None:
        """Record a change of the flame since the last record (however it changed: ignition, flame-out,
        or a test setting ``combustion.lit``)."""
        last = self.flame_events[-1][1] if self.flame_events else False
        if self.combustion.lit != last:
            self.flame_events.append((t_s, self.combustion.lit))

    def lit_at(self, times_s: np.ndarray) -> np.ndarray:
        """Whether the flame burned at each of ``times_s`` (clock s, at most now), as a bool array."""
        with self.lock:
            self.advance()
            starts = np.maximum.accumulate(np.array([-math.inf] + [t for t, _ in self.flame_events]))
            states = np.array([False] + [lit for _, lit in self.flame_events])
        index = np.searchsorted(starts, np.asarray(times_s, dtype=np.float64), side="right") - 1
        return states[np.clip(index, 0, None)]

    @property
    def flame_lit(self) -> bool:
        with self.lock:
            self.advance()
            return self.combustion.lit
