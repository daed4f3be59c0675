"""A small forced run for the pipeline tests: blank 4x4 frames with the simulator's pressures and pulses."""

from __future__ import annotations

import numpy as np

from foundation.runfile import RunWriter
from sim.exposure_pulses import exposure_voltage
from sim.synthetic_campaign import SyntheticCampaign

SIM = SyntheticCampaign(n_frames=400)


def write_forced(
    path, sim=SIM, *, pressure_units="Pa", pressure_s=None, pulses=True, names=("P1", "P2", "P3")
):
    """A forced run with 4x4 blank frames, the simulator's pressures and exposure pulses."""
    fs = sim.sample_rate_hz
    starts = sim.exposure_starts_s(0)
    n = int(np.ceil((starts[-1] + 0.008) * fs))
    t = (np.arange(n) - sim.filter_delay_samples) / fs
    pressure = sim.pressure_pa(t, np.random.default_rng(0)).astype(np.float32)
    if pressure_s is not None:
        pressure = pressure[: int(pressure_s * fs)]
    with RunWriter(path, "forced", view_angle_deg=0.0) as run:
        run.create_frames(4, 4, 12, frame_rate_hz=sim.frame_rate_hz, shutter_s=sim.gate_s, trigger_time_s=0.0)
        run.append_frames(
            np.zeros((sim.n_frames, 4, 4), np.uint16), np.arange(sim.n_frames) / sim.frame_rate_hz
        )
        run.write_dataset("daq/pressure_pa", pressure, pressure_units)
        volts = exposure_voltage(starts, sim.gate_s, sample_rate_hz=fs, n_samples=n,
                                 filter_delay_samples=sim.filter_delay_samples)  # fmt: skip
        run.write_dataset("daq/exposure_v", volts if pulses else np.zeros(n), "V")
        run.set_attrs("daq", sample_rate_hz=fs, filter_delay_samples=sim.filter_delay_samples,
                      sensor_names=list(names), sensor_angles_deg=np.asarray(sim.sensor_angles_deg))  # fmt: skip
    return path
