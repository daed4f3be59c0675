"""MRAW import: files written in Photron's format by our own writer, read back into run files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ctc.cli.main import main
from foundation.runfile import open_run
from instruments.camera.mraw import MrawError, import_mraw, iter_frames, read_header, unpack_12bit
from sim.mraw_writer import pack_12bit, write_recording

ROWS, COLS = 6, 10


def _frames(n, bits, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(0, 2**bits, size=(n, ROWS, COLS), dtype=np.uint16)


def test_12bit_packing_matches_the_documented_layout():
    packed = pack_12bit(np.array([0xABC, 0x123], dtype=np.uint16))
    assert packed == bytes([0xAB, 0xC1, 0x23])  # p0 = b0<<4 | b1>>4, p1 = (b1 & 0xF)<<8 | b2
    assert unpack_12bit(np.frombuffer(bytes([0xAB, 0xC1, 0x23]), np.uint8)).tolist() == [0xABC, 0x123]


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(0, 4095), min_size=2, max_size=64).filter(lambda v: len(v) % 2 == 0))
def test_12bit_round_trip(values):
    data = np.array(values, dtype=np.uint16)
    assert unpack_12bit(np.frombuffer(pack_12bit(data), np.uint8)).tolist() == values


@pytest.mark.parametrize(
    ("header", "color_bit", "eff", "side"),
    [
        ("cihx", 12, 12, "Lower"),
        ("cih", 12, 12, "Lower"),
        ("cih", 8, 8, "Lower"),
        ("cihx", 16, 12, "Lower"),
        ("cih", 16, 12, "Higher"),
    ],
)
def test_import_round_trip(tmp_path, header, color_bit, eff, side):
    frames = _frames(23, min(eff, color_bit))
    path = write_recording(
        tmp_path / "rec",
        [frames[:10], frames[10:]],
        color_bit=color_bit,
        header=header,
        effective_bit_depth=eff,
        effective_bit_side=side,
        start_frame=-3,
        frame_rate_hz=10000,
    )
    h = read_header(path)
    assert (h.frame_count, h.width, h.height, h.color_bit) == (23, COLS, ROWS, color_bit)
    assert h.shutter_s == pytest.approx(1 / 20000) and h.record_rate_hz == 10000
    summary = import_mraw(path, tmp_path / "run.h5", view_angle_deg=30.0, chunk_frames=4)
    assert summary["frames"] == 23
    with open_run(tmp_path / "run.h5") as f:
        np.testing.assert_array_equal(f["camera/frames"][:], frames)
        assert f["camera/frames"].attrs["bit_depth"] == (8 if color_bit == 8 else 12)
        assert f.attrs["view_angle_deg"] == 30.0
        np.testing.assert_allclose(f["camera/frame_time_s"][:3], [-3e-4, -2e-4, -1e-4])
        assert f["camera"].attrs["frame_rate_hz"] == 10000


def test_reader_streams_in_chunks(tmp_path):
    path = write_recording(tmp_path / "rec", [_frames(9, 12)])
    shapes = [c.shape for c in iter_frames(read_header(path), chunk_frames=4)]
    assert shapes == [(4, ROWS, COLS), (4, ROWS, COLS), (1, ROWS, COLS)]


def test_truncated_recording_refused(tmp_path):
    path = write_recording(tmp_path / "rec", [_frames(10, 12)])
    mraw = tmp_path / "rec.mraw"
    mraw.write_bytes(mraw.read_bytes()[:-50])
    with pytest.raises(
        MrawError, match=r"truncated: 850 bytes = 9.44 frames of 10x6 at 12 bit.*Total Frame = 10"
    ):
        import_mraw(path, tmp_path / "run.h5")
    assert not (tmp_path / "run.h5").exists()


def test_inconsistent_header_refused(tmp_path):
    path = write_recording(
        tmp_path / "rec", [_frames(10, 12)], header="cih", header_overrides={"Total Frame": 8}
    )
    with pytest.raises(MrawError, match="longer than its header says"):
        import_mraw(path, tmp_path / "run.h5")
    path = write_recording(tmp_path / "b", [_frames(4, 12)], header_overrides={"Color Bit": 10})
    with pytest.raises(MrawError, match="Color Bit = 10; must be 8, 12 or 16"):
        read_header(path)
    path = write_recording(tmp_path / "c", [_frames(4, 12)], header_overrides={"Color Type": "Color"})
    with pytest.raises(MrawError, match="only monochrome"):
        read_header(path)
    path = write_recording(tmp_path / "d", [_frames(4, 12)], header_overrides={"Color Type": "Raw"})
    with pytest.raises(
        MrawError, match=r"Color Type = 'raw'; only monochrome .*Mono.*Bayer mosaic.*not imported as counts"
    ):
        read_header(path)


def test_values_beyond_effective_depth_refused(tmp_path):
    frames = _frames(4, 16)
    path = write_recording(tmp_path / "rec", [frames], color_bit=16, effective_bit_depth=12)
    with pytest.raises(MrawError, match="above the header's EffectiveBit Depth = 12"):
        import_mraw(path, tmp_path / "run.h5")


def test_hostile_xml_refused(tmp_path):
    path = tmp_path / "evil.cihx"
    path.write_bytes(b"\x00\x01<!DOCTYPE x [<!ENTITY a 'aaaa'>]><cih>&a;</cih>")
    with pytest.raises(MrawError, match="DOCTYPE/ENTITY"):
        read_header(path)
    (tmp_path / "none.cihx").write_bytes(b"\x00\x01 not xml")
    with pytest.raises(MrawError, match="no <cih>"):
        read_header(tmp_path / "none.cihx")


def test_cli_import(tmp_path, capsys):
    path = write_recording(tmp_path / "rec", [_frames(5, 12)])
    out = tmp_path / "run.h5"
    assert main(["import-mraw", str(path), "--out", str(out), "--view-angle-deg", "-20", "--sim"]) == 0
    assert '"frames": 5' in capsys.readouterr().out
    with open_run(out) as f:
        assert f["camera/frames"].shape == (5, ROWS, COLS)
        assert "NTNU annular rig" in f.attrs["rig_toml"]
    assert main(["import-mraw", str(path), "--out", str(out), "--view-angle-deg", "80", "--sim"]) == 2
    assert "outside the hinge range -70..70" in capsys.readouterr().err
    (tmp_path / "rec.mraw").unlink()
    assert main(["import-mraw", str(path), "--out", str(tmp_path / "x.h5")]) == 2
    assert "rec.mraw is missing" in capsys.readouterr().err
