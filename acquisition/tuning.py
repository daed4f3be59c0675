"""Closed-loop tuning of the acoustic forcing to a target spin ratio and amplitude.

Algorithm (``docs/forcing-tuning.md``):

1. Probe: drive the speaker groups (by default each anti-phase pair) one at a time and two at a time
   in phase and in quadrature, at ``probe_vpp``; fit |A+| and |A-| of each record
   (:func:`analysis.modes.analyse_mode`) and identify the complex group responses of both waves
   (:class:`acquisition.mode_response.ModeResponse`).
2. Solve: among the drives that give the target |A+| and |A-| on the model, take the least total
   drive within the Vpp limit.
3. Iterate: set the drives, record, analyse; stop when ``|SR - target| <= sr_tolerance`` and the
   amplitude is within ``amplitude_tolerance``; otherwise refit each group's compression factor to the
   measurement (a secant on the speakers' saturation) and solve again. At most ``max_iterations``
   records, probes included.

When the limits make the target unreachable, the drives are scaled to the limit keeping the spin ratio;
the tuning stops once the drive no longer changes and reports ``converged = False`` with the best
measured step, which is left set on the generator.

The tuning talks to the generator and the DAQ only through :mod:`acquisition.protocols`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from acquisition.live import publish_tuning_record
from acquisition.mode_response import ModeResponse, probe_design
from acquisition.protocols import PressureRecorder
from acquisition.tuning_log import TuningRunLog
from analysis.modes import analyse_mode
from foundation.clock import Clock
from foundation.config.forcing import Speakers
from foundation.errors import CtcError
from foundation.live_feed import LiveFeed
from instruments.protocols import ForcingOutput

log = logging.getLogger(__name__)

AMPLITUDE_RESOLUTION_VPP = 0.001
PHASE_RESOLUTION_DEG = 0.1


class TuningError(CtcError):
    """The tuning cannot start as asked (bad target, groups or options)."""


@dataclass(frozen=True)
class DriveGroup:
    """Channels driven together: same amplitude, phases offset by ``phase_offsets_deg``."""

    channels: tuple[int, ...]
    phase_offsets_deg: tuple[float, ...]


def drive_groups(speakers: Speakers) -> list[DriveGroup]:
    """The speaker pairs (anti-phase) as groups; a speaker in no pair is a group of its own."""
    groups, paired = [], set()
    for a, b in speakers.pairs:
        groups.append(DriveGroup((speakers.channels[a - 1], speakers.channels[b - 1]), (0.0, 180.0)))
        paired |= {a, b}
    for s in range(1, len(speakers.channels) + 1):
        if s not in paired:
            groups.append(DriveGroup((speakers.channels[s - 1],), (0.0,)))
    return groups


@dataclass(frozen=True)
class TuningTarget:
    """What the forcing should make: spin ratio, mode amplitude sqrt(A+^2 + A-^2), frequency."""

    spin_ratio: float
    amplitude_pa: float
    freq_hz: float

    def __post_init__(self) -> None:
        if not -1.0 <= self.spin_ratio <= 1.0:
            raise TuningError(f"target spin_ratio = {self.spin_ratio!r}: allowed -1..1")
        if not self.amplitude_pa > 0:
            raise TuningError(f"target amplitude_pa = {self.amplitude_pa!r}: must be > 0")
        if not self.freq_hz > 0:
            raise TuningError(f"target freq_hz = {self.freq_hz!r}: must be > 0")

    def wave_amplitudes_pa(self) -> tuple[float, float]:
        """Target ``(A+, A-)``: ``A+/A- = (1 + SR)/(1 - SR)`` and ``A+^2 + A-^2 = amplitude^2``."""
        norm = np.sqrt(2.0 * (1.0 + self.spin_ratio**2))
        return (
            self.amplitude_pa * (1.0 + self.spin_ratio) / norm,
            self.amplitude_pa * (1.0 - self.spin_ratio) / norm,
        )


@dataclass(frozen=True)
class TuningOptions:
    """Limits and pacing of a tuning."""

    max_amplitude_vpp: float = 2.0
    """Largest real Vpp on any channel (the generator's configured limit)."""
    probe_vpp: float = 0.5
    record_s: float = 0.5
    settle_s: float = 0.2
    max_iterations: int = 10
    """Records allowed, probes included."""
    sr_tolerance: float = 0.03
    amplitude_tolerance: float = 0.05
    """Allowed |amplitude - target| / target."""
    leave_on: bool = True
    """Leave the best setting on the generator at the end (else switch the outputs off)."""

    def __post_init__(self) -> None:
        if not 0 < self.probe_vpp <= self.max_amplitude_vpp:
            raise TuningError(f"probe_vpp = {self.probe_vpp!r}: allowed (0, {self.max_amplitude_vpp:g}] Vpp")
        for name in ("record_s", "sr_tolerance", "amplitude_tolerance"):
            if not getattr(self, name) > 0:
                raise TuningError(f"{name} = {getattr(self, name)!r}: must be > 0")
        if self.settle_s < 0:
            raise TuningError(f"settle_s = {self.settle_s!r}: must be >= 0")


@dataclass(frozen=True)
class TuningStep:
    """One record: the drives set and what the mode analysis found."""

    index: int
    kind: str
    """``probe`` or ``iteration``."""
    channels: dict[int, tuple[float, float]]
    """Per driven channel ``(amplitude_vpp, phase_deg)``; channels switched off are absent."""
    a_plus_pa: float
    a_minus_pa: float
    spin_ratio: float
    amplitude_pa: float
    nodal_drift_rad_s: float
    error: float
    """``max(|SR - SR*| / sr_tolerance, |A - A*| / (amplitude_tolerance A*))``; <= 1 is in tolerance."""
    predicted_pa: tuple[float, float] | None = None
    """Model's ``(|A+|, |A-|)`` for the drives (iterations only)."""
    limited: bool = False
    """The drives were scaled down to the Vpp limit."""
    nodal_angle_deg: float = math.nan
    """The nodal line's mean angle in [0, 180) deg; NaN when the smaller wave is too weak to place it."""

    @property
    def within_tolerance(self) -> bool:
        return self.error <= 1.0


@dataclass(frozen=True)
class TuningResult:
    """Outcome of a tuning: the best step and the whole history."""

    target: TuningTarget
    options: TuningOptions
    converged: bool
    best: TuningStep
    steps: list[TuningStep]
    reason: str
    model: dict[str, Any] = field(default_factory=dict)

    @property
    def spin_ratio(self) -> float:
        return self.best.spin_ratio

    @property
    def amplitude_pa(self) -> float:
        return self.best.amplitude_pa

    @property
    def iterations(self) -> int:
        """Records made, probes included."""
        return len(self.steps)

    @property
    def channels(self) -> dict[int, tuple[float, float]]:
        return self.best.channels

    def to_json(self) -> dict[str, Any]:
        """The one JSON object ``ctc tune-forcing`` prints."""
        return {
            "spin_ratio": self.spin_ratio,
            "amplitude_pa": self.amplitude_pa,
            "iterations": self.iterations,
            "converged": self.converged,
            "channels": {
                str(c): {"amplitude_vpp": v, "phase_deg": p} for c, (v, p) in sorted(self.channels.items())
            },
            "target_sr": self.target.spin_ratio,
            "target_amplitude_pa": self.target.amplitude_pa,
            "freq_hz": self.target.freq_hz,
            "a_plus_pa": self.best.a_plus_pa,
            "a_minus_pa": self.best.a_minus_pa,
            "best_step": self.best.index,
            "reason": self.reason,
        }


def _wrap_deg(angle: float) -> float:
    return float((angle + 180.0) % 360.0 - 180.0)


class _Session:
    """The state of one tuning run: devices, target, history."""

    def __init__(
        self,
        output: ForcingOutput,
        recorder: PressureRecorder,
        groups: list[DriveGroup],
        target: TuningTarget,
        options: TuningOptions,
        clock: Clock,
        run_log: TuningRunLog | None,
        feed: LiveFeed | None = None,
    ) -> None:
        self.output, self.recorder, self.groups = output, recorder, groups
        self.target, self.options, self.clock, self.run_log = target, options, clock, run_log
        self.feed = feed
        self.angles = np.asarray(recorder.sensor_angles_deg, dtype=float)
        self.steps: list[TuningStep] = []

    def channel_settings(self, drives: np.ndarray) -> dict[int, tuple[float, float]]:
        """Channel ``(amplitude_vpp, phase_deg)`` at the generator's resolution, for group drives.

        Only relative phases matter, so the drives are turned to put the lowest-numbered channel that is
        on (the phase-locking master) at 0 deg.
        """
        settings = {}
        on = [(min(g.channels), p) for p, g in enumerate(self.groups) if abs(drives[p]) > 0]
        if on:
            channel, p = min(on)
            group = self.groups[p]
            master_deg = (
                np.rad2deg(np.angle(drives[p])) + group.phase_offsets_deg[group.channels.index(channel)]
            )
            drives = drives * np.exp(-1j * np.deg2rad(master_deg))
        for group, d in zip(self.groups, drives, strict=True):
            vpp = (
                round(min(abs(d), self.options.max_amplitude_vpp) / AMPLITUDE_RESOLUTION_VPP)
                * AMPLITUDE_RESOLUTION_VPP
            )
            if vpp <= 0:
                continue
            for channel, offset in zip(group.channels, group.phase_offsets_deg, strict=True):
                phase = _wrap_deg(np.rad2deg(np.angle(d)) + offset)
                settings[channel] = (
                    round(vpp, 6),
                    round(round(phase / PHASE_RESOLUTION_DEG) * PHASE_RESOLUTION_DEG, 6),
                )
        return settings

    def group_drives(self, settings: dict[int, tuple[float, float]]) -> np.ndarray:
        """Complex group drives that the channel settings actually realise."""
        drives = np.zeros(len(self.groups), dtype=complex)
        for p, group in enumerate(self.groups):
            first = group.channels[0]
            if first in settings:
                vpp, phase = settings[first]
                drives[p] = vpp * np.exp(1j * np.deg2rad(phase - group.phase_offsets_deg[0]))
        return drives

    def apply(self, settings: dict[int, tuple[float, float]]) -> None:
        for group in self.groups:
            for channel in group.channels:
                if channel in settings:
                    vpp, phase = settings[channel]
                    self.output.set_channel(channel, amplitude_vpp=vpp, phase_deg=phase, output=True)
                else:
                    self.output.set_channel(channel, output=False)

    def measure(
        self,
        settings: dict[int, tuple[float, float]],
        kind: str,
        predicted: tuple[float, float] | None = None,
        limited: bool = False,
    ) -> TuningStep:
        self.apply(settings)
        self.clock.sleep(self.options.settle_s)
        pressure, rate = self.recorder.record(self.options.record_s)
        result = analyse_mode(pressure, self.angles, rate, freq_hz=self.target.freq_hz)
        error = max(
            abs(result.spin_ratio - self.target.spin_ratio) / self.options.sr_tolerance,
            abs(result.amplitude_pa - self.target.amplitude_pa)
            / (self.options.amplitude_tolerance * self.target.amplitude_pa),
        )
        step = TuningStep(
            index=len(self.steps),
            kind=kind,
            channels=settings,
            a_plus_pa=result.a_plus_pa,
            a_minus_pa=result.a_minus_pa,
            spin_ratio=result.spin_ratio,
            amplitude_pa=result.amplitude_pa,
            nodal_drift_rad_s=result.nodal_drift_rad_s,
            error=float(error),
            predicted_pa=predicted,
            limited=limited,
            nodal_angle_deg=float(result.nodal_angle_deg),
        )
        self.steps.append(step)
        log.info(
            "tuning step %d (%s): SR %.3f, amplitude %.1f Pa (A+ %.1f, A- %.1f)",
            step.index,
            kind,
            step.spin_ratio,
            step.amplitude_pa,
            step.a_plus_pa,
            step.a_minus_pa,
        )
        if self.run_log is not None:
            self.run_log.record_step(step, pressure, rate, self.angles)
        if self.feed is not None:
            publish_tuning_record(self.feed, self.target, step)
        return step


def tune_forcing(
    output: ForcingOutput,
    recorder: PressureRecorder,
    groups: list[DriveGroup],
    target: TuningTarget,
    clock: Clock,
    options: TuningOptions | None = None,
    run_log: TuningRunLog | None = None,
    feed: LiveFeed | None = None,
) -> TuningResult:
    """Tune the forcing to ``target``; returns the best step and the history (each record also goes to
    the live view's ``feed``).

    Any exception (including Ctrl-C) switches the generator outputs off before it propagates.
    """
    options = options or TuningOptions()
    if len(groups) < 2:
        raise TuningError(f"{len(groups)} drive group(s): at least 2 are needed to control the spin ratio")
    probes = probe_design(len(groups))
    if len(probes) + 1 > options.max_iterations:
        raise TuningError(
            f"max_iterations = {options.max_iterations}: {len(groups)} drive groups need "
            f"{len(probes)} probes and at least one iteration"
        )
    session = _Session(output, recorder, groups, target, options, clock, run_log, feed)
    if feed is not None:
        feed.clear_history("tuning")
    if run_log is not None:
        run_log.start(target, options, groups)
    try:
        result = _run(session, probes)
    except BaseException:
        output.outputs_off()
        raise
    if options.leave_on:
        if session.steps[-1] is not result.best:
            session.apply(result.best.channels)
    else:
        output.outputs_off()
    if run_log is not None:
        run_log.finish(result)
    return result


def _run(session: _Session, probes: list[np.ndarray]) -> TuningResult:
    options, target = session.options, session.target
    for channel in sorted({c for g in session.groups for c in g.channels}):
        session.output.set_channel(channel, freq_hz=target.freq_hz)
    probe_steps = [
        session.measure(session.channel_settings(options.probe_vpp * unit), "probe") for unit in probes
    ]
    model = ModeResponse.identify(
        [session.group_drives(s.channels) for s in probe_steps],
        [s.a_plus_pa for s in probe_steps],
        [s.a_minus_pa for s in probe_steps],
        options.probe_vpp,
    )
    target_plus, target_minus = target.wave_amplitudes_pa()
    channels_per_group = [len(g.channels) for g in session.groups]
    reason = f"not within tolerance after {options.max_iterations} records"
    converged = False
    while len(session.steps) < options.max_iterations:
        solution = model.solve(target_plus, target_minus, options.max_amplitude_vpp, channels_per_group)
        settings = session.channel_settings(solution.drives)
        last = session.steps[-1]
        limit_note = (
            f"the target needs {solution.needed_vpp:.3g} Vpp on a channel; the limit is "
            f"{options.max_amplitude_vpp:g} Vpp"
            if np.isfinite(solution.needed_vpp)
            else "the target is beyond what the speakers deliver (they saturate); the limit is "
            f"{options.max_amplitude_vpp:g} Vpp"
        )
        if (
            not solution.reachable
            and last.kind == "iteration"
            and last.limited
            and _same(settings, last.channels)
        ):
            reason = limit_note
            break
        step = session.measure(settings, "iteration", solution.predicted_pa, not solution.reachable)
        if step.within_tolerance:
            converged, reason = True, "within tolerance"
            break
        if not solution.reachable:
            reason = limit_note
        model.correct(session.group_drives(settings), step.a_plus_pa, step.a_minus_pa)
    return TuningResult(
        target, options, converged, _best(session), list(session.steps), reason, model.to_dict()
    )


def _best(session: _Session) -> TuningStep:
    """The iteration closest to the target: the right spin ratio first, then the amplitude."""
    iterations = [s for s in session.steps if s.kind == "iteration"]
    sr_ok = [
        s for s in iterations if abs(s.spin_ratio - session.target.spin_ratio) <= session.options.sr_tolerance
    ]
    if sr_ok:
        return min(sr_ok, key=lambda s: abs(s.amplitude_pa - session.target.amplitude_pa))
    return min(iterations, key=lambda s: s.error)


def _same(a: dict[int, tuple[float, float]], b: dict[int, tuple[float, float]]) -> bool:
    """Two settings equal to within 0.5 % in amplitude and 0.5 deg in phase on every channel."""
    if a.keys() != b.keys():
        return False
    return all(
        abs(a[c][0] - b[c][0]) <= 0.005 * max(a[c][0], 1e-9) and abs(_wrap_deg(a[c][1] - b[c][1])) <= 0.5
        for c in a
    )
