"""Corrupt files of every kind the commands read: one ``ctc: error:`` line naming the file, exit 2.

TOML in UTF-16 or Latin-1, malformed TOML, garbage and truncated HDF5, MRAW headers with nan/inf,
text, truncated and pickled ``.npy`` files, directories where files are expected. Every call is
in-process (``main([...])``); no command gets as far as touching a device.
"""

from __future__ import annotations

import re

import h5py
import numpy as np
import pytest

from ctc.cli.main import main
from foundation.config import default_sim_rig_path
from sim.mraw_writer import write_recording

PLAN = 'name = "café"\nviews = [{angle_deg = 0.0}]\n'


def _one_error_line(capsys, *needles: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("ctc: error: "), captured.err
    assert "unexpected" not in lines[0]  # a condition the code checks, not the generic safety net
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def _toml_files(tmp_path):
    """(name, path) of rig-or-plan-shaped files that are not valid UTF-8 TOML."""
    rig = default_sim_rig_path().read_bytes()
    cut = rig.index(b'= "', 1000) + 4  # inside a quoted value: the string never ends
    files = {
        "utf16": PLAN.encode("utf-16"),
        "latin1": PLAN.encode("latin-1"),
        "malformed": b'name = "x"\nviews = [\n',
        "truncated-rig": rig[:cut],
    }
    paths = {}
    for name, data in files.items():
        paths[name] = tmp_path / f"{name}.toml"
        paths[name].write_bytes(data)
    paths["directory"] = tmp_path / "a-folder.toml"
    paths["directory"].mkdir()
    return paths


@pytest.mark.parametrize(
    "command",
    [
        ["rig", "check", "--rig"],
        ["campaign", "status", "--config"],
        ["process", ".", "--config"],
        ["phantom-study", "--out", "PH", "--config"],
        ["calib", "two-orientation", "--out", "TWO"],
    ],
    ids=lambda c: " ".join(c[:2]),
)
def test_toml_files_that_are_not_utf8_toml_are_one_line(tmp_path, capsys, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    for kind, path in _toml_files(tmp_path).items():
        argv = [str(tmp_path / a) if a in ("PH", "TWO") else a for a in command] + [str(path)]
        assert main(argv) == 2, kind
        line = _one_error_line(capsys, path.name)
        if kind in ("utf16", "latin1"):
            assert "not UTF-8" in line
        elif kind == "directory":
            assert re.search("[Ii]s a directory", line)
    assert not (tmp_path / "PH").exists() and not (tmp_path / "TWO").exists()  # nothing written


def _npy_files(tmp_path):
    good = tmp_path / "good.npy"
    np.save(good, np.ones((40, 40)))
    files = {
        "text.npy": (b"1 2 3\n4 5 6\n", "no .npy header"),
        "truncated.npy": (good.read_bytes()[:400], "damaged .npy"),
    }
    for name, (data, _) in files.items():
        (tmp_path / name).write_bytes(data)
    np.save(tmp_path / "pickled.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    files["pickled.npy"] = (None, "never loaded")
    return {tmp_path / name: expected for name, (_, expected) in files.items()}


@pytest.mark.parametrize("analysis", ["repeatability", "blur"])
def test_npy_inputs_that_are_text_truncated_or_pickled_are_refused(tmp_path, capsys, analysis):
    for path, expected in _npy_files(tmp_path).items():
        assert main(["calib", analysis, str(path), "--out", str(tmp_path / "out")]) == 2
        _one_error_line(capsys, path.name, expected)


def _h5_files(tmp_path):
    good = tmp_path / "good.h5"
    with h5py.File(good, "w") as f:
        f.create_dataset("views/0/mean_image", data=np.ones((64, 64)))
    garbage, truncated = tmp_path / "garbage.h5", tmp_path / "truncated.h5"
    garbage.write_bytes(b"not an HDF5 file at all\n" * 10)
    truncated.write_bytes(good.read_bytes()[:1000])
    return [garbage, truncated]


@pytest.mark.parametrize("option", ["--results", "--input"])
def test_self_calibrate_refuses_garbage_and_truncated_hdf5(tmp_path, capsys, option):
    for path in _h5_files(tmp_path):
        assert main(["self-calibrate", str(tmp_path), option, str(path)]) == 2
        _one_error_line(capsys, path.name, "cannot read it as")
    assert not (tmp_path / "self_calibration.h5").exists()


def test_calib_refuses_garbage_and_truncated_run_files(tmp_path, capsys):
    for path in _h5_files(tmp_path):
        assert main(["calib", "blur", str(path), "--out", str(tmp_path / "out")]) == 2
        _one_error_line(capsys, path.name)


@pytest.mark.parametrize(
    "tag, value",
    [("totalFrame", "nan"), ("totalFrame", "inf"), ("depth", "nan"), ("startFrame", "inf"),
     ("recordRate", "nan"), ("recordRate", "inf"), ("shutterSpeed", "nan"), ("shutterSpeed", "-1")],
)  # fmt: skip
def test_mraw_headers_with_nan_inf_or_negative_numbers_are_refused(tmp_path, capsys, tag, value):
    header = write_recording(tmp_path / "rec", [np.full((2, 8, 8), 100, np.uint16)])
    data = header.read_bytes()
    data, count = re.subn(rf"<{tag}>[^<]*</{tag}>".encode(), f"<{tag}>{value}</{tag}>".encode(), data)
    assert count == 1
    header.write_bytes(data)
    out = tmp_path / "run.h5"
    assert main(["import-mraw", str(header), "--out", str(out)]) == 2
    _one_error_line(capsys, header.name, value)
    assert not out.exists()


def test_a_directory_where_a_header_or_image_is_expected(tmp_path, capsys):
    folder = tmp_path / "rec.cihx"
    folder.mkdir()
    assert main(["import-mraw", str(folder), "--out", str(tmp_path / "run.h5")]) == 2
    _one_error_line(capsys, "argument RECORDING.cihx|.cih", "is a directory")
    assert main(["calib", "blur", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    _one_error_line(capsys, "is a directory")
