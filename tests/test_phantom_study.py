"""The phantom study: config errors, injected view errors, the smoke run end to end with its trends."""

from __future__ import annotations

import csv
import importlib.util
import sys

import numpy as np
import pytest

from ctc.cli.main import main
from ctc.studies.phantom_study import load_study_config
from ctc.studies.phantom_study.cases import Case, add_reflection, init_worker, run_case, shift_image
from ctc.studies.phantom_study.config import study_config_from_text
from ctc.studies.phantom_study.errors import StudyError
from ctc.studies.phantom_study.scene import ImageKey, phantom_volume, render_image, study_grid, truth_path
from ctc.studies.phantom_study.trends import all_trends
from foundation.errors import ConfigError
from reconstruction.errors import ReconstructionError

# ------------------------------------------------------------------------------------------- config


def test_defaults_are_the_thesis_set_up():
    cfg = load_study_config()
    assert cfg.cameras.distance_mm == 1000 and cfg.cameras.focal_length_mm == 30
    assert cfg.cameras.image_shape == (400, 400) and cfg.cameras.principal_point_px == (200, 200)
    assert cfg.cameras.pixel_pitch_mm * cfg.cameras.image_shape[0] == pytest.approx(1.0)
    assert study_grid(cfg).shape == (96, 112, 96)
    assert cfg.arc.beta_deg == [60, 70, 80, 90, 100, 110, 120, 130, 140] and cfg.arc.views == list(
        range(3, 20)
    )
    assert (cfg.reconstruction.method, cfg.reconstruction.iterations) == ("mart", 5)
    assert load_study_config(preset="quick").domain.voxels_per_mm < 8


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[arc]\nbeta = [60]\n",
            "unknown key 'arc.beta' (allowed: enabled, phantom, beta_deg, views, slices)",
        ),
        (
            "[reconstruction]\nmethod = 'art'\n",
            "reconstruction.method = 'art': Input should be 'mart', 'smart'",
        ),
        (
            "[arc]\nphantom = 'sphere'\n",
            "arc.phantom = 'sphere': Input should be 'abel', 'conical', 'tilted'",
        ),
        ("[reflection]\nfractions = [0.0, 1.5]\n", "reflection.fractions.1 = 1.5: Input should be less than"),
        ("[shift]\nviews = [1, 16]\n", "shift.views = [1, 16]: views are numbered 1..15"),
        ("[arc]\nviews = [1, 5]\n", "arc.views.0 = 1: Input should be greater than or equal to 2"),
        ("workers = -1\n", "workers = -1: Input should be greater than or equal to 0"),
        ("[domain\n", "not valid TOML"),
    ],
)
def test_bad_config_names_the_key_and_the_allowed_values(text, message):
    with pytest.raises(ConfigError) as err:
        study_config_from_text(text, source="study.toml")
    assert message in str(err.value)
    assert str(err.value).startswith("study.toml")


def test_cli_reports_a_bad_config_on_one_line(tmp_path, capsys):
    path = tmp_path / "study.toml"
    path.write_text("[algorithms]\nmethods = ['mart', 'kaczmarz']\n")
    assert main(["phantom-study", "--config", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "algorithms.methods.1 = 'kaczmarz'" in err and "'sirt'" in err


# ----------------------------------------------------------------------------------- injected errors


def test_reflection_strip_carries_its_fraction_at_the_centroid():
    image = np.zeros((120, 200), np.float32)
    image[60:70, 80:90] = 1.0
    out = add_reflection(image, 0.3, 50, 100)
    added = out - image
    assert added.sum() == pytest.approx(0.3 * image.sum(), rel=1e-5)
    rows, cols = np.nonzero(added)
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (
        40,
        89,
        35,
        134,
    )  # 50 x 100 about (64.5, 84.5)
    assert np.ptp(added[added > 0]) < 1e-6  # uniform
    np.testing.assert_array_equal(add_reflection(image, 0.0, 50, 100), image)


def test_shift_moves_the_image():
    image = np.zeros((40, 40), np.float32)
    image[20, 10] = 1.0
    right = shift_image(image, 2.0, 0.0)
    assert right[20, 12] == pytest.approx(1.0)
    up = shift_image(image, 1.5, 90.0)
    assert up[18, 10] == pytest.approx(0.5) and up[19, 10] == pytest.approx(0.5)


def test_axisymmetric_phantom_looks_the_same_from_every_arc_view(tmp_path):
    cfg = load_study_config(preset="smoke")
    volume = phantom_volume(cfg, "abel")
    front = render_image(cfg, ImageKey("phantom", "abel", 0.0), volume)
    side = render_image(cfg, ImageKey("phantom", "abel", 50.0), volume)
    assert np.abs(front - side).max() < 0.05 * front.max()
    asym = phantom_volume(cfg, "one_sided")
    a0 = render_image(cfg, ImageKey("phantom", "one_sided", 0.0), asym)
    a50 = render_image(cfg, ImageKey("phantom", "one_sided", 50.0), asym)
    assert np.abs(a0 - a50).max() > 0.1 * a0.max()  # the asymmetric one does not: rendered per view
    assert ImageKey.of("phantom", "abel", 50.0) == ImageKey("phantom", "abel", 0.0)
    assert ImageKey.of("phantom", "tilted", 50.0).angle_deg == 50.0


# -------------------------------------------------------------------------------- polynomial cameras


def _scene(tmp_path, cfg, phantom: str, angles) -> None:
    init_worker(cfg.model_dump(mode="json"), str(tmp_path), None)
    volume = phantom_volume(cfg, phantom)
    np.save(truth_path(tmp_path, phantom), volume)
    for a in angles:
        key = ImageKey.of("phantom", phantom, a)
        np.save(key.path(tmp_path), render_image(cfg, key, volume))


def test_polynomial_study_fails_clearly_without_the_calibration(tmp_path, monkeypatch):
    cfg = load_study_config(preset="smoke")
    _scene(tmp_path, cfg, "abel", [0.0])
    monkeypatch.setitem(sys.modules, "reconstruction.calibration", None)
    with pytest.raises(StudyError, match="calibration_model: the pinhole-vs-polynomial study needs"):
        run_case(Case("calibration_model", "abel", 100.0, 5, "mart", 5, 1.0, camera_model="polynomial"))


@pytest.mark.skipif(
    importlib.util.find_spec("reconstruction.cameras.polynomial") is None,
    reason="reconstruction.cameras.polynomial (the calibration part) is not available",
)
def test_polynomial_cameras_reconstruct_as_well_as_pinhole(tmp_path):
    cfg = load_study_config(preset="quick")  # the smoke images are too coarse for the plate's dots
    _scene(tmp_path, cfg, "abel", [0.0])
    pin = run_case(Case("calibration_model", "abel", 120.0, 5, "mart", 5, 1.0)).row
    poly = run_case(
        Case("calibration_model", "abel", 120.0, 5, "mart", 5, 1.0, camera_model="polynomial")
    ).row
    assert poly["calibration_rms_px_max"] < 0.1 and poly["volume_rms_px_max"] < 0.2
    assert abs(poly["Q"] - pin["Q"]) < 0.02


# ------------------------------------------------------------------------------------- the smoke run


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    code = main(["phantom-study", "--smoke", "--out", str(out), "--no-progress", "--check"])
    return out, code


def _rows(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = int(v)
            except ValueError:
                try:
                    r[k] = float(v)
                except ValueError:
                    pass
    return rows


def test_smoke_run_writes_every_output(smoke):
    out, code = smoke
    assert code == 0  # --check: every trend held
    for name in ("arc", "reflection", "shift", "algorithms", "experiment"):
        rows = _rows(out / f"{name}.csv")
        assert rows and all(0 < r["Q"] <= 1 for r in rows)
        assert {"phantom", "beta_deg", "views", "method", "iterations", "relaxation", "Q"} <= set(rows[0])
    for png in (
        "arc_q_vs_views",
        "arc_q_vs_beta",
        "reflection",
        "shift",
        "algorithms",
        "experiment",
        "slices_arc",
        "slices_experiment",
    ):
        assert (out / f"{png}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    assert "| 140 | 15 | 0.957 | 0.970 |" in report  # the thesis's table 3.1 beside ours
    assert "Where and why we differ" in report and "**no**" not in report
    assert not (out / "scene").exists()  # the rendered images are removed unless keep_scene = true
    # the complete configuration is written as a study file that reruns the same study
    assert load_study_config(out / "study.toml") == load_study_config(preset="smoke")


def test_smoke_trends_hold(smoke):
    out, _ = smoke
    arc = _rows(out / "arc.csv")
    q = {(r["beta_deg"], r["views"]): r["Q"] for r in arc}
    beta_gain = np.median([q[(140.0, n)] - q[(60.0, n)] for n in (5, 9)])
    nc_gain = np.median([q[(b, 9)] - q[(b, 5)] for b in (60.0, 140.0)])
    assert beta_gain > 0.05 and beta_gain > 2 * abs(nc_gain)

    refl = _rows(out / "reflection.csv")
    mart = {(r["reflection_view"], r["order"]): r["Q"] for r in refl if r["method"] == "mart"}
    clean = mart[(0, "forward")]
    assert clean - mart[(9, "forward")] >= max(
        2 * (clean - mart[(1, "forward")]), 0.01
    )  # last view hurts most
    assert mart[(9, "reversed")] > mart[(9, "forward")] + 0.01  # processing it first helps
    for method in ("smart", "sirt"):  # simultaneous: order-independent (SART is sequential, like MART)
        q_m = {r["order"]: r["Q"] for r in refl if r["method"] == method and r["reflection_view"] == 9}
        assert q_m["reversed"] == pytest.approx(q_m["forward"], abs=1e-4)
        drop = {
            r["reflection_view"]: r["Q"] for r in refl if r["method"] == method and r["order"] == "forward"
        }
        assert abs((drop[0] - drop[9]) - (drop[0] - drop[1])) < 0.02  # no first/last asymmetry either

    shift = _rows(out / "shift.csv")
    last = {r["order"]: r["Q"] for r in shift if r["shift_view"] == 9 and r["shift_px"] == 2.0}
    assert last["swap 5<->9"] > last["default"]  # moving the erroneous view off the end helps

    trends = all_trends({"arc": arc, "reflection": refl, "shift": shift})
    assert trends and all(t.holds for t in trends), [t.detail for t in trends if not t.holds]


def test_a_users_side_image_builds_the_abel_phantom(tmp_path):
    import matplotlib.image

    from ctc.studies.phantom_study.scene import side_image

    smoke = load_study_config(preset="smoke")
    image, base_row = side_image(smoke)
    matplotlib.image.imsave(tmp_path / "side.png", image, cmap="gray", vmin=0, vmax=image.max())
    study = tmp_path / "study.toml"
    study.write_text(f'[phantoms.abel]\nimage = "side.png"\nbase_row = {base_row}\n')
    cfg = load_study_config(study, "smoke")
    assert cfg.phantoms.abel.image == str(tmp_path / "side.png")
    ours, theirs = phantom_volume(smoke, "abel"), phantom_volume(cfg, "abel")
    assert np.corrcoef(ours.ravel(), theirs.ravel())[0, 1] > 0.98  # the same flame, through an 8-bit PNG
    study.write_text('[phantoms.abel]\nimage = "missing.png"\nbase_row = 10\n')
    with pytest.raises(ReconstructionError, match="cannot read the side image"):
        phantom_volume(load_study_config(study, "smoke"), "abel")
