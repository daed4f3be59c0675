"""Hard ceilings on the rig's safety values, and the rig-wide rules no single table can check.

Every safety value of a rig file is held below a ceiling that has a reason: the HAZOP of the rig's
operating procedure (thesis attachment E), a rating of a device recorded in the rig file as a fact of
that device (MFC full scale, amplifier input, DAQ range and sensor sensitivity), or a margin measured
on the heartbeat (``docs/safety.md``). :func:`applied_ceilings` lists them for ``ctc rig check``;
:func:`rig_problems` is run by the schema on every rig file loaded, so no command ever sees a rig that
breaks one.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import TYPE_CHECKING

from foundation.config.pressure import SLOWEST_RATE_HZ, Daq

if TYPE_CHECKING:
    from foundation.config.rig import RigConfig

HAZOP_IGNITION_TIMEOUT_S = 5.0
"""HAZOP: if the flame has not lit within 5 s of opening the fuel, shut down."""

HAZOP_HOT_RUN_S = 120.0
"""HAZOP: hot runs of 1-2 minutes, then a break with air on."""

WATCHDOG_CEILING_S = HAZOP_IGNITION_TIMEOUT_S
"""Ours: a dead process's fuel is cut by the relay within the HAZOP's 5 s of unlit fuel."""

HEARTBEAT_MARGIN_REAL_S = 1.3
"""Least real time between the heartbeat's period and the relay's watchdog (real seconds on every rig):
the worst heartbeat gap beyond its period measured in rehearsal sittings with both cores kept busy by
other work (0.87 s, load 8-10: ``benchmarks/bench_false_trips.py``) and half as much again
(docs/safety.md)."""

FLOW_TOLERANCE_CEILING = 0.2
"""Ours: an MFC 20 % off its setpoint moves phi 0.95 to 0.79 or 1.19; beyond it the deviation rule
would let a wrong mixture (a HAZOP hazard) burn unnoticed."""

FLOW_DEVIATION_DELAY_CEILING_S = HAZOP_IGNITION_TIMEOUT_S
"""Ours: a misbehaving MFC is caught within the HAZOP's 5 s."""

MAX_FAILED_POLLS_CEILING = 5
"""Ours: a unit that stops answering trips within 5 polls (about 3 s with the 0.5 s reply timeout)."""

COMM_WINDOW_CEILING_POLLS = 20
"""Ours: the sliding window remembers at most 2 s of polls at the interlock's 0.1 s period."""

LATE_REPLY_CEILING_S = 0.5
"""Ours: a reply later than the Alicat reply timeout (0.5 s) is no reply."""

INTERLOCK_PERIOD_S = 0.1
"""The interlock monitor's period (``acquisition.interlocks.InterlockMonitor``): MFC polls and flame reads."""

FLAME_READ_CEILING_S = INTERLOCK_PERIOD_S / 2
"""Ours: one flame-detector reading lasts at most half the interlock period, so a flame-out is seen within
one period (``flame_monitor.samples`` at the module's slowest rate)."""

FLAME_VERDICT_AGE_CEILING_S = 1.0
"""Ours: the combustion-noise verdict is trusted at most 1 s (ten 0.1 s DAQ blocks): a flame-out is then
seen within a second of the last block however late the recorder's blocks come; older, it says nothing."""

PHI_MAX_CEILING = 1.5
"""Ours: the rich limit sets the least air for the fuel (flashback side); beyond 1.5 the unburnt fuel
finishes burning outside the burners, in the enclosure."""


@dataclass(frozen=True)
class Ceiling:
    """One ceiling as applied to one rig: the key, the rig's value, the ceiling and why."""

    key: str
    value: float
    ceiling: float
    reason: str

    @property
    def exceeded(self) -> bool:
        return not self.value <= self.ceiling

    def as_dict(self) -> dict[str, object]:
        return {"key": self.key, "value": self.value, "ceiling": self.ceiling, "reason": self.reason}


def measurable_pressure_pa(rig: RigConfig) -> float:
    """The largest pressure excursion every sensor chain can still measure within the DAQ's range."""
    levels = [
        (rig.daq.range_v - abs(s.zero_v))
        / (s.amplifier_gain * s.sensitivity_mv_per_pa * 1e-3)
        * s.gain_correction
        for s in rig.sensors
    ]
    return min(levels) if levels else float("inf")


def applied_ceilings(rig: RigConfig) -> list[Ceiling]:
    """Every ceiling with this rig's value."""
    safety, solenoid = rig.safety, rig.solenoid
    air_scale = sum(u.full_scale_slpm for u in rig.mfc_units("air").values())
    return [
        Ceiling("safety.ignition_timeout_s", safety.ignition_timeout_s, HAZOP_IGNITION_TIMEOUT_S,
                "HAZOP: no flame within 5 s of opening the fuel -> shut down"),
        Ceiling("safety.hot_run_max_s", safety.hot_run_max_s, HAZOP_HOT_RUN_S,
                "HAZOP: hot runs of 1-2 minutes, then a break with air on"),
        Ceiling("solenoid.watchdog_timeout_s", solenoid.watchdog_timeout_s, WATCHDOG_CEILING_S,
                "HAZOP: a dead process's fuel is cut by the relay within the 5 s allowed unlit"),
        Ceiling("solenoid.heartbeat_period_s", solenoid.heartbeat_period_s,
                solenoid.watchdog_timeout_s - HEARTBEAT_MARGIN_REAL_S,
                f"watchdog_timeout_s less {HEARTBEAT_MARGIN_REAL_S:g} s (real time, also on a simulated rig): "
                "the worst heartbeat gap measured with both cores busy, and half again"),
        Ceiling("safety.purge_air_slpm", safety.purge_air_slpm, air_scale,
                "device rating: the air MFCs' full scales together (mfc.*.full_scale_slpm)"),
        Ceiling("fgen.limits.max_amplitude_vpp", rig.fgen.limits.max_amplitude_vpp,
                rig.speakers.amplifier_input_max_vpp,
                "device rating: the amplifier's rated input (speakers.amplifier_input_max_vpp)"),
        Ceiling("safety.max_pressure_amplitude_pa", safety.max_pressure_amplitude_pa, measurable_pressure_pa(rig),
                "device rating: above it a sensor chain clips at the DAQ range (daq.range_v, "
                "sensors.*.amplifier_gain, sensitivity_mv_per_pa), so the interlock could not see it"),
        Ceiling("safety.flow_tolerance_fraction", safety.flow_tolerance_fraction, FLOW_TOLERANCE_CEILING,
                "HAZOP wrong mixture: 20 % off moves phi 0.95 to 0.79 or 1.19"),
        Ceiling("safety.flow_deviation_delay_s", safety.flow_deviation_delay_s, FLOW_DEVIATION_DELAY_CEILING_S,
                "a misbehaving MFC is caught within the HAZOP's 5 s"),
        Ceiling("safety.phi_max", safety.phi_max, PHI_MAX_CEILING,
                "the rich limit sets the least air for the fuel; beyond it fuel burns outside the burners"),
        Ceiling("safety.max_failed_polls", safety.max_failed_polls, MAX_FAILED_POLLS_CEILING,
                "HAZOP lost communication: a silent unit trips within about 3 s"),
        Ceiling("safety.comm_window_polls", safety.comm_window_polls, COMM_WINDOW_CEILING_POLLS,
                "the window remembers at most 2 s of polls at the 0.1 s interlock period"),
        Ceiling("safety.late_reply_s", safety.late_reply_s, LATE_REPLY_CEILING_S,
                "a reply later than the Alicat reply timeout is no reply"),
        *flame_monitor_ceilings(rig),
    ]  # fmt: skip


def flame_monitor_ceilings(rig: RigConfig) -> list[Ceiling]:
    """The ceilings of ``[flame_monitor]``: the detector's reading time and range, the noise verdict."""
    flame = rig.flame_monitor
    module_range_v = Daq.model_fields["range_v"].default  # the second module is opened at the default range
    return [
        Ceiling("flame_monitor.samples", flame.samples, int(FLAME_READ_CEILING_S * SLOWEST_RATE_HZ),
                f"a reading at {SLOWEST_RATE_HZ:.1f} S/s lasts at most half the {INTERLOCK_PERIOD_S:g} s "
                "interlock period: a flame-out is seen within one period"),
        Ceiling("flame_monitor.threshold_v", abs(flame.threshold_v), module_range_v,
                f"device rating: a threshold (its magnitude) beyond the module's +-{module_range_v:g} V range is "
                "never crossed (with polarity 'low' the monitor would always see a flame)"),
        Ceiling("flame_monitor.noise_threshold_pa", flame.noise_threshold_pa, measurable_pressure_pa(rig),
                "device rating: above the pressure chains' clip level the combustion noise cannot reach it"),
        Ceiling("flame_monitor.max_age_s", flame.max_age_s, FLAME_VERDICT_AGE_CEILING_S,
                "a noise verdict older than 1 s (ten DAQ blocks) is no view of the flame"),
    ]  # fmt: skip


def _bus_problems(rig: RigConfig) -> list[str]:
    """Two units answering to one address on one bus, or two protocols on one serial port."""
    problems: list[str] = []
    addresses: dict[tuple[str, str], list[str]] = defaultdict(list)
    protocols: dict[str, set[str]] = defaultdict(set)
    for name, unit in rig.mfc.items():
        addresses[(unit.bus, unit.address)].append(name)
        if unit.transport != "modbus_tcp":
            protocols[unit.bus].add(unit.transport)
    for (bus, address), names in addresses.items():
        if len(names) > 1:
            key = "device_id" if address.isdigit() else "unit_id"
            problems.append(
                f"mfc.{', mfc.'.join(names)}: the same {key} {address!r} on the bus {bus!r}: each unit on a "
                "bus needs its own address (both would answer every command)"
            )
    for port, used in protocols.items():
        if len(used) > 1:
            problems.append(
                f"mfc: the port {port!r} carries {' and '.join(sorted(used))}: one protocol per bus"
            )
    return problems


def rig_problems(rig: RigConfig) -> list[str]:
    """Every rule of the whole rig this rig breaks, one line each (empty: the rig is acceptable)."""
    problems: list[str] = []
    if not rig.mfc_units("fuel"):
        problems.append(
            "mfc: no unit with role = 'fuel': a rig needs its fuel MFC (the stops set it to zero)"
        )
    if not rig.mfc_units("air"):
        problems.append("mfc: no unit with role = 'air': a rig needs air MFCs (purge, flashback margin)")
    problems += _bus_problems(rig)
    channels = [(f"sensors.{s.name}.channel", s.channel) for s in rig.sensors]
    channels.append(("daq.exposure_channel", rig.daq.exposure_channel))
    seen: dict[str, str] = {}
    for key, channel in channels:
        if channel in seen:
            problems.append(
                f"{key} = {channel!r}: already wired to {seen[channel]}; each DAQ channel has one signal"
            )
        seen.setdefault(channel, key)
    if problems:  # the ceilings below need a consistent rig (air MFCs, sensors)
        return problems
    for ceiling in applied_ceilings(rig):
        if ceiling.exceeded:
            problems.append(
                f"{ceiling.key} = {ceiling.value:g}: above its ceiling {ceiling.ceiling:g} ({ceiling.reason})"
            )
    return problems
