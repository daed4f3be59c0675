"""`ctc calib ...` on simulated inputs: files written, clear errors."""

import json

import numpy as np

from ctc.cli.main import main


def _json(capsys):
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_simulate_then_repeatability_writes_csv_png_markdown(tmp_path, capsys):
    sim, out = tmp_path / "sim", tmp_path / "out"
    assert main(["calib", "simulate", "repeatability", "--images", "4", "--out", str(sim)]) == 0
    capsys.readouterr()
    images = sorted(str(p) for p in sim.glob("*.npy"))
    assert len(images) == 4
    assert main(["calib", "repeatability", *images, "--out", str(out)]) == 0
    result = _json(capsys)
    assert result["images"] == 4 and result["dots"] >= 20
    for name in (
        "repeatability_dots.csv",
        "repeatability_deviations.png",
        "repeatability_sigma_r.png",
        "repeatability.md",
    ):
        assert (out / name).stat().st_size > 0
    assert "repositioning sigma" in (out / "repeatability.md").read_text()


def test_unknown_plate_mixed_sizes_and_blank_images_are_clear_errors(tmp_path, capsys):
    a, b, blank = tmp_path / "a.npy", tmp_path / "b.npy", tmp_path / "blank.npy"
    np.save(a, np.zeros((50, 60)))
    np.save(b, np.zeros((50, 61)))
    np.save(blank, np.full((50, 60), 20.0))
    out = str(tmp_path / "out")
    assert main(["calib", "repeatability", str(a), str(a), str(a), "--plate", "nope", "--out", out]) == 2
    assert "unknown plate spec 'nope'" in capsys.readouterr().err
    assert main(["calib", "repeatability", str(a), str(b), str(a), "--out", out]) == 2
    assert "mixed sizes" in capsys.readouterr().err
    assert main(["calib", "repeatability", str(blank), str(blank), str(blank), "--out", out]) == 2
    assert "found 0 dots" in capsys.readouterr().err
    assert main(["calib", "blur", str(tmp_path / "missing.png"), "--out", out]) == 2
    assert "no such file" in capsys.readouterr().err


def test_two_orientation_task_is_checked(tmp_path, capsys):
    task = tmp_path / "task.toml"
    task.write_text(
        'traverse_mm = [0.0]\n[[view]]\nview_angle_deg = 70.0\nrole = "wide"\n'
        'turned_yaw_deg = 40.0\nturned = ["x.npy"]\n'
    )
    assert main(["calib", "two-orientation", str(task), "--out", str(tmp_path / "o")]) == 2
    assert "no link view sees that orientation" in capsys.readouterr().err


def test_repeatability_from_calibration_run_files(tmp_path, capsys):
    """Run files (kind calibration_repeat): each run's mean frame is one placement; PNG works too."""
    import cv2

    from foundation.runfile import RunWriter

    sim = tmp_path / "sim"
    assert main(["calib", "simulate", "repeatability", "--images", "3", "--out", str(sim)]) == 0
    capsys.readouterr()
    runs = []
    rng = np.random.default_rng(0)
    for k, path in enumerate(sorted(sim.glob("*.npy"))):
        image = np.load(path)
        run = tmp_path / f"repeat_{k}.h5"
        with RunWriter(run, "calibration_repeat", view_angle_deg=0.0) as w:
            w.create_frames(*image.shape, 12)
            frames = np.clip(np.round(image * 10 + rng.normal(0, 5, (4, *image.shape))), 0, 4095)
            w.append_frames(frames.astype(np.uint16), np.arange(4) * 0.01)
        runs.append(str(run))
    png = tmp_path / "extra.png"
    cv2.imwrite(str(png), np.clip(np.load(sorted(sim.glob("*.npy"))[0]), 0, 255).astype(np.uint8))
    assert main(["calib", "repeatability", *runs, "--out", str(tmp_path / "out")]) == 0
    assert _json(capsys)["images"] == 3
    assert main(["calib", "blur", str(png), "--out", str(tmp_path / "blur")]) == 0
    assert _json(capsys)["images"][0]["dots"] >= 20
