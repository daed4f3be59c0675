"""``ctc flows``, ``ctc mfc`` and ``ctc sim serve``, in-process and as subprocesses."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ctc.cli.main import main
from ctc.cli.mfc_guard import NOT_CHECKED_WITHOUT_RIG
from foundation.clock import ScaledClock
from foundation.config import load_rig
from foundation.config.writer import dump_toml
from instruments.digital import SimLinkDigitalLine
from instruments.solenoid import FuelSolenoid
from sim.serve import running_sim_rig

ROOT = Path(__file__).resolve().parents[1]
KEYS = [
    "unit",
    "pressure",
    "temperature",
    "volumetric_flow",
    "mass_flow",
    "setpoint",
    "gas",
    "status",
    "units",
]


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_flows_prints_the_design_figures(capsys):
    code, out, _ = run(capsys, "flows", "--velocity-m-s", "18", "--phi", "0.95", "--sim", "--json")
    result = json.loads(out)
    assert code == 0
    assert result["fuel_slpm"] == pytest.approx(25.0, rel=0.01)
    assert result["air_slpm"] == pytest.approx(376.0, rel=0.01)
    code, out, _ = run(capsys, "flows", "--velocity-m-s", "18", "--phi", "0.95", "--sim")
    assert "C2H4" in out and "24.96 SLPM" in out and "376.20 SLPM" in out


def test_flows_refused_before_any_device(capsys, tmp_path):
    rig = tmp_path / "rig.toml"
    rig.write_text(
        (ROOT / "foundation/data/sim_rig.toml").read_text().replace("sim://alicat", "/dev/nonexistent-port")
    )
    code, out, err = run(
        capsys, "flows", "--velocity-m-s", "18", "--phi", "1.6", "--rig", str(rig), "--apply"
    )
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [
        "ctc: error: equivalence ratio phi = 1.6: allowed 0.5..1.3 (safety.phi_min/phi_max)"
    ]


def test_flows_apply_on_the_embedded_sim(capsys):
    code, out, _ = run(capsys, "flows", "--velocity-m-s", "18", "--phi", "0.95", "--sim", "--apply", "--json")
    result = json.loads(out)
    assert code == 0 and result["applied"] == "air and fuel"
    assert result["readings"]["fuel"]["setpoint"] == pytest.approx(24.96)
    assert result["air_readings_slpm"]["air1"] == pytest.approx(313.5, rel=0.05)


def _write_live(rig, path: Path, real: bool = False) -> Path:
    data = rig.model_dump(mode="json", exclude_none=True)
    if real:
        data.pop("sim")  # the same endpoints, but presented as a real rig
    path.write_text(dump_toml(data), encoding="utf-8")
    return path


def test_flows_apply_on_a_real_rig_sets_air_only(capsys, sim_rig, tmp_path):
    with running_sim_rig(sim_rig, ScaledClock(20.0)) as (live, model):
        rig_file = _write_live(live, tmp_path / "real.toml", real=True)
        assert not load_rig(rig_file).is_simulated
        code, out, _ = run(
            capsys,
            "flows",
            "--velocity-m-s",
            "18",
            "--phi",
            "0.95",
            "--rig",
            str(rig_file),
            "--apply",
            "--json",
        )
        assert code == 0 and json.loads(out)["applied"].startswith("air")
        assert model.flows["air1"].setpoint_slpm == pytest.approx(313.5)
        assert model.flows["fuel"].setpoint_slpm == 0.0


def test_mfc_read_set_gas(capsys, sim_rig, tmp_path):
    with running_sim_rig(sim_rig, ScaledClock(20.0)) as (live, model):
        port = live.mfc["air1"].port
        code, out, _ = run(capsys, "mfc", "--port", port, "--unit", "A", "read")
        reading = json.loads(out)
        assert code == 0 and list(reading) == KEYS
        assert reading["unit"] == "A" and reading["gas"] == "Air" and reading["units"]["mass_flow"] == "SLPM"
        code, out, err = run(capsys, "mfc", "--port", port, "--unit", "A", "--no-rig", "set", "120")
        assert code == 0 and json.loads(out)["setpoint"] == 120.0
        assert err.strip() == f"ctc: warning: {NOT_CHECKED_WITHOUT_RIG}"
        code, out, _ = run(capsys, "mfc", "--port", port, "--unit", "B", "--no-rig", "gas", "N2")
        assert code == 0 and json.loads(out)["gas"] == "N2"
        # fuel is refused while too little air flows, allowed once enough does
        rig_file = _write_live(live, tmp_path / "live.toml")
        code, out, err = run(
            capsys, "mfc", "--port", port, "--unit", "C", "--rig", str(rig_file), "set", "25"
        )
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "refused" in err
        model.flows["air1"].set_setpoint(model.now(), 376.0)
        time.sleep(0.2)  # 4 s simulated: the air settles
        code, out, _ = run(capsys, "mfc", "--port", port, "--unit", "C", "--rig", str(rig_file), "set", "25")
        assert code == 0 and json.loads(out)["setpoint"] == 25.0


def test_mfc_read_of_a_meter_needs_no_flag(capsys):
    """`ctc mfc --port P --unit D read` on a meter: the driver tells it from a controller (??M*)."""
    from foundation.config import load_rig_text
    from foundation.config.loader import default_sim_rig_path

    meter = '[mfc.meter]\nrole = "air"\nport = "sim://alicat"\nunit_id = "D"\nfull_scale_slpm = 100.0\n'
    rig = load_rig_text(default_sim_rig_path().read_text() + meter + 'gas = "Air"\ncontroller = false\n')
    with running_sim_rig(rig, ScaledClock(20.0)) as (live, _):
        port = live.mfc["meter"].port
        code, out, err = run(capsys, "mfc", "--port", port, "--unit", "D", "read")
        assert code == 0, err
        assert json.loads(out)["setpoint"] is None and json.loads(out)["unit"] == "D"
        code, out, _ = run(capsys, "mfc", "--port", port, "--unit", "D", "--meter", "read")
        assert code == 0 and json.loads(out)["setpoint"] is None


def test_mfc_errors_are_one_line(capsys):
    code, out, err = run(capsys, "mfc", "--port", "/dev/nonexistent-port", "read")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "cannot open serial port '/dev/nonexistent-port'" in err
    code, out, err = run(capsys, "mfc", "--sim", "--name", "fuel", "set", "10")
    assert code == 2 and "air flowing is" in err and len(err.strip().splitlines()) == 1
    code, out, err = run(capsys, "mfc", "--sim", "--name", "air1", "set", "600")
    assert code == 2 and "outside 0..500 SLPM" in err


def test_mfc_over_modbus(capsys, sim_rig):
    text = (ROOT / "foundation/data/sim_rig.toml").read_text()
    text = text.replace(
        'transport = "serial"\nport = "sim://alicat"\nunit_id = "B"',
        'transport = "modbus_tcp"\nhost = "sim://alicat-modbus"\ndevice_id = 2\nunit_id = "B"',
    )
    from foundation.config import load_rig_text

    rig = load_rig_text(text)
    with running_sim_rig(rig, ScaledClock(20.0)) as (live, _model):
        endpoint = f"{live.mfc['air2'].host}:{live.mfc['air2'].tcp_port}"
        code, out, _ = run(capsys, "mfc", "--modbus", endpoint, "--device-id", "2", "--no-rig", "set", "50")
        reading = json.loads(out)
        assert code == 0 and list(reading) == KEYS and reading["setpoint"] == pytest.approx(50.0)


def test_sim_serve_in_another_process(capsys, tmp_path):
    out_rig, ready = tmp_path / "live.toml", tmp_path / "live.ready"
    ready.write_text('{"pid": 999999999}')  # a dead server's file: never taken as ready
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ctc",
            "sim",
            "serve",
            "--write-rig",
            str(out_rig),
            "--ready-file",
            str(ready),
        ],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert main(["sim", "wait", str(ready), "--timeout-s", "300"]) == 0
        assert json.loads(ready.read_text())["pid"] == server.pid
        endpoints = json.loads(server.stdout.readline())
        live = load_rig(out_rig)
        assert endpoints["mfc"]["air1"] == live.mfc["air1"].port and live.sim.link == endpoints["simlink"]
        code, out, _ = run(
            capsys,
            "flows",
            "--velocity-m-s",
            "18",
            "--phi",
            "0.95",
            "--rig",
            str(out_rig),
            "--apply",
            "--json",
        )
        assert code == 0 and json.loads(out)["applied"] == "air and fuel"
        code, out, _ = run(capsys, "mfc", "--rig", str(out_rig), "--name", "fuel", "read")
        assert json.loads(out)["setpoint"] == pytest.approx(24.96)
    finally:
        server.send_signal(signal.SIGTERM)
        assert server.wait(10.0) == 0
    assert not ready.exists()
    assert main(["sim", "wait", str(ready), "--timeout-s", "0.2"]) == 2
    assert "no running `ctc sim serve` wrote" in capsys.readouterr().err


def _one_line_refusal(code: int, out: str, err: str, *words: str) -> None:
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("ctc: error: ") and all(word in err for word in words), err


def test_manual_commands_carry_the_interlocks_whatever_the_spelling(capsys, sim_rig, tmp_path):
    clock = ScaledClock(20.0)
    with running_sim_rig(sim_rig, clock) as (live, model):
        port = live.mfc["fuel"].port
        rig_file = str(_write_live(live, tmp_path / "live.toml"))
        spelled = port.replace("/dev/pts/", "/dev/pts/./")
        assert spelled != port
        # fuel with no air flowing, the port spelled differently: still the rig's fuel unit
        result = run(capsys, "mfc", "--rig", rig_file, "--port", spelled, "--unit", "C", "set", "10")
        _one_line_refusal(*result, "fuel setpoint 10 SLPM refused", "air flowing is")
        # without a rig file a change needs --no-rig
        result = run(capsys, "mfc", "--port", port, "--unit", "C", "set", "12")
        _one_line_refusal(*result, "needs --rig", "--no-rig")
        # a unit the rig does not list cannot be changed under --rig
        result = run(capsys, "mfc", "--rig", rig_file, "--port", port, "--unit", "D", "set", "1")
        _one_line_refusal(*result, "lists no unit at", "unit D")
        # the fuel unit's gas stays the rig's fuel, by name or Alicat index
        for gas in ("Air", "0"):
            result = run(capsys, "mfc", "--rig", rig_file, "--name", "fuel", "gas", gas)
            _one_line_refusal(*result, f"gas {gas!r} for mfc.fuel refused", "'C2H4'")
        assert model.flows["fuel"].setpoint_slpm == 0.0
        # fuel flowing at 10 SLPM with enough air: the air cannot be cut under it
        solenoid = FuelSolenoid(
            SimLinkDigitalLine.connect(live.sim.link, live.solenoid.line), live.solenoid.heartbeat_period_s
        )
        solenoid.open()
        try:
            model.flows["air1"].set_setpoint(model.now(), 376.0)
            clock.sleep(2.0)
            code, out, _ = run(capsys, "mfc", "--rig", rig_file, "--name", "fuel", "set", "10")
            assert code == 0 and json.loads(out)["setpoint"] == 10.0
            clock.sleep(2.0)
            assert model.fuel_slpm() > 9.0
            result = run(capsys, "mfc", "--rig", rig_file, "--name", "air1", "set", "0")
            _one_line_refusal(*result, "air setpoint 0 SLPM for mfc.air1 refused", "SLPM of fuel flows")
            spelled_air = live.mfc["air1"].port.replace("/dev/pts/", "/dev/pts/./")
            result = run(capsys, "mfc", "--rig", rig_file, "--port", spelled_air, "--unit", "A", "set", "0")
            _one_line_refusal(*result, "air setpoint 0 SLPM for mfc.air1 refused")
            assert model.flows["air1"].setpoint_slpm == 376.0
            code, out, _ = run(
                capsys, "mfc", "--rig", rig_file, "--name", "air1", "set", "350"
            )  # still enough
            assert code == 0 and json.loads(out)["setpoint"] == 350.0
        finally:
            solenoid.close()
            model.flows["fuel"].set_setpoint(model.now(), 0.0)


def test_modbus_unit_is_identified_whatever_the_host_is_called(capsys, tmp_path):
    text = (
        (ROOT / "foundation/data/sim_rig.toml")
        .read_text()
        .replace(
            'transport = "serial"\nport = "sim://alicat"\nunit_id = "C"',
            'transport = "modbus_tcp"\nhost = "sim://alicat-modbus"\ndevice_id = 3\nunit_id = "C"',
        )
    )
    from foundation.config import load_rig_text

    with running_sim_rig(load_rig_text(text), ScaledClock(20.0)) as (live, model):
        rig_file = str(_write_live(live, tmp_path / "live.toml"))
        assert live.mfc["fuel"].host == "127.0.0.1"
        endpoint = f"localhost:{live.mfc['fuel'].tcp_port}"
        result = run(capsys, "mfc", "--rig", rig_file, "--modbus", endpoint, "--device-id", "3", "set", "10")
        _one_line_refusal(*result, "fuel setpoint 10 SLPM refused")
        assert model.flows["fuel"].setpoint_slpm == 0.0
