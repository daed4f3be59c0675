"""Correction inputs built from dark, background and flat run files, then used on a flame run."""

import numpy as np
import pytest

from foundation.errors import RunFileError
from foundation.layout import CampaignLayout
from foundation.runfile import RunWriter
from reconstruction.errors import ReconstructionInputError
from reconstruction.preprocess import (
    CorrectionChain,
    PreprocessConfig,
    build_inputs,
    corrected_bin_images,
    view_inputs,
)
from tests.preprocess_setup import LEVELS_COUNTS, camera, flame_image, rms_fraction

GATE_S = LEVELS_COUNTS / LEVELS_COUNTS.max() * 50e-6  # flats stepped by the intensifier gate width


def write_run(path, kind, frames, **camera_attrs):
    with RunWriter(path, kind, view_angle_deg=0.0) as run:
        run.create_frames(frames.shape[1], frames.shape[2], 12)
        run.append_frames(frames)
        if camera_attrs:
            run.set_attrs("camera", **camera_attrs)
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    cam = camera()
    flats = [
        write_run(root / f"flat_{k}.h5", "flat", stack, intensifier_gate_width_s=float(gate))
        for k, (stack, gate) in enumerate(zip(cam.flat_stacks(LEVELS_COUNTS, 16), GATE_S, strict=True))
    ]
    return {
        "dark": write_run(root / "dark.h5", "dark", cam.dark_stack(64)),
        "background": write_run(root / "background.h5", "background", cam.background_stack(64)),
        "flats": flats,
        "flame": write_run(
            root / "forced.h5", "forced", cam.apply(np.broadcast_to(flame_image(), (24, *cam.shape)))
        ),
    }


def test_inputs_from_runs_correct_a_flame_run(runs):
    import h5py

    config = PreprocessConfig()
    inputs = build_inputs(
        config,
        dark_run=runs["dark"],
        background_run=runs["background"],
        flat_runs=runs["flats"],
        chunk_frames=10,
    )
    assert inputs.response.level_units == "s" and np.allclose(inputs.response.levels, GATE_S)
    assert inputs.sources["dark"]["frames"] == 64 and inputs.sources["dark"]["checksum"].startswith("fnv1a")
    assert [s["path"] for s in inputs.sources["flat"]] == [str(p) for p in runs["flats"]]
    chain = CorrectionChain(config, inputs, view_angle_deg=0.0)
    with h5py.File(runs["flame"]) as f:
        bins = np.arange(24) % 2
        corrected, raw_pass = corrected_bin_images(f["camera/frames"], chain, bins, n_bins=2, chunk_frames=7)
    assert corrected.images.shape == (2, *camera().shape) and list(raw_pass.counts) == [12, 12]
    for image in corrected.images:
        assert rms_fraction(image, flame_image()) < 0.002
    assert np.array_equal(chain.bad_pixels, camera().bad_pixels)


def test_explicit_levels_override_and_missing_levels_are_refused(runs, tmp_path):
    inputs = build_inputs(
        PreprocessConfig(), dark_run=runs["dark"], flat_runs=runs["flats"], flat_levels=list(range(1, 8))
    )
    assert inputs.response.level_units == "relative" and inputs.background is None
    bare = write_run(tmp_path / "flat.h5", "flat", camera().flat_stacks([1000.0], 2)[0])
    with pytest.raises(ReconstructionInputError, match="do not all record their light level"):
        build_inputs(PreprocessConfig(), dark_run=runs["dark"], flat_runs=[bare] * 4)
    with pytest.raises(ReconstructionInputError, match="3 levels given for 7 flat levels"):
        build_inputs(
            PreprocessConfig(), dark_run=runs["dark"], flat_runs=runs["flats"], flat_levels=[1, 2, 3]
        )


def test_wrong_kind_partial_run_and_flats_without_dark_are_refused(runs, tmp_path):
    with pytest.raises(ReconstructionInputError, match="is a 'background' run; a 'dark' run"):
        build_inputs(PreprocessConfig(), dark_run=runs["background"])
    with pytest.raises(ReconstructionInputError, match="need a dark run"):
        build_inputs(PreprocessConfig(), flat_runs=runs["flats"])
    partial = tmp_path / "dark.h5.partial"
    with pytest.raises(RuntimeError), RunWriter(tmp_path / "dark.h5", "dark") as run:
        run.create_frames(4, 4, 12)
        raise RuntimeError("killed")
    with pytest.raises(RunFileError, match="aborted"):
        build_inputs(PreprocessConfig(), dark_run=partial)


def test_one_flat_run_stepping_through_levels_in_a_campaign(runs, tmp_path):
    """The sequencer may record all levels in one run, each frame's level in /camera/flat_level."""
    stacks = camera().flat_stacks(LEVELS_COUNTS, 8)
    layout = CampaignLayout(tmp_path)
    path = layout.run_path(-30.0, "flat")
    with RunWriter(path, "flat", view_angle_deg=0.0) as run:
        run.create_frames(*camera().shape, 12)
        order = np.random.default_rng(1).permutation(len(LEVELS_COUNTS) * 8)  # levels in any order
        frames, gates = np.concatenate(stacks)[order], np.repeat(GATE_S, 8)[order]
        run.append_frames(frames)
        run.write_dataset("camera/flat_level", gates, "s")
    one = build_inputs(PreprocessConfig(), dark_run=runs["dark"], flat_runs=[path]).response
    many = build_inputs(PreprocessConfig(), dark_run=runs["dark"], flat_runs=runs["flats"]).response
    assert np.allclose(one.levels, GATE_S) and one.level_units == "s"
    good = ~camera().bad_pixels
    assert np.abs(one.gain - many.gain)[good].max() < 0.01
    write_run(layout.run_path(-30.0, "dark"), "dark", camera().dark_stack(32))
    campaign = view_inputs(tmp_path, -30.0, PreprocessConfig())
    assert campaign.background is None and campaign.sources["flat"][0]["path"] == str(path)
    with pytest.raises(ReconstructionInputError, match="'background' is on but no background"):
        CorrectionChain(PreprocessConfig(), campaign)
