"""The campaign pipeline with the correction chain: the same synthetic campaign recorded through a
defect-free camera and through a camera with every defect (and its dark, background and flat runs)."""

from __future__ import annotations

import json
from dataclasses import replace

import h5py
import numpy as np
import pytest

from foundation.errors import CtcError
from reconstruction.pipeline import config_from_toml, process_campaign
from reconstruction.pipeline.view_average import average_view, view_cache_path, view_chain
from reconstruction.pipeline.volumes import grid_of
from reconstruction.quality import quality
from sim.synthetic_campaign import SyntheticCampaign

CLEAN = SyntheticCampaign(views_deg=(-60.0, -20.0, 0.0, 20.0, 60.0), n_frames=160, dark_frames=16)
DEFECTS = replace(CLEAN, camera_defects=True)
OFF = "dark = false\nlinearity = false\nflat = false\nbackground = false\nhot_pixels = false"


def _config(preprocess: str = ""):
    text = CLEAN.process_toml().replace("voxels_per_mm = 2.0", "voxels_per_mm = 1.5")
    text = text.replace("bins = 12", "bins = 2")
    return config_from_toml(text + (f"\n[preprocess]\n{preprocess}\n" if preprocess else ""))


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory):
    clean, defects = tmp_path_factory.mktemp("clean"), tmp_path_factory.mktemp("defects")
    CLEAN.write(clean)
    DEFECTS.write(defects)
    return clean, defects


@pytest.fixture(scope="module")
def processed(campaigns, tmp_path_factory):
    clean, defects = campaigns
    out = {name: tmp_path_factory.mktemp(name) for name in ("clean", "corrected", "uncorrected")}
    return {
        "clean": (out["clean"], process_campaign(clean, out["clean"], _config())),
        "corrected": (out["corrected"], process_campaign(defects, out["corrected"], _config())),
        "uncorrected": (out["uncorrected"], process_campaign(defects, out["uncorrected"], _config(OFF))),
    }


def _mean_q(out) -> float:
    config = _config()
    with h5py.File(out / "results.h5") as f:
        mean = f["volumes/mean"][...]
    return quality(mean, CLEAN.truth(grid_of(config), np.zeros(0)))


def test_corrected_images_match_the_defect_free_ones(campaigns):
    clean, defects = campaigns
    toml = _config().to_toml()
    a = average_view(0.0, str(clean / "view_+000.0" / "forced.h5"), toml, None)
    b = average_view(0.0, str(defects / "view_+000.0" / "forced.h5"), toml, None)
    assert a.preprocess["image_steps"] == ["clip"]  # the clean campaign has no calibration runs
    assert b.preprocess["frame_steps"] == ["dark", "linearity"]
    assert b.preprocess["image_steps"] == ["flat", "background", "hot_pixels", "clip"]
    assert b.preprocess["sources"]["flat"][0]["path"].endswith("flat.h5")  # the campaign's own flat run
    rms = np.sqrt(np.mean((b.mean - a.mean) ** 2)) / a.mean.max()
    assert rms < 0.01  # 1 % of the image maximum (RMS)


def test_q_with_the_chain_is_that_of_the_defect_free_campaign(processed):
    q = {name: _mean_q(out) for name, (out, _) in processed.items()}
    assert abs(q["corrected"] - q["clean"]) < 0.01, q
    assert q["uncorrected"] < q["clean"] - 0.02, q  # without correction Q drops measurably


def test_results_record_each_views_chain(processed):
    out, result = processed["corrected"]
    with h5py.File(out / "results.h5") as f:
        chain = json.loads(f["views/preprocess/view_+020.0"].attrs["preprocess"])
        mask = f["views/preprocess/view_+020.0/mask"][...]
    assert chain["config"]["flat"] is True and chain["requested"]["flat"] is None  # auto, decided on
    assert chain["sources"]["dark"]["frames"] == DEFECTS.dark_frames and chain["bad_pixels_repaired"] > 0
    assert mask.shape == CLEAN.image_shape and mask.all()
    out, _ = processed["uncorrected"]
    with h5py.File(out / "results.h5") as f:
        chain = json.loads(f["views/preprocess/view_+020.0"].attrs["preprocess"])
    assert chain["frame_steps"] == [] and chain["image_steps"] == ["clip"]


def test_switching_a_step_off_recomputes_and_crop_and_masks_reach_the_reconstruction(campaigns, processed):
    _, defects = campaigns
    forced = defects / "view_+000.0" / "forced.h5"
    keys = {view_cache_path(out_dir, 0.0, forced, c, view_chain(0.0, forced, c))
            for out_dir in [processed["corrected"][0]] for c in (_config(), _config("flat = false"))}  # fmt: skip
    assert len(keys) == 2  # the view's cache key holds the chain
    out, first = processed["corrected"]
    again = process_campaign(defects, out, _config())
    assert not any(c.startswith("average") for c in again.computed)  # same chain: every average reused
    masked = (
        'flat = false\ncrop = {rows = [4, 124], cols = [8, 120]}\n[[preprocess.masks]]\nname = "corner"\n'
    )
    masked += "polygon_px = [[8, 4], [30, 4], [8, 30]]"
    changed = process_campaign(defects, out, _config(masked))
    assert sorted(changed.computed) == sorted(first.computed)  # flat off + crop: everything again
    with h5py.File(out / "results.h5") as f:
        chain = json.loads(f["views/preprocess/view_+000.0"].attrs["preprocess"])
        mask = f["views/preprocess/view_+000.0/mask"][...]
        assert f["cameras/view_+000.0"].attrs["model"] == "cropped"
        mean = f["volumes/mean"][...]
    assert "flat" not in chain["image_steps"] and chain["crop_offset_px"] == [4, 8]
    assert mask.shape == (120, 112) and 0 < (~mask).sum() < 300 and not mask[2, 2]
    assert quality(mean, CLEAN.truth(grid_of(_config()), np.zeros(0))) > 0.9


def test_a_step_set_true_without_its_run_is_refused_by_name(campaigns, tmp_path):
    clean, _ = campaigns
    with pytest.raises(CtcError, match="preprocess step 'background' is on but no background was given"):
        process_campaign(clean, tmp_path, _config("background = true"))
