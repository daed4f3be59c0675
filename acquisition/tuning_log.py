"""Writes a tuning into a run file (``kind = "tuning"``): every probe and iteration.

Layout (``docs/forcing-tuning.md``):

- ``/forcing`` attributes: target, options, drive groups, and at the end ``converged``, ``reason``,
  ``best_step``, ``result_json`` and ``model_json`` (the identified responses).
- ``/forcing/steps/<name>``: one row per record: ``kind``, ``amplitude_vpp`` and ``phase_deg`` per
  channel (columns in ``channels`` order, NaN = off), ``a_plus_pa``, ``a_minus_pa``, ``spin_ratio``,
  ``amplitude_pa``, ``nodal_drift_rad_s``, ``predicted_a_plus_pa``, ``predicted_a_minus_pa``, ``limited``.
- ``/daq/step_NN/pressure_pa``: the record of step NN, (samples, sensors), with ``sample_rate_hz`` and
  ``sensor_angles_deg`` attributes.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import h5py
import numpy as np

from foundation.runfile import RunWriter

if TYPE_CHECKING:
    from acquisition.tuning import DriveGroup, TuningOptions, TuningResult, TuningStep, TuningTarget

_SCALARS = (
    ("a_plus_pa", "Pa"),
    ("a_minus_pa", "Pa"),
    ("spin_ratio", "1"),
    ("amplitude_pa", "Pa"),
    ("nodal_drift_rad_s", "rad/s"),
    ("predicted_a_plus_pa", "Pa"),
    ("predicted_a_minus_pa", "Pa"),
)


class TuningRunLog:
    """Records a tuning into an open :class:`foundation.runfile.RunWriter`."""

    def __init__(self, writer: RunWriter) -> None:
        self.writer = writer
        self.channels: list[int] = []

    def start(self, target: TuningTarget, options: TuningOptions, groups: list[DriveGroup]) -> None:
        self.channels = sorted({c for g in groups for c in g.channels})
        w = self.writer
        w.set_attrs(
            "forcing",
            target_sr=target.spin_ratio,
            target_amplitude_pa=target.amplitude_pa,
            freq_hz=target.freq_hz,
            channels=np.array(self.channels),
            groups_json=json.dumps(
                [{"channels": g.channels, "phase_offsets_deg": g.phase_offsets_deg} for g in groups]
            ),
            options_json=json.dumps(options.__dict__),
        )
        n = len(self.channels)
        w.create_growing("forcing/steps/kind", (), h5py.string_dtype(), "")
        w.create_growing(
            "forcing/steps/amplitude_vpp", (n,), np.float64, "Vpp", channels=np.array(self.channels)
        )
        w.create_growing("forcing/steps/phase_deg", (n,), np.float64, "deg", channels=np.array(self.channels))
        for name, units in _SCALARS:
            w.create_growing(f"forcing/steps/{name}", (), np.float64, units)
        w.create_growing("forcing/steps/limited", (), np.bool_, "")
        w.log_event(
            f"tuning started: target SR {target.spin_ratio:+.3f}, {target.amplitude_pa:g} Pa, "
            f"{target.freq_hz:g} Hz"
        )

    def record_step(
        self, step: TuningStep, pressure_pa: np.ndarray, sample_rate_hz: float, angles_deg: np.ndarray
    ) -> None:
        w = self.writer
        amp = [step.channels.get(c, (np.nan, np.nan))[0] for c in self.channels]
        phase = [step.channels.get(c, (np.nan, np.nan))[1] for c in self.channels]
        predicted = step.predicted_pa or (np.nan, np.nan)
        values = {
            "a_plus_pa": step.a_plus_pa,
            "a_minus_pa": step.a_minus_pa,
            "spin_ratio": step.spin_ratio,
            "amplitude_pa": step.amplitude_pa,
            "nodal_drift_rad_s": step.nodal_drift_rad_s,
            "predicted_a_plus_pa": predicted[0],
            "predicted_a_minus_pa": predicted[1],
        }
        w.append("forcing/steps/kind", np.array([step.kind], dtype=object))
        w.append("forcing/steps/amplitude_vpp", np.array([amp]))
        w.append("forcing/steps/phase_deg", np.array([phase]))
        for name, value in values.items():
            w.append(f"forcing/steps/{name}", np.array([value]))
        w.append("forcing/steps/limited", np.array([step.limited]))
        w.write_dataset(
            f"daq/step_{step.index:02d}/pressure_pa",
            np.asarray(pressure_pa, dtype=np.float32),
            "Pa",
            sample_rate_hz=float(sample_rate_hz),
            sensor_angles_deg=np.asarray(angles_deg, dtype=float),
            kind=step.kind,
        )
        w.log_event(
            f"step {step.index} ({step.kind}): SR {step.spin_ratio:+.3f}, "
            f"amplitude {step.amplitude_pa:.1f} Pa"
        )

    def finish(self, result: TuningResult) -> None:
        self.writer.set_attrs(
            "forcing",
            converged=result.converged,
            reason=result.reason,
            best_step=result.best.index,
            result_json=json.dumps(result.to_json()),
            model_json=json.dumps(result.model),
        )
        self.writer.log_event(f"tuning finished: converged={result.converged} ({result.reason})")
