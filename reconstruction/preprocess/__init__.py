"""Image pre-processing: dark, background, intensifier flat-field and linearity, bad pixels, clip, crop, masks.

See ``docs/preprocessing.md``. Typical use in a pipeline::

    config = PreprocessConfig()                      # or the campaign's [preprocess] table
    inputs = build_inputs(config, dark_run=..., background_run=..., flat_runs=[...])
    chain = CorrectionChain(config, inputs, view_angle_deg=theta)
    corrected, raw_pass = corrected_bin_images(frames, chain, bin_index, n_bins=12)
    reconstruct(list(corrected.images), cameras, grid, mask=[corrected.mask] * n_views ...)
"""

from reconstruction.preprocess.bad_pixels import bad_from_response, hot_from_dark, repair
from reconstruction.preprocess.builders import (
    build_inputs,
    flat_level_means,
    flat_response,
    run_mean,
    view_inputs,
)
from reconstruction.preprocess.chain import CorrectedImages, CorrectionChain, CorrectionInputs
from reconstruction.preprocess.config import STEP_ORDER, Crop, MaskRegion, PreprocessConfig
from reconstruction.preprocess.cropped_camera import CroppedCamera
from reconstruction.preprocess.kernels import correct_chunk
from reconstruction.preprocess.masks import region_pixels, view_mask
from reconstruction.preprocess.response import IntensifierResponse, fit_response
from reconstruction.preprocess.streaming import corrected_bin_images, stream_corrected_means

__all__ = [
    "STEP_ORDER",
    "CorrectedImages",
    "CorrectionChain",
    "CorrectionInputs",
    "Crop",
    "CroppedCamera",
    "IntensifierResponse",
    "MaskRegion",
    "PreprocessConfig",
    "bad_from_response",
    "build_inputs",
    "correct_chunk",
    "corrected_bin_images",
    "fit_response",
    "flat_level_means",
    "flat_response",
    "hot_from_dark",
    "region_pixels",
    "repair",
    "run_mean",
    "stream_corrected_means",
    "view_inputs",
    "view_mask",
]
