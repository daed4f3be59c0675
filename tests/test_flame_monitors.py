"""The flame monitor's backends on the wire-level simulated rig: a photodiode on a second DAQ module and
the combustion-noise detector on the Kulite pressures; each trips a sitting on a flame-out."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from sequencer_support import fast_rig, sim_bench, wait_until, write_small_plan

from acquisition.plan import load_plan
from foundation.config import RigConfig, default_sim_rig
from foundation.config.loader import validate
from foundation.errors import CtcError
from foundation.layout import CampaignLayout
from instruments.flame_acoustic import AcousticFlameDetector, broadband_noise_pa
from instruments.flame_daq import DaqFlameSensor
from sim.annulus import AnnulusAcoustics

UNFORCED_ONLY = '{angle_deg = 0.0, runs = ["unforced"]}'


def rig_with(flame_monitor: dict) -> RigConfig:
    data = fast_rig(clock_speed=4.0).model_dump(mode="json", exclude_none=True)
    data["flame_monitor"] = flame_monitor
    return validate(RigConfig, data, "<flame monitor test rig>")


def flame_out_during_the_unforced_run(bench, tmp_path, light_by_hand: bool):
    """A sitting whose flame blows out as the unforced run records; returns (session, flame-out time)."""
    plan = load_plan(write_small_plan(tmp_path, UNFORCED_ONLY, unforced_frames=100))
    model = bench.model

    def light():  # the operator's lighter, once the mixture burns
        wait_until(bench, lambda: model.ignite(), 3.0)

    def hook(step):
        if step == "ignite" and light_by_hand:
            threading.Thread(target=light, daemon=True).start()
        if step == "unforced: record":
            bench.clock.sleep(0.3)  # let the run settle: the recorder streams its blocks
            read_volts = getattr(bench.devices.flame.target, "read_volts", None)
            if read_volts is not None:
                acquisition.session.lit_volts = read_volts()
            model.inject_flameout("spontaneous")

    acquisition = bench.acquisition(plan, tmp_path, on_step=hook)
    with pytest.raises(CtcError, match="interlock flame"):
        acquisition.run_view(plan.views[0])
    assert CampaignLayout(tmp_path).run_state(0.0, "unforced") == "aborted"
    return acquisition.session, model.flameouts[-1][0]


@pytest.mark.parametrize("polarity", ["high", "low"])
def test_a_photodiode_on_a_second_daq_module_sees_the_flame_and_trips_on_a_flame_out(tmp_path, polarity):
    rig = rig_with({"backend": "daq", "channel": "ai0", "threshold_v": 2.0, "polarity": polarity})
    with sim_bench(rig) as bench:
        sensor = bench.devices.flame.target
        assert isinstance(sensor, DaqFlameSensor)
        assert sensor.flame_lit() is False
        dark_v = sensor.last_volts
        s, flameout_s = flame_out_during_the_unforced_run(bench, tmp_path, light_by_hand=False)
        assert s.monitor.tripped.time_s - flameout_s <= 0.5
        lit_v = s.lit_volts  # read by the hook while the flame burnt (it lit because the detector saw it)
        assert (lit_v > 2.0 > dark_v) == (polarity == "high") and (lit_v < 2.0 < dark_v) == (
            polarity == "low"
        )


def test_combustion_noise_tells_a_burning_chamber_from_a_cold_one_under_forcing():
    acoustics = AnnulusAcoustics.from_rig(default_sim_rig())
    t = np.arange(2560) / 51200.0
    tone = 400.0 * np.sin(2 * np.pi * 955.0 * t)[:, None]  # a forcing tone far above the noise
    acoustics.hot = True
    hot = broadband_noise_pa(acoustics.pressures_pa(t) + tone)
    acoustics.hot = False
    cold = broadband_noise_pa(acoustics.pressures_pa(t) + tone)
    params = acoustics.params
    assert abs(hot - params.hot_noise_pa) < 0.15 * params.hot_noise_pa
    assert abs(cold - params.noise_pa) < 0.15 * params.noise_pa
    detector = AcousticFlameDetector(_Clock(), noise_threshold_pa=11.5, max_age_s=0.5)
    assert detector.flame_lit() is None  # nothing recorded yet: it cannot say
    assert detector.feed(acoustics.pressures_pa(t) + tone) is False
    detector.clock.t = 0.6
    assert detector.flame_lit() is None  # the verdict is stale once no record comes


class _Clock:
    t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, duration_s: float) -> None:
        self.t += duration_s


def test_the_pressure_detector_trips_a_sitting_on_a_flame_out_while_the_daq_records(tmp_path):
    with sim_bench(rig_with({"backend": "pressure"})) as bench:
        assert isinstance(bench.devices.flame.target, AcousticFlameDetector)
        s, flameout_s = flame_out_during_the_unforced_run(bench, tmp_path, light_by_hand=True)
        block_s = 0.1  # the recorder's DAQ block: the detector judges one block at a time
        assert s.monitor.tripped.time_s - flameout_s <= 2 * block_s + 0.5
