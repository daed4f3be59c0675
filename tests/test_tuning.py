"""Closed-loop forcing tuning against the simulated annulus (through the in-process sim adapters).

The adapters keep this sweep (targets x seeds x cold/hot) fast and deterministic on a ManualClock; the
same tuning over the wire-level TGA1244 and DAQ is tested in ``tests/test_sim_wiring.py``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from acquisition.forcing_setting import ForcingSetting, apply_setting, load_setting, save_setting
from acquisition.mode_response import ModeResponse, probe_design
from acquisition.protocols import PressureRecorder
from acquisition.tuning import (
    DriveGroup,
    TuningError,
    TuningOptions,
    TuningTarget,
    drive_groups,
    tune_forcing,
)
from acquisition.tuning_log import TuningRunLog
from acquisition.tuning_plot import plot_tuning
from analysis.modes import analyse_mode
from foundation.clock import ManualClock
from foundation.config import default_sim_rig
from foundation.errors import ConfigError
from foundation.runfile import RunWriter, open_run
from instruments.daq import DaqError
from instruments.protocols import ForcingOutput
from instruments.tga1244 import FgenError
from sim.forcing_adapters import SimForcingRig

FS = 12800.0  # 51.2 kS/s / 4: plenty for a 955 Hz mode, and quick
OPTIONS = TuningOptions(record_s=0.3, settle_s=0.1)


def sim(seed=2018, hot=False):
    rig = default_sim_rig()
    rig.sim.seed = seed
    clock = ManualClock()
    s = SimForcingRig.from_rig(rig, clock, sample_rate_hz=FS)
    s.acoustics.hot = hot
    return rig, s, clock


def tune(s, rig, clock, sr, amplitude_pa=400.0, options=OPTIONS, run_log=None):
    target = TuningTarget(sr, amplitude_pa, 955.0)
    return tune_forcing(s.output, s.recorder, drive_groups(rig.speakers), target, clock, options, run_log)


def measured(s, clock):
    p, rate = s.recorder.record(0.5)
    return analyse_mode(p, s.recorder.sensor_angles_deg, rate, freq_hz=955.0)


def test_adapters_implement_the_protocols():
    _, s, _ = sim()
    assert isinstance(s.output, ForcingOutput)
    assert isinstance(s.recorder, PressureRecorder)


@pytest.mark.parametrize("hot", [False, True], ids=["cold", "hot"])
@pytest.mark.parametrize("seed", [0, 3, 7, 2018])
@pytest.mark.parametrize("sr", [-1.0, -0.5, 0.0, 0.5, 1.0])
def test_reaches_any_target_within_ten_records(sr, seed, hot):
    rig, s, clock = sim(seed, hot)
    result = tune(s, rig, clock, sr)
    assert result.converged, result.reason
    assert result.iterations <= 10
    assert abs(result.spin_ratio - sr) <= 0.03
    assert abs(result.amplitude_pa - 400.0) <= 0.05 * 400.0
    # pairs stay in anti-phase at equal amplitude, within the generator limit (a pair may be off:
    # one pair alone is the least drive for some standing modes)
    ch = result.channels
    assert ch
    for a, b in ((1, 3), (2, 4)):
        assert (a in ch) == (b in ch)
        if a in ch:
            assert ch[a][0] == ch[b][0] <= 2.0
            assert abs((ch[a][1] - ch[b][1]) % 360.0 - 180.0) < 0.2
    # the setting is left on the generator and still gives the target
    check = measured(s, clock)
    assert abs(check.spin_ratio - sr) <= 0.03
    assert abs(check.amplitude_pa - 400.0) <= 0.05 * 400.0


def test_speaker_errors_are_really_large_in_these_cases():
    spread = [sim(seed)[1].acoustics for seed in (0, 3, 7, 2018)]
    assert max(np.max(np.abs(a.speaker_gain_errors)) for a in spread) > 0.25
    assert max(np.max(np.abs(a.speaker_phase_errors_deg)) for a in spread) > 25.0


def test_cold_setting_loses_its_spin_hot_and_a_hot_retune_recovers_it(tmp_path):
    rig, s, clock = sim(seed=5)
    cold = tune(s, rig, clock, 1.0)
    assert cold.converged
    path = save_setting(tmp_path / "forcing_setting.toml", ForcingSetting.from_result(cold, "cold"))
    # light the flame: the cold setting now gives a mixed mode, as in the thesis (SR = 1 -> 0.26)
    s.acoustics.hot = True
    s.output.outputs_off()
    apply_setting(s.output, load_setting(path))
    assert 0.2 <= measured(s, clock).spin_ratio <= 0.4
    hot = tune(s, rig, clock, 1.0)
    assert hot.converged and abs(hot.spin_ratio - 1.0) <= 0.03


@pytest.mark.parametrize("sr", [0.0, 1.0])
def test_unreachable_target_reports_best_result_honestly(sr):
    rig, s, clock = sim(seed=7, hot=True)
    result = tune(s, rig, clock, sr, amplitude_pa=1500.0)
    assert not result.converged
    assert result.iterations <= 10
    assert "limit is 2 Vpp" in result.reason
    assert result.amplitude_pa < 0.95 * 1500.0
    assert abs(result.spin_ratio - sr) <= 0.03  # the spin ratio is still met, at the largest drive
    assert max(v for v, _ in result.channels.values()) == pytest.approx(2.0, abs=0.01)
    report = result.to_json()
    assert report["converged"] is False and report["iterations"] == result.iterations
    # the best setting is what the generator is left at
    assert abs(measured(s, clock).amplitude_pa - result.amplitude_pa) <= 0.03 * result.amplitude_pa


def test_run_file_holds_every_probe_and_iteration(tmp_path):
    rig, s, clock = sim()
    path = tmp_path / "tuning" / "forcing.h5"
    with RunWriter(path, "tuning") as writer:
        result = tune(s, rig, clock, 0.5, run_log=TuningRunLog(writer))
    with open_run(path) as f:
        steps = f["forcing/steps"]
        kinds = [k.decode() for k in steps["kind"][:]]
        assert kinds == [st.kind for st in result.steps]
        assert kinds[:4] == ["probe"] * 4
        assert np.allclose(steps["spin_ratio"][:], [st.spin_ratio for st in result.steps])
        assert steps["amplitude_vpp"].shape == (result.iterations, 4)
        assert steps["a_plus_pa"].attrs["units"] == "Pa"
        assert f["forcing"].attrs["converged"] == result.converged
        assert json.loads(f["forcing"].attrs["result_json"])["iterations"] == result.iterations
        last = f[f"daq/step_{result.iterations - 1:02d}/pressure_pa"]
        assert last.shape == (int(0.3 * FS), 3) and last.attrs["units"] == "Pa"
        assert np.allclose(last.attrs["sensor_angles_deg"], [0.0, 120.0, 240.0])


def test_setting_file_round_trip_and_validation(tmp_path):
    rig, s, clock = sim()
    result = tune(s, rig, clock, -0.5)
    setting = ForcingSetting.from_result(result, "cold")
    path = save_setting(tmp_path / "s.toml", setting)
    assert load_setting(path) == setting
    bad = path.read_text().replace("channel = 1", "channel = 7")
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(ConfigError, match="channels.0.channel = 7"):
        load_setting(tmp_path / "bad.toml")


def test_exception_switches_the_outputs_off():
    rig, s, clock = sim()

    class FailingRecorder:
        sensor_angles_deg = s.recorder.sensor_angles_deg

        def __init__(self):
            self.calls = 0

        def record(self, duration_s):
            self.calls += 1
            if self.calls == 3:
                raise OSError("DAQ unplugged")
            return s.recorder.record(duration_s)

    with pytest.raises(OSError, match="unplugged"):
        tune_forcing(
            s.output,
            FailingRecorder(),
            drive_groups(rig.speakers),
            TuningTarget(0.0, 300.0, 955.0),
            clock,
            OPTIONS,
        )
    assert all(not s.acoustics.drive(c).on for c in (1, 2, 3, 4))


def test_refusals_name_the_value():
    rig, s, clock = sim()
    with pytest.raises(TuningError, match="spin_ratio = 1.5"):
        TuningTarget(1.5, 400.0, 955.0)
    with pytest.raises(TuningError, match="probe_vpp = 3.0"):
        TuningOptions(probe_vpp=3.0)
    with pytest.raises(TuningError, match="at least 2 are needed"):
        tune_forcing(s.output, s.recorder, [DriveGroup((1, 3), (0.0, 180.0))], TuningTarget(0, 1, 955), clock)
    with pytest.raises(TuningError, match="max_iterations = 4"):
        tune(s, rig, clock, 0.0, options=TuningOptions(max_iterations=4))


def test_phase_retrieval_recovers_responses_up_to_a_phase_per_wave():
    rng = np.random.default_rng(4)
    b_plus, b_minus = (
        rng.normal(size=2) + 1j * rng.normal(size=2),
        rng.normal(size=2) + 1j * rng.normal(size=2),
    )
    probes = [0.5 * d for d in probe_design(2)]
    model = ModeResponse.identify(
        probes, [abs(b_plus @ d) for d in probes], [abs(b_minus @ d) for d in probes], 0.5
    )
    for true, fitted in ((b_plus, model.b_plus), (b_minus, model.b_minus)):
        ratio = fitted / true
        assert np.allclose(np.abs(ratio), 1.0, atol=1e-6)
        assert np.allclose(ratio, ratio[0], atol=1e-6)  # one common phase
    drives = np.array([0.7, 0.4 - 0.3j])
    assert model.predict(drives) == pytest.approx((abs(b_plus @ drives), abs(b_minus @ drives)), rel=1e-6)


def test_plot_is_a_png(tmp_path):
    rig, s, clock = sim()
    results = {f"SR {sr:+.1f}": tune(s, rig, clock, sr) for sr in (1.0, 0.0)}
    path = plot_tuning(results, tmp_path / "tuning.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_tune_forcing_sim(tmp_path, capsys):
    from ctc import rig_session
    from ctc.cli import tune as tune_cli

    parser = argparse.ArgumentParser()
    tune_cli.register(parser.add_subparsers())
    run_file = tmp_path / "tuning" / "forcing.h5"
    args = parser.parse_args(
        ["tune-forcing", "--sim", "--hot", "--target-sr", "0.5", "--amplitude-pa", "350", "--record-s", "0.2",
         "--settle-s", "0.05", "--run-file", str(run_file), "--plot", str(tmp_path / "sr.png")]
    )  # fmt: skip
    code = args.func(args)
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["converged"] is True
    assert abs(report["spin_ratio"] - 0.5) <= 0.03
    assert set(report["channels"]) == {"1", "2", "3", "4"}
    assert {"amplitude_vpp", "phase_deg"} <= set(report["channels"]["1"])
    assert run_file.exists() and (tmp_path / "sr.png").exists()
    setting = load_setting(tmp_path / "tuning" / "forcing_setting.toml")
    assert setting.condition == "hot" and setting.converged
    # unreachable devices: clear one-line errors naming the endpoint, not a traceback
    rig = default_sim_rig()
    rig.fgen.resource = "ASRL/dev/no-such-tty::INSTR"
    with pytest.raises(FgenError, match="no-such-tty"):
        rig_session.build_forcing_output(rig)
    with pytest.raises(DaqError, match="daq.endpoint = 'sim://daq'"):
        rig_session.build_pressure_recorder(rig)


def test_cli_tune_forcing_refuses_a_target_above_the_pressure_limit(tmp_path, capsys):
    from ctc.cli.main import main

    run_file = tmp_path / "t.h5"
    code = main(
        ["tune-forcing", "--sim", "--target-sr", "0.5", "--amplitude-pa", "5000", "--run-file", str(run_file)]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and not run_file.exists()
    assert err == [
        "ctc: error: --amplitude-pa = 5000: allowed 0..1000 Pa (above it the pressure interlock trips: "
        "safety.max_pressure_amplitude_pa)"
    ]
