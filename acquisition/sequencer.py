"""One sitting per camera view: every run the view needs, in order, safely, never losing a run.

For each view (:meth:`Acquisition.run_view`):

0. the safe start (``procedures.safe_start``): forcing off, fuel setpoint zero, solenoid closed, all
   read back; the campaign's hot-time ledger (``hot_time.jsonl``) read for flame time and owed cool-down;
1. prompt "move the camera to THETA deg and lock the hinge";
2. cold runs: calibration ("insert the calibration plate"), the repeat calibration after repositioning
   the plate, "remove the plate"; dark ("cap the lens" / "uncap the lens"); background; flat ("place the
   diffuser in front of the lens and light the flat-field source", one recording per gate width, "switch
   off the flat-field source and remove the diffuser");
3. hot runs: start-up (air verified, fuel, flame confirmed), unforced, then forced (forcing set from the
   saved setting or tuned hot first, outputs off after the run), with cool-down breaks whenever the next
   hot step would pass the hot-run limit; then the shutdown (fuel first, air on while cooling, air off).

Runs already complete, and whose datasets pass their checksums, are skipped (resume); partial, aborted,
invalid or corrupt ones are recorded again from the start (a corrupt, damaged or invalid file is first
set aside, never deleted, before anything is touched); a complete run is overwritten only with
``overwrite=True``. Before the sitting the campaign folder's disk must hold the view's remaining runs
(``acquisition.disk``). Every run passes the validity gate (``acquisition.validity``) before it is
complete; one that fails is closed ``invalid`` with its reasons, the operator is told at once and
offered to record it again (once per sitting). Any exception trips the emergency
stop (the current run file is closed as ``aborted``); a first Ctrl-C runs the safe stop instead (fuel
off, air at purge) and closes the file as ``aborted``; a second one stops at once.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from acquisition.devices import RigDevices
from acquisition.disk import check_free_space, needed_bytes
from acquisition.estop import EmergencyStop
from acquisition.flows import compute_setpoints
from acquisition.forcing_setting import ForcingSetting, apply_setting, load_setting, save_setting
from acquisition.hot_ledger import HotTimeLedger
from acquisition.hot_tuning import ClosedLoopTuner, Tuner
from acquisition.instrument_snapshot import write_snapshot
from acquisition.interlocks import InterlockMonitor
from acquisition.interrupts import OperatorInterrupt, OperatorStop
from acquisition.live import ForcingTap, SittingSampler, sample_sitting
from acquisition.mfc_log import MfcLog
from acquisition.plan import CampaignPlan, View
from acquisition.procedures import IgnitionError, ensure_hot_time, extinguish, safe_start, safe_stop, shutdown
from acquisition.prompts import PromptAborted
from acquisition.protocols import Prompter
from acquisition.recording import (
    DAQ_MARGIN_S,
    RunRequest,
    camera_settings,
    record_flat_run,
    record_forcing,
    record_run,
)
from acquisition.run_validity import background_signal, judge_open_run
from acquisition.session import EmergencyStopped, Session
from acquisition.tuning import TuningTarget
from acquisition.validity import Verdict
from foundation.clock import Clock
from foundation.config import RigConfig
from foundation.config.writer import dump_toml
from foundation.errors import ConfigError
from foundation.layout import CampaignLayout, view_dir_name
from foundation.live_feed import LiveFeed
from foundation.runfile import RunWriter

log = logging.getLogger(__name__)

COLD_KINDS = ("calibration", "calibration_repeat", "dark", "background", "flat")
HOT_KINDS = ("unforced", "forced")
PROMPT_BEFORE = {
    "calibration": "insert the calibration plate",
    "calibration_repeat": "remove the plate and insert it again with the repositioning device",
    "dark": "cap the lens",
    "flat": "place the diffuser in front of the lens and light the flat-field source",
}
"""What the operator's hands do before a cold run."""
PROMPT_AFTER = {"dark": "uncap the lens", "flat": "switch off the flat-field source and remove the diffuser"}
HOT_STEP_MARGIN_S = 5.0
"""Flame time allowed per hot run beyond its recording (arming, download while the flame burns)."""
TUNE_ALLOWANCE_S = 20.0
"""Flame time allowed for a hot re-tune."""
MAX_RECORDINGS = 2
"""Recordings of one run per sitting: an invalid run is offered once more."""


@dataclass
class ViewResult:
    """What a view's sitting did: the state of each run afterwards."""

    angle_deg: float
    runs: dict[str, str] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)
    invalid: dict[str, list[str]] = field(default_factory=dict)
    """Runs found invalid in the sitting (the last recording's reasons)."""
    set_aside: list[str] = field(default_factory=list)
    """Corrupt, damaged or invalid files moved aside before they were recorded again."""


class Acquisition:
    """Records the views of one campaign plan on one rig (its devices already open)."""

    def __init__(
        self,
        plan: CampaignPlan,
        plan_dir: Path,
        rig: RigConfig,
        devices: RigDevices,
        clock: Clock,
        prompter: Prompter,
        *,
        rig_toml: str = "",
        overwrite: bool = False,
        tuner: Callable[[Session], Tuner] | None = None,
        on_step: Callable[[str], None] | None = None,
        progress: bool = True,
        interlock_period_s: float = 0.1,
        feed: LiveFeed | None = None,
    ) -> None:
        self.plan = plan
        self.plan_dir = Path(plan_dir)
        self.layout = CampaignLayout(self.plan_dir)
        self.rig = rig
        self.devices = devices
        self.clock = clock
        self.prompter = prompter
        self.rig_toml = rig_toml
        self.overwrite = overwrite
        self.tuner = tuner or ClosedLoopTuner
        self.on_step = on_step
        self.progress = progress
        self.interlock_period_s = interlock_period_s
        self.setpoints = compute_setpoints(rig, plan.flow.velocity_m_s, plan.flow.phi)
        self.session: Session | None = None
        self.feed = feed
        """The live view's feed (``acquisition.live``): the sitting's state, steps, flows, pressures, frames."""
        if feed is not None and devices.forcing is not None:
            self.devices = replace(devices, forcing=ForcingTap(devices.forcing, feed))

    # -- planning -------------------------------------------------------------------------------
    def todo(self, view: View) -> list[str]:
        """Run kinds of ``view`` still to record (all of them with ``overwrite``); a complete run whose
        checksums fail is corrupt and recorded again."""
        kinds = self.plan.runs_of(view)
        if self.overwrite:
            return kinds
        return [k for k in kinds if self._state(view, k, verify=True) != "complete"]

    def _state(self, view: View, kind: str, *, verify: bool = False) -> str:
        return self.layout.run_state(self.plan.run_view_angle_deg(view, kind), kind, verify=verify)

    def check_disk(self, view: View, kinds: list[str]) -> None:
        """Refuse, with the numbers, when the campaign folder cannot hold ``kinds`` of ``view``."""
        requests = [r for k in kinds for r in (self._flat_requests() if k == "flat" else [self._request(k)])]
        self.plan_dir.mkdir(parents=True, exist_ok=True)
        check_free_space(
            self.plan_dir, needed_bytes(requests), f"view {view.angle_deg:+.1f}'s {len(kinds)} runs"
        )

    def view(self, angle_deg: float) -> View:
        for view in self.plan.views:
            if abs(view.angle_deg - angle_deg) < 0.05:
                return view
        angles = ", ".join(f"{v.angle_deg:g}" for v in self.plan.views)
        raise ConfigError(f"--view-angle-deg {angle_deg:g}: the plan's views are {angles}")

    def check_devices(self) -> None:
        """Every run's camera settings against the connected camera's own lists (no state changes)."""
        camera = self.devices.camera
        if camera is None:
            raise ConfigError("the rig has no camera")
        lists = camera.device_lists()
        kinds = dict.fromkeys(k for v in self.plan.views for k in self.plan.runs_of(v))
        for kind in kinds:
            for request in self._flat_requests() if kind == "flat" else [self._request(kind)]:
                camera_settings(self.rig, request, lists)

    def new_session(self) -> Session:
        """A fresh session (interlocks, emergency stop, Ctrl-C handler) for one sitting."""
        estop = EmergencyStop(self.rig, self.devices, self.clock)
        mfc_log = MfcLog()
        monitor = InterlockMonitor(
            self.rig,
            self.devices.mfcs,
            self.clock,
            estop,
            period_s=self.interlock_period_s,
            on_readings=mfc_log.add,
            flame=self.devices.flame,
            feed=self.feed,
        )
        ledger = HotTimeLedger(self.plan_dir, self.clock)
        monitor.on_flame = ledger.flame
        monitor.on_burning = ledger.tick
        session = Session(
            self.rig,
            self.devices,
            self.clock,
            monitor,
            estop,
            self.prompter,
            OperatorInterrupt(estop),
            self.setpoints,
            on_step=self.on_step,
            progress=self.progress,
            mfc_log=mfc_log,
            ledger=ledger,
            feed=self.feed,
        )
        return session

    # -- a view -----------------------------------------------------------------------------------
    def run_view(self, view: View) -> ViewResult:
        """Record every run of ``view`` still to record (see the module docstring)."""
        result = ViewResult(view.angle_deg)
        kinds = self.plan.runs_of(view)
        todo = self.todo(view)
        result.skipped = [k for k in kinds if k not in todo]
        for kind in result.skipped:
            log.info("view %+.1f: %s is complete (checksums verified), skipped", view.angle_deg, kind)
        if todo:
            self.check_disk(view, todo)
            for kind in todo:  # before anything is touched: bad files out of the way, never deleted
                angle = self.plan.run_view_angle_deg(view, kind)
                if self.layout.run_state(angle, kind, verify=True) != "complete":
                    result.set_aside += [str(p) for p in self.layout.set_aside_damaged(angle, kind)]
            s = self.session = self.new_session()
            sampler = self._live_sitting(s, view, todo)
            try:
                with s.interrupt:
                    self._sitting(s, view, todo, result)
                s.interrupt.check()  # a Ctrl-C during the last step: the view is done, the campaign stops
            finally:
                s.monitor.flame_on(False)  # every way out of a sitting has cut the fuel
                s.monitor.close()
                if sampler is not None:
                    sampler.close()
                    sample_sitting(self.feed, s)  # the sitting's last state stays on the page
        result.runs = {k: self._state(view, k) for k in kinds}
        return result

    def _live_sitting(self, s: Session, view: View, todo: list[str]) -> SittingSampler | None:
        """Publish the sitting (its view among the plan's, the runs to record) and start its sampler; the
        live view's safe stop asks this sitting's interrupt, as a first Ctrl-C does."""
        if self.feed is None:
            return None
        angles = [v.angle_deg for v in self.plan.views]
        self.feed.set("sitting", {"campaign": self.plan.name, "view_angle_deg": view.angle_deg,
                                  "view_index": angles.index(view.angle_deg), "views": angles, "runs": todo})  # fmt: skip
        self.feed.on_stop(s.interrupt.request)
        if self.feed.stop_requested is not None:  # asked for between two sittings
            s.interrupt.request(self.feed.stop_requested)
        return SittingSampler(self.feed, lambda: s).start()

    def _sitting(self, s: Session, view: View, todo: list[str], result: ViewResult) -> None:
        angle = view.angle_deg
        try:
            s.step(f"view {angle:+.1f}: start")
            safe_start(s)
            self._need(s, f"move the camera to {angle:g} deg and lock the hinge")
            cold = [k for k in COLD_KINDS if k in todo]
            last_calibration = next((k for k in reversed(cold) if k.startswith("calibration")), None)
            for kind in cold:
                if kind in PROMPT_BEFORE:
                    self._need(s, PROMPT_BEFORE[kind])
                self._record_checked(s, view, kind, result, False)
                if kind in PROMPT_AFTER:
                    self._need(s, PROMPT_AFTER[kind])
                if kind == last_calibration:
                    self._need(s, "remove the plate")
            hot = [k for k in HOT_KINDS if k in todo]
            if hot:
                for kind in hot:
                    last = kind == hot[-1]  # its frames download with the flame out
                    self._record_checked(
                        s, view, kind, result, last
                    )  # lights the flame first (ensure_hot_time)
                shutdown(s)
        except (OperatorStop, IgnitionError, PromptAborted) as exc:
            safe_stop(s, f"{type(exc).__name__}: {exc}")
            raise
        except BaseException as exc:
            if not s.estop.tripped:
                s.estop(f"{type(exc).__name__}: {exc}")
            raise

    def _record_checked(self, s: Session, view: View, kind: str, result: ViewResult, last_hot: bool) -> None:
        """Record ``kind``; when the gate finds it invalid, tell the operator at once and offer to record
        it again (up to :data:`MAX_RECORDINGS` in the sitting). ``last_hot``: the sitting's last hot run."""
        for attempt in range(1, MAX_RECORDINGS + 1):
            verdict = self._record(s, view, kind, last_hot)
            if verdict.valid:
                result.invalid.pop(kind, None)
                return
            result.invalid[kind] = list(verdict.reasons)
            told = f"the {kind} run of view {view.angle_deg:+g} is INVALID: {'; '.join(verdict.reasons)}"
            log.error("%s", told)
            if verdict.flameless_frames and s.monitor.flame_lit:
                extinguish(s)  # the flame went out while the fuel flowed: fuel off now; lit again to record
            if attempt == MAX_RECORDINGS:  # no: the sitting stops safely here
                self._need(s, f"{told}; it stays invalid (a resume records it again): go on")
                return
            if not s.ask(f"{told}; record it again", default=True):
                return
            if kind in PROMPT_BEFORE:
                self._need(s, PROMPT_BEFORE[kind])

    def _need(self, s: Session, message: str) -> None:
        if not s.ask(message, default=True):
            raise PromptAborted(f"{message!r} not done: aborted")

    # -- a run ----------------------------------------------------------------------------------
    def _request(self, kind: str) -> RunRequest:
        plan = self.plan
        common = {
            "resolution": tuple(plan.camera.resolution),
            "bit_depth": plan.camera.bit_depth,
            "shutter_s": plan.camera.shutter_s,
        }
        if kind.startswith("calibration"):
            return RunRequest(kind, plan.calibration.images, plan.calibration.frame_rate_hz, **common)
        section = getattr(plan, kind)  # dark, background, unforced, forced
        if kind in ("dark", "background"):
            return RunRequest(kind, section.frames, section.frame_rate_hz, **common)
        # hot runs record the pressures too (the forced run's channels and rate), for the frame times
        return RunRequest(
            kind,
            section.frames,
            section.frame_rate_hz,
            pressure_sample_rate_hz=plan.forced.pressure_sample_rate_hz,
            pressure_channels=tuple(plan.forced.pressure_channels),
            **common,
        )

    def _flat_requests(self) -> list[RunRequest]:
        """One software-triggered recording per flat level (the gate width is the shutter)."""
        plan, flat = self.plan, self.plan.flat
        return [
            RunRequest(
                "flat",
                flat.frames_per_level,
                flat.frame_rate_hz,
                tuple(plan.camera.resolution),
                plan.camera.bit_depth,
                shutter_s=gate_s,
            )  # fmt: skip
            for gate_s in flat.gate_widths_s
        ]

    def _run_toml(self, view: View, kind: str) -> str:
        section = "calibration" if kind.startswith("calibration") else kind
        data = {
            "campaign": self.plan.name,
            "view_angle_deg": view.angle_deg,
            "kind": kind,
            "flow": self.plan.flow.model_dump(mode="json"),
            "camera": self.plan.camera.model_dump(mode="json", exclude_none=True),
            section: getattr(self.plan, section).model_dump(mode="json", exclude_none=True),
        }
        return dump_toml(data)

    @staticmethod
    def _flame_samples(s: Session, t0_s: float, t1_s: float) -> list[tuple[float, bool]] | None:
        """The flame monitor's record ``(clock time s, flame seen)`` over a run's exposures, for the
        validity gate; None: no flame monitor record (the gate decides from the images).

        A run shorter than the monitor's period may hold no sample of its own: the last sample before
        it stands for it (a flame lost in between trips the interlock within one period).
        """
        samples = s.monitor.flame_log(t0_s, t1_s) or s.monitor.flame_log(-math.inf, t0_s)[-1:]
        return samples or None

    def _judge(self, s: Session, view: View, writer: RunWriter) -> Verdict:
        with writer.locked() as f:
            attrs = f["camera"].attrs
            t0, t1 = (
                float(attrs.get("recording_from_clock_s", 0.0)),
                float(attrs.get("recorded_until_clock_s", 0.0)),
            )
        backgrounds = [self.layout.run_path(view.angle_deg, k) for k in ("dark", "background")
                       if self.layout.run_state(view.angle_deg, k) == "complete"]  # fmt: skip
        flame = self._flame_samples(s, t0, t1) if writer.kind in HOT_KINDS else None
        return judge_open_run(
            writer, self.rig.daq.range_v, flame, background_signal(backgrounds), self.plan.validity
        )

    def _record(self, s: Session, view: View, kind: str, last_hot: bool = False) -> Verdict:
        request = self._request(kind) if kind != "flat" else None
        if kind in HOT_KINDS:
            needed = request.frames / request.frame_rate_hz + DAQ_MARGIN_S + HOT_STEP_MARGIN_S
            if kind == "forced":
                needed += TUNE_ALLOWANCE_S
            ensure_hot_time(s, needed)
        forcing = self._forcing(s, view) if kind == "forced" else None
        s.step(f"{kind}: open the run file")
        angle = self.plan.run_view_angle_deg(view, kind)
        path = self.layout.run_path(angle, kind)
        with RunWriter(
            path,
            kind,
            view_angle_deg=angle,
            rig_toml=self.rig_toml,
            run_toml=self._run_toml(view, kind),
            overwrite=self.overwrite,
        ) as writer:
            s.estop.abort_run = writer.abort
            try:
                write_snapshot(writer, s.devices)
                record_forcing(writer, *(forcing or (None, "")))
                if kind == "flat":
                    record_flat_run(s, writer, self._flat_requests(), s.mfc_log)
                else:
                    record_run(s, writer, request, s.mfc_log, flame_out_to_download=last_hot)
                s.step(f"{kind}: check the run")
                verdict = self._judge(s, view, writer)
                s.step(f"{kind}: close the run file")
                if not verdict.valid:
                    writer.invalid(list(verdict.reasons))
            except BaseException as exc:
                if isinstance(exc, (OperatorStop, PromptAborted)):
                    safe_stop(s, f"{type(exc).__name__}: {exc}")
                elif not s.estop.tripped:
                    s.estop(f"{kind} run failed: {type(exc).__name__}: {exc}")
                elif isinstance(exc, Exception) and not isinstance(exc, EmergencyStopped):
                    # the stop ran first, in the interlock thread, and closed what this thread was using
                    # (the run file, the camera): the trip is the error to report, not the closed file
                    report = s.estop.wait()
                    raise EmergencyStopped(f"emergency stop: {report.reason}") from exc
                raise
            finally:
                s.estop.abort_run = None
        if forcing is not None and s.devices.forcing is not None:
            s.step("forcing off")
            s.devices.forcing.outputs_off()
        return verdict

    def _forcing(self, s: Session, view: View) -> tuple[ForcingSetting, str]:
        """The forcing of the forced run, applied: ``(setting, where it came from)``.

        A saved setting is applied as is with ``retune_hot = false``; otherwise the forcing is tuned
        with the flame lit, to the saved setting's own target or else to the plan's
        (``target_spin_ratio``, ``amplitude_pa``, ``freq_hz``), and the result saved in ``tuning/``.
        """
        forced = self.plan.forced
        if s.devices.forcing is None:
            raise ConfigError("forced run: the rig has no forcing device (fgen)")
        saved = None
        if forced.setting is not None:
            path = Path(forced.setting)
            path = path if path.is_absolute() else self.plan_dir / path
            saved = load_setting(path)
            if not forced.retune_hot:
                s.step("forced: apply the saved forcing setting")
                apply_setting(s.devices.forcing, saved)
                return saved, f"saved setting {path}"
            target = TuningTarget(saved.target_sr, saved.target_amplitude_pa, saved.freq_hz)
        else:
            assert forced.target_spin_ratio is not None  # the plan's validator
            target = TuningTarget(forced.target_spin_ratio, forced.amplitude_pa, forced.freq_hz)
        s.step("forced: tune the forcing hot")
        name = view_dir_name(view.angle_deg)
        with RunWriter(
            self.layout.tuning_dir / f"hot_{name}.h5",
            "tuning",
            view_angle_deg=view.angle_deg,
            rig_toml=self.rig_toml,
            run_toml=self._run_toml(view, "forced"),
            overwrite=True,  # the tuning of this view's forced run; a rerun tunes again
        ) as writer:
            s.estop.abort_run = writer.abort
            try:
                write_snapshot(writer, s.devices)
                setting = self.tuner(s)(target, writer)
            finally:
                s.estop.abort_run = None
        out = save_setting(self.layout.tuning_dir / f"setting_{name}.toml", setting)
        log.info(
            "forcing setting saved to %s (SR %.3f, converged %s)", out, setting.spin_ratio, setting.converged
        )
        return setting, f"tuned hot ({out.relative_to(self.plan_dir)})"
