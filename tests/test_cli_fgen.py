"""``ctc fgen`` against the in-process emulator (``--sim``) and against a resource given by name."""

from __future__ import annotations

import json

from ctc.cli.main import main
from foundation.config.forcing import Fgen
from instruments.tga1244 import TGA1244
from sim.tga1244 import TGA1244Emulator


def test_set_on_the_simulated_rig(capsys):
    code = main(
        [
            "fgen",
            "--sim",
            "set",
            "--channel",
            "1",
            "--freq-hz",
            "955",
            "--amplitude-vpp",
            "1.5",
            "--phase-deg",
            "0",
            "--on",
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["verified"] is True
    assert result["setting"] == {
        "waveform": None,
        "freq_hz": 955.0,
        "amplitude_vpp": 1.5,
        "offset_v": None,
        "phase_deg": 0.0,
        "output": True,
    }
    out = result["simulated_output"]
    assert (out["freq_hz"], out["amplitude_vpp"], out["output_on"]) == (955.0, 1.5, True)


def test_limit_is_one_line_error(capsys):
    code = main(["fgen", "--sim", "set", "--channel", "3", "--amplitude-vpp", "2.5"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "ctc: error: channel 3: amplitude_vpp = 2.5 (real Vpp at the amplifier input) is outside "
        "0..2 Vpp allowed by fgen.limits.max_amplitude_vpp"
    ]


def test_off_by_resource_name(capsys):
    with TGA1244Emulator() as emulator:
        with TGA1244.open(Fgen(), emulator.resource_name) as device:  # an earlier session left it on
            device.set_channel(2, amplitude_vpp=0.5, output=True)
        assert emulator.outputs()[2].output_on
        assert main(["fgen", "--resource", emulator.resource_name, "off"]) == 0
        assert not any(out.output_on for out in emulator.outputs().values())
    assert json.loads(capsys.readouterr().out) == {
        "resource": emulator.resource_name,
        "outputs": "off",
        "confirmed": True,
    }


def test_resource_or_rig_is_required(capsys):
    assert main(["fgen", "off"]) == 2
    assert "--resource" in capsys.readouterr().err


def test_off_against_a_silent_port_is_a_failure(capsys):
    """A port where nothing answers: the outputs cannot be confirmed off, so the command fails."""
    import os
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        resource = f"ASRL{os.ttyname(slave)}::INSTR"
        code = main(["fgen", "--resource", resource, "off"])
    finally:
        os.close(master)
        os.close(slave)
    captured = capsys.readouterr()
    assert code == 1
    assert json.loads(captured.out)["confirmed"] is False
    assert "may still be on" in captured.err


def test_a_generator_limit_above_the_amplifier_rating_is_refused_before_anything_is_sent(capsys, tmp_path):
    from foundation.config import default_sim_rig_path

    rig = tmp_path / "rig.toml"
    rig.write_text(
        default_sim_rig_path().read_text().replace("max_amplitude_vpp = 2.0", "max_amplitude_vpp = 50.0")
    )
    code = main(["fgen", "--rig", str(rig), "set", "--channel", "1", "--amplitude-vpp", "10", "--on"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "fgen.limits.max_amplitude_vpp = 50: above its ceiling 2 (device rating" in err[0]
