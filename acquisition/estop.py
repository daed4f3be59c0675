"""The emergency stop: fuel first, air left on, every step tried whatever the others did.

Order (HAZOP; docs/conventions.md):

1. close the fuel solenoid (stop its heartbeat) and set every fuel MFC to zero;
2. forcing outputs off;
3. air at the purge setpoint (``safety.purge_air_slpm``, split over the air MFCs by full scale);
4. camera recording stopped;
5. the current run file closed as ``aborted``.

Each step is verified by reading back what it set (the solenoid's heartbeat stopped, each MFC's
setpoint, every forcing output OFF when the device can say). A step that fails is logged and the next
one runs; a fuel MFC's setpoint zero that failed is tried once more after the last step (a sick shared
bus often answers a later command; the relay cuts the fuel meanwhile). The stop is
idempotent and thread-safe: an interlock thread and a second Ctrl-C may both call it; the second call
waits for the first and returns its result.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from acquisition.devices import RigDevices
from foundation.clock import Clock
from foundation.config import RigConfig

log = logging.getLogger(__name__)

SETPOINT_READBACK_FRACTION = 0.001
"""A setpoint read back within this fraction of the unit's full scale of the one sent is confirmed (the
unit rounds it to its display resolution, 0.1 SLPM on a 500 SLPM unit)."""


class StepNotConfirmed(RuntimeError):
    """A stop step ran but reading back did not confirm it."""


@dataclass(frozen=True)
class StopStep:
    """One step of a stop: what, when (clock time) and whether it worked."""

    name: str
    time_s: float
    ok: bool
    error: str = ""


@dataclass
class StopReport:
    """What an emergency stop did."""

    reason: str
    trip_time_s: float
    steps: list[StopStep] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(step.ok for step in self.steps)

    def step(self, name: str) -> StopStep:
        return next(s for s in self.steps if s.name == name)


def purge_setpoints(rig: RigConfig) -> dict[str, float]:
    """``safety.purge_air_slpm`` split over the air MFCs in proportion to their full scales."""
    air = rig.mfc_units("air")
    scale = sum(unit.full_scale_slpm for unit in air.values())
    return {name: rig.safety.purge_air_slpm * unit.full_scale_slpm / scale for name, unit in air.items()}


class EmergencyStop:
    """Callable emergency stop for one rig; ``abort_run`` closes the current run file (if any)."""

    def __init__(self, rig: RigConfig, devices: RigDevices, clock: Clock) -> None:
        self.rig = rig
        self.devices = devices
        self.clock = clock
        self.abort_run: Callable[[str], None] | None = None
        """Set by the recorder while a run file is open: marks it ``aborted`` with the reason."""
        self.report: StopReport | None = None
        self._lock = threading.Lock()
        self._done = threading.Event()

    @property
    def tripped(self) -> bool:
        return self.report is not None

    def wait(self, timeout_s: float = 30.0) -> StopReport | None:
        """Block (real time) until a stop that has begun has run all its steps; returns its report."""
        if self.report is not None:
            self._done.wait(timeout_s)
        return self.report

    def __call__(self, reason: str) -> StopReport:
        with self._lock:
            if self.report is not None:
                return self.report
            report = StopReport(reason, self.clock.now())
            self.report = report
            log.critical("EMERGENCY STOP: %s", reason)
            devices = self.devices
            self._try(report, "fuel solenoid closed", self._close_solenoid)
            fuel_steps = {f"fuel {name} setpoint zero": name for name in self.rig.mfc_units("fuel")}
            for step, name in fuel_steps.items():
                self._try(report, step, self._set_and_confirm, name, 0.0)
            if devices.forcing is not None:
                self._try(report, "forcing outputs off", self._forcing_off)
            for name, flow in purge_setpoints(self.rig).items():
                self._try(report, f"air {name} at purge {flow:.1f} SLPM", self._set_and_confirm, name, flow)
            if devices.camera is not None:
                self._try(report, "camera recording stopped", devices.camera.stop)
            if self.abort_run is not None:
                self._try(report, "run file closed as aborted", self.abort_run, f"emergency stop: {reason}")
            for index, step in list(enumerate(report.steps)):
                if not step.ok and step.name in fuel_steps:  # once more: fuel is the one that matters
                    self._try(report, step.name, self._set_and_confirm, fuel_steps[step.name], 0.0)
                    retried = report.steps.pop()
                    if retried.ok:
                        report.steps[index] = retried
            self._done.set()
            return report

    def _close_solenoid(self) -> None:
        solenoid = self.devices.solenoid
        solenoid.close()
        if solenoid.is_open:
            raise StepNotConfirmed("the heartbeat is still running")

    def _set_and_confirm(self, name: str, flow_slpm: float) -> None:
        mfc = self.devices.mfcs[name]
        mfc.set_flow_slpm(flow_slpm)
        setpoint = mfc.read().setpoint_slpm
        tolerance = SETPOINT_READBACK_FRACTION * self.rig.mfc[name].full_scale_slpm
        if setpoint is not None and abs(setpoint - flow_slpm) > tolerance:
            raise StepNotConfirmed(f"mfc.{name} reads back setpoint {setpoint:g} SLPM, sent {flow_slpm:g}")

    def _forcing_off(self) -> None:
        forcing = self.devices.forcing
        forcing.outputs_off()
        confirm = getattr(forcing, "confirm_outputs_off", None)  # a device that can read its outputs back
        if confirm is not None and not confirm():
            raise StepNotConfirmed("the outputs did not all read back OFF")

    def _try(self, report: StopReport, name: str, action: Callable[..., object], *args: object) -> None:
        try:
            action(*args)
        except Exception as exc:  # a failing step must not block the ones after it
            report.steps.append(StopStep(name, self.clock.now(), False, f"{type(exc).__name__}: {exc}"))
            log.error("emergency stop: %s FAILED: %s", name, exc)
        else:
            report.steps.append(StopStep(name, self.clock.now(), True))
            log.info(
                "emergency stop: %s (confirmed)", name
            )  # the campaign log has every step; stderr the failed ones
