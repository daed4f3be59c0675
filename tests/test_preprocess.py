"""The correction chain, step by step, against the simulated camera's known truth."""

import json

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from reconstruction.averaging import stream_bin_means
from reconstruction.errors import ReconstructionInputError
from reconstruction.preprocess import (
    CorrectionChain,
    CorrectionInputs,
    IntensifierResponse,
    MaskRegion,
    PreprocessConfig,
    corrected_bin_images,
    fit_response,
    hot_from_dark,
    repair,
    stream_corrected_means,
    view_mask,
)
from tests.preprocess_setup import (
    LEVELS_COUNTS,
    SHAPE,
    calibration_means,
    camera,
    flame_image,
    inputs,
    rms_fraction,
)


def corrected_mean(config: PreprocessConfig, raw: np.ndarray) -> np.ndarray:
    chain = CorrectionChain(config, inputs())
    return chain.image_stage(stream_corrected_means(raw, chain, chunk_frames=5).mean).images


@pytest.fixture(scope="module")
def raw_frames():
    truth = flame_image()
    return truth, camera().apply(np.broadcast_to(truth, (16, *SHAPE)))


# -- the whole chain and each step --------------------------------------------------------------
def test_full_chain_matches_the_defect_free_image(raw_frames):
    truth, raw = raw_frames
    assert rms_fraction(raw.mean(axis=0), truth) > 0.03  # the defects matter
    assert rms_fraction(corrected_mean(PreprocessConfig(), raw), truth) < 0.01 / 5  # 1 % with margin


@pytest.mark.parametrize(
    "step, worse_than",
    [
        ("linearity", 0.01),
        ("flat", 0.02),
        ("background", 0.01),
        ("hot_pixels", 0.003),
    ],
)
def test_each_step_removes_its_defect(raw_frames, step, worse_than):
    truth, raw = raw_frames
    assert rms_fraction(corrected_mean(PreprocessConfig().without(step), raw), truth) > worse_than


def test_dark_subtraction(raw_frames):
    """The background run holds the dark too, so the dark's own effect shows with the background off."""
    truth, raw = raw_frames
    no_background = rms_fraction(corrected_mean(PreprocessConfig().without("background"), raw), truth)
    neither = rms_fraction(corrected_mean(PreprocessConfig().without("background", "dark"), raw), truth)
    assert neither > no_background + 0.01
    assert rms_fraction(corrected_mean(PreprocessConfig().without("dark"), raw), truth) < 0.005


def test_gain_map_matches_the_intensifier_vignetting():
    cam, response = camera(), inputs().response
    good = ~cam.bad_pixels
    error = (response.gain - cam.gain)[good]
    assert np.sqrt(np.mean(error**2)) < 0.01
    assert np.percentile(np.abs(error), 99) < 0.03


def test_linearity_inverts_the_pixel_response():
    """Noiseless responses at any light level come back linear (to 0.2 % of the top) after lin + flat."""
    cam = camera()
    chain = CorrectionChain(PreprocessConfig(background=False, hot_pixels=False, clip=False), inputs())
    good = ~cam.bad_pixels
    for light in (150.0, 1000.0, 2500.0, 3300.0):
        raw = (cam.dark + cam.response(np.full(SHAPE, light)))[None]
        out = chain.correct(raw).images[0]
        assert np.abs(out - light)[good].max() < 0.002 * 3400, light


def test_saturated_flat_points_are_left_out_of_the_fit():
    _, _, flats, valid = calibration_means()
    levels = LEVELS_COUNTS / LEVELS_COUNTS.max()
    assert not valid.all()  # the top level saturates some pixels
    good = ~camera().bad_pixels
    with_valid = fit_response(flats, levels, valid=valid).fit_residual[good]
    without = fit_response(flats, levels).fit_residual[good]
    assert np.nanmax(with_valid) < 0.005 < np.nanmax(without)


def test_fit_residual_and_gain_flag_every_bad_pixel():
    cam = camera()
    chain = CorrectionChain(PreprocessConfig(), inputs())
    assert np.array_equal(chain.bad_pixels, cam.bad_pixels)
    assert np.array_equal(hot_from_dark(inputs().dark, 8.0), cam.hot)


def test_repair_is_linear_and_fills_from_neighbours():
    rng = np.random.default_rng(0)
    v, u = np.mgrid[0:40, 0:50]
    smooth = 100 + u + 2 * v
    bad = np.zeros((40, 50), bool)
    bad[10, 10] = bad[20, 20:23] = bad[0, 0] = True  # a single pixel, a cluster, a corner
    broken = np.where(bad, 1e4, smooth).astype(np.float32)
    fixed = repair(broken, bad)
    assert np.abs(fixed - smooth)[bad].max() < 2.5 and np.array_equal(fixed[~bad], smooth[~bad])
    a, b = rng.normal(size=(2, 3, 40, 50)).astype(np.float32)
    assert np.allclose(repair(a + b, bad), repair(a, bad) + repair(b, bad), atol=1e-5)
    assert np.allclose(repair(a, bad)[1], repair(a[1], bad))  # frames one by one = the stack


# -- stages ----------------------------------------------------------------------------------------
def test_linearity_must_run_per_frame():
    """A flickering flame: linearising each frame gets the mean right; linearising the mean does not."""
    cam = camera()
    truth = flame_image(peak=2000.0)
    flicker = np.array([0.3, 1.7] * 6)[:, None, None]  # the flame's heat release swinging +-70 %
    raw = cam.apply(truth[None] * flicker)
    config = PreprocessConfig()
    per_frame = corrected_mean(config, raw)
    chain = CorrectionChain(config, inputs())
    with pytest.raises(ReconstructionInputError, match="per frame"):
        chain.correct_mean(raw.mean(axis=0))
    on_mean = chain.image_stage(chain.frame_stage(raw.mean(axis=0)[None])[0]).images
    assert rms_fraction(per_frame, truth) < 0.002 < rms_fraction(on_mean, truth)


def test_streaming_equals_frame_by_frame_and_keeps_the_raw_checksum(raw_frames):
    _, raw = raw_frames
    chain = CorrectionChain(PreprocessConfig(), inputs())
    bins = np.arange(raw.shape[0]) % 3 - (np.arange(raw.shape[0]) == 4)  # frame 4 left out
    means = stream_corrected_means(raw, chain, bins, n_bins=3, chunk_frames=4)
    frames = chain.frame_stage(raw)
    for b in range(3):
        assert np.allclose(means.bin_means[b], frames[bins == b].mean(axis=0), atol=1e-3)
    assert means.checksum == stream_bin_means(raw).checksum
    full = chain.correct(raw[bins == 0]).images.mean(axis=0)
    assert np.allclose(chain.image_stage(means.bin_means[0]).images, full, atol=0.05)


def test_linear_chain_on_means_equals_the_chain_on_frames(raw_frames):
    _, raw = raw_frames
    chain = CorrectionChain(PreprocessConfig(linearity=False), inputs())
    assert chain.frame_steps == [] and "dark" in chain.image_steps
    on_mean = chain.correct_mean(raw.mean(axis=0)).images
    assert np.allclose(on_mean, chain.correct(raw).images.mean(axis=0), atol=0.05)
    streamed, means = corrected_bin_images(raw, chain, chunk_frames=5)  # the plain stream_bin_means pass
    assert (
        np.allclose(streamed.images[0], on_mean, atol=1e-3)
        and means.checksum == stream_bin_means(raw).checksum
    )


def test_clip_raises_negatives_to_epsilon_never_zero():
    cam = camera()
    raw = cam.dark_stack(3)  # no light: about half the corrected pixels fall below zero
    config = PreprocessConfig(clip_epsilon_counts=0.5)
    out = CorrectionChain(config, inputs()).correct(raw).images
    assert out.min() == pytest.approx(0.5) and np.mean(out == np.float32(0.5)) > 0.2
    unclipped = CorrectionChain(config.without("clip"), inputs()).correct(raw).images
    assert unclipped.min() < 0 and np.array_equal(out[unclipped > 0.5], unclipped[unclipped > 0.5])
    with pytest.raises(ValidationError):
        PreprocessConfig(clip_epsilon_counts=0.0)


# -- crop and masks ---------------------------------------------------------------------------------
def test_crop_keeps_the_window_and_reports_its_offset(raw_frames):
    _, raw = raw_frames
    config = PreprocessConfig(crop={"rows": [10, 90], "cols": [4, 124]})
    chain = CorrectionChain(config, inputs())
    result = chain.correct(raw[:2])
    full = CorrectionChain(config.without("crop"), inputs()).correct(raw[:2]).images
    assert result.images.shape == (2, 80, 120) and result.mask.shape == (80, 120)
    assert np.array_equal(result.images, full[:, 10:90, 4:124])
    assert chain.crop_offset_px == (10, 4)
    too_big = CorrectionChain(PreprocessConfig(crop={"rows": [0, 200], "cols": [0, 10]}), inputs())
    with pytest.raises(ReconstructionInputError, match="exceed"):
        too_big.correct(raw[:1])


def test_masks_from_polygons_and_files_per_view(tmp_path):
    shape = (30, 40)
    burner = np.zeros(shape, np.uint8)
    burner[25:, 10:30] = 255
    cv2.imwrite(str(tmp_path / "burner.png"), burner)
    walls = np.zeros(shape, bool)
    walls[:, :3] = True
    np.save(tmp_path / "walls.npy", walls)
    regions = [
        MaskRegion(name="burner", kind="burner", image_file=str(tmp_path / "burner.png")),
        MaskRegion(name="walls", kind="walls", image_file=str(tmp_path / "walls.npy")),
        MaskRegion(
            name="paint",
            kind="painted_enclosure",
            polygon_px=[(35.5, -1), (40, -1), (40, 31), (35.5, 31)],
            view_angle_deg=30.0,
        ),
    ]
    at_30, at_0 = view_mask(regions, shape, 30.0), view_mask(regions, shape, 0.0)
    assert not at_30[25:, 10:30].any() and not at_30[:, :3].any() and not at_30[:, 36:].any()
    assert at_0[:, 36:].all() and at_0[:25, 3:].all()
    assert at_30.sum() == 30 * 40 - 5 * 20 - 30 * 3 - 30 * 4  # the polygon holds pixel centres 36..39
    with pytest.raises(ReconstructionInputError, match="is \\(30, 40\\)"):
        view_mask(regions[:1], (31, 40))


# -- config, inputs, records ------------------------------------------------------------------------
def test_config_is_validated_and_recorded():
    with pytest.raises(ValidationError, match="crop.rows"):
        PreprocessConfig(crop={"rows": [5, 5], "cols": [0, 1]})
    with pytest.raises(ValidationError, match="exactly one"):
        MaskRegion(name="x")
    with pytest.raises(ValidationError):
        PreprocessConfig(dark_subtraction=True)  # unknown key
    with pytest.raises(ValueError, match="unknown steps"):
        PreprocessConfig().without("gamma")
    config = PreprocessConfig(masks=[{"name": "b", "polygon_px": [[0, 0], [1, 0], [1, 1]]}])
    assert PreprocessConfig.model_validate(json.loads(config.to_json())) == config
    assert config.without("flat", "masks").enabled_steps() == [
        "dark",
        "linearity",
        "background",
        "hot_pixels",
        "clip",
    ]


def test_chain_refuses_a_step_without_its_input_and_mismatched_shapes():
    with pytest.raises(ReconstructionInputError, match="'background' is on but no background"):
        CorrectionChain(PreprocessConfig(), CorrectionInputs(dark=inputs().dark, response=inputs().response))
    with pytest.raises(ReconstructionInputError, match="differ in shape"):
        CorrectionChain(
            PreprocessConfig(linearity=False, flat=False, hot_pixels=False),
            CorrectionInputs(dark=np.zeros((4, 4)), background=np.zeros((4, 5))),
        )
    chain = CorrectionChain(PreprocessConfig(), inputs())
    with pytest.raises(ReconstructionInputError, match="calibration inputs are"):
        chain.correct(np.zeros((1, 5, 5), np.uint16))


def test_outputs_record_the_chain(raw_frames):
    _, raw = raw_frames
    chain = CorrectionChain(PreprocessConfig(dark=True, flat=False), inputs(), view_angle_deg=-30.0)
    record = json.loads(chain.attrs()["preprocess"])
    assert record["config"]["flat"] is False and record["view_angle_deg"] == -30.0
    assert record["frame_steps"] == ["dark", "linearity"]
    assert record["image_steps"] == ["background", "hot_pixels", "clip"]
    assert record["sources"] == {"test": "sim"} and record["bad_pixels_repaired"] == camera().bad_pixels.sum()
    assert chain.correct(raw[:1]).chain == record


def test_response_and_inputs_round_trip_through_hdf5(tmp_path):
    import h5py

    inputs().save(tmp_path / "inputs.h5")
    back = CorrectionInputs.load(tmp_path / "inputs.h5")
    assert np.array_equal(back.dark, inputs().dark) and back.sources == inputs().sources
    assert np.array_equal(back.response.curvature, inputs().response.curvature)
    with h5py.File(tmp_path / "inputs.response.h5") as f:
        assert f["gain"].attrs["units"] == "1" and list(f["curvature"].attrs["units"]) == [
            "1/counts",
            "1/counts^2",
        ]
    with pytest.raises(ReconstructionInputError, match="not an intensifier response"):
        IntensifierResponse.load(tmp_path / "inputs.h5")


@settings(max_examples=20, deadline=None)
@given(d1=st.floats(0.5, 2.0), d2=st.floats(0.0, 0.3), d3=st.floats(-0.05, 0.05))
def test_fit_recovers_an_exact_cubic_inverse(d1, d2, d3):
    """Counts whose levels follow L = d1 x + d2 x^2 + d3 x^3 exactly give back the curvature and a zero residual."""
    x = np.linspace(0.1, 1.0, 6)[:, None, None] * np.array([[1000.0, 2000.0]])[None]  # two pixels
    scale = np.array([[1000.0, 2000.0]])
    u = x / scale  # each pixel in its own units: same inverse, different gains
    levels = (d1 * u + d2 * u**2 + d3 * u**3)[:, 0, 0]
    response = fit_response(x, levels)
    c2 = d2 / d1 / scale
    c3 = d3 / d1 / scale**2
    assert np.allclose(response.curvature[0], c2, rtol=1e-4, atol=1e-12)
    assert np.allclose(response.curvature[1], c3, rtol=1e-3, atol=1e-14)
    assert np.allclose(response.gain[0, 1] / response.gain[0, 0], 2.0, rtol=1e-5)
    assert np.nanmax(response.fit_residual) < 1e-6


def test_clipping_each_frame_would_bias_the_mean():
    """Why the clip runs on the output: clipped before averaging, flame-free pixels gain a false glow."""
    raw = camera().dark_stack(32)
    chain = CorrectionChain(PreprocessConfig(background=False), inputs())  # dark frames: zero light
    good = ~chain.bad_pixels
    clip_then_mean = chain.correct(raw).images.mean(axis=0)  # every frame corrected and clipped
    mean_then_clip = chain.image_stage(stream_corrected_means(raw, chain).mean).images
    assert clip_then_mean[good].mean() > 0.6  # ~ read noise / sqrt(2 pi) = 0.8 counts of false glow
    assert mean_then_clip[good].mean() < 0.25
