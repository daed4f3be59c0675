"""The sequencer's forcing tuner: the closed-loop tuning (:func:`acquisition.tuning.tune_forcing`) run
with the flame lit, inside a session, before a forced run.

The hot chamber changes the speakers' responses (the thesis tuned cold to SR = 1 and measured 0.26
hot), so a forced run re-tunes with the flame burning ("re-tuned hot"). :class:`ClosedLoopTuner` runs
the tuning on the session's devices:

- the generator (``devices.forcing``), its Vpp limit the smaller of ``fgen.limits.max_amplitude_vpp``
  and the driver's ``amplitude_limit_vpp`` (the unverified ceiling when the unit's load could not be
  read back);
- the pressures from ``devices.daq`` through the rig's Kulite chain (:class:`DaqPressureRecorder`),
  every record's amplitude reported to the pressure interlock;
- every wait of the tuning is a :meth:`Session.wait`, so an interlock trip or a Ctrl-C during the
  tuning stops it (``tune_forcing`` switches the outputs off before the error propagates);
- the tuning's records into the run file (kind ``tuning``) the sequencer opens for it, if any.

It returns the :class:`~acquisition.forcing_setting.ForcingSetting` of the best step (``condition =
"hot"``), left applied on the generator.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Protocol

from acquisition.forcing_setting import ForcingSetting
from acquisition.pressure_recorder import DaqPressureRecorder
from acquisition.session import Session
from acquisition.tuning import TuningOptions, TuningTarget, drive_groups, tune_forcing
from acquisition.tuning_log import TuningRunLog
from foundation.errors import ConfigError
from foundation.runfile import RunWriter
from instruments.kulite import KuliteChain

log = logging.getLogger(__name__)


class Tuner(Protocol):
    """Tune the forcing now (flame lit) to ``target`` and leave the result applied."""

    def __call__(self, target: TuningTarget, writer: RunWriter | None = None) -> ForcingSetting: ...


@dataclass
class SessionClock:
    """The session's clock whose sleeps are :meth:`Session.wait` (trips and Ctrl-C noticed every tick)."""

    session: Session

    def now(self) -> float:
        return self.session.clock.now()

    def sleep(self, duration_s: float) -> None:
        self.session.wait(duration_s)


class ClosedLoopTuner:
    """``tune_forcing`` on a session's generator and DAQ (see the module docstring)."""

    def __init__(self, session: Session, options: TuningOptions | None = None) -> None:
        self.session = session
        self.options = options

    def __call__(self, target: TuningTarget, writer: RunWriter | None = None) -> ForcingSetting:
        s = self.session
        rig, forcing, daq = s.rig, s.devices.forcing, s.devices.daq
        if forcing is None or daq is None:
            raise ConfigError("forced run: tuning needs the rig's function generator (fgen) and DAQ")
        recorder = DaqPressureRecorder(
            daq,
            KuliteChain(rig.sensors),
            rig.daq.sample_rate_hz,
            range_v=rig.daq.range_v,
            on_pressure=s.monitor.report_pressure,  # the pressure interlock and a combustion-noise flame monitor
        )
        options = self.options or TuningOptions(
            max_amplitude_vpp=min(rig.fgen.limits.max_amplitude_vpp, forcing.amplitude_limit_vpp)
        )
        groups = drive_groups(rig.speakers)
        clock = SessionClock(s)
        run_log = TuningRunLog(writer) if writer is not None else None
        result = tune_forcing(forcing, recorder, groups, target, clock, options, run_log, s.feed)
        level = logging.INFO if result.converged else logging.WARNING
        log.log(
            level,
            "hot tuning: SR %.3f, %.0f Pa after %d records (target SR %.2f, %.0f Pa): %s",
            result.spin_ratio,
            result.amplitude_pa,
            result.iterations,
            target.spin_ratio,
            target.amplitude_pa,
            "converged" if result.converged else f"not converged ({result.reason})",
        )
        return ForcingSetting.from_result(result, "hot")
