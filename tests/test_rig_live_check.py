"""``ctc rig check --live`` against the served simulated rig (what ``ctc sim serve`` runs): every device
answers read-only and nothing on the rig changes; a device that does not answer is named, exit 1."""

from __future__ import annotations

import json

from ctc.cli.main import main
from foundation.clock import ScaledClock
from foundation.config.writer import dump_toml
from sim.serve import serving

SETTING_COMMANDS = (b"S ", b"LS", b"GS", b"G ", b"HP", b"HC", b"T")
"""Alicat commands that would change a unit (setpoint, gas, hold, tare)."""


def _rig_file(rig, path, **changes):
    data = rig.model_dump(mode="json", exclude_none=True)
    for dotted, value in changes.items():
        table, key = dotted.rsplit(".", 1)
        node = data
        for part in table.split("."):
            node = node[part]
        node[key] = value
    path.write_text(dump_toml(data), encoding="utf-8")
    return path


def test_live_check_reads_every_device_and_changes_nothing(capsys, sim_rig, tmp_path):
    with serving(sim_rig, ScaledClock(20.0)) as services:
        model, devices = services.model, services.devices
        bus = next(d for name, d in devices.items() if name.startswith("alicat:"))
        fgen = devices["tga1244"]
        fgen_lines_before = len(fgen.received)
        setpoints_before = {name: f.setpoint_slpm for name, f in model.flows.items()}
        camera_status_before = devices["camera"].status()
        rig_file = _rig_file(services.rig, tmp_path / "live.toml")

        code = main(["rig", "check", "--live", "--rig", str(rig_file)])
        out, err = capsys.readouterr()

        assert code == 0, err
        found = json.loads(out)["devices"]
        assert set(found) == {"mfc.air1", "mfc.air2", "mfc.fuel", "solenoid", "camera", "daq", "fgen"}
        assert all(entry["answered"] for entry in found.values())
        air = found["mfc.air1"]
        assert air["firmware"] == "10v20" and air["model"].startswith("MC-") and air["ve"].startswith("A ")
        assert air["verified"]["kind_from"].startswith("model")
        assert found["fgen"]["idn"] and found["fgen"]["verified"]["idn_answered"] is True
        assert found["camera"]["simulated"] is True and found["solenoid"]["written"] is False
        # nothing changed: no Alicat set command, no fgen set line, same setpoints, camera status, relay
        assert not [c for c in bus.commands if c[1:].lstrip(b"$").startswith(SETTING_COMMANDS)]
        sent = [line for line in fgen.received[fgen_lines_before:]]
        assert sent and all(
            b"?" in part for line in sent for part in line.split(b";") if b"SETUPCH" not in part
        )
        assert {name: f.setpoint_slpm for name, f in model.flows.items()} == setpoints_before
        assert devices["camera"].status() == camera_status_before
        assert not model.solenoid_open()


def test_live_check_names_the_device_that_did_not_answer(capsys, sim_rig, tmp_path):
    with serving(sim_rig, ScaledClock(20.0)) as services:
        rig_file = _rig_file(services.rig, tmp_path / "live.toml", **{"mfc.fuel.unit_id": "Q"})
        code = main(["rig", "check", "--live", "--rig", str(rig_file)])
        out, err = capsys.readouterr()
    assert code == 1
    assert json.loads(out)["devices"]["mfc.fuel"]["answered"] is False
    assert json.loads(out)["devices"]["mfc.air1"]["answered"] is True
    (line,) = err.strip().splitlines()
    assert line.startswith("ctc: error: did not answer: mfc.fuel (")
