"""Image pre-processing: dark, background, intensifier flat-field and linearity, bad pixels, clip, crop, masks.

See ``docs/preprocessing.md``. Typical use in a pipeline::

    config = PreprocessConfig()                      # or the campaign's [preprocess] table
    inputs = build_inputs(config, dark_run=..., background_run=..., flat_runs=[...])
    chain = CorrectionChain(config, inputs, view_angle_deg=theta)
    corrected, raw_pass = corrected_bin_images(frames, chain, bin_index, n_bins=12)
    reconstruct(list(corrected.images), cameras, grid, mask=[corrected.mask] * n_views ...)
"""

from foundation.lazy_exports import lazy_exports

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

lazy_exports(
    __name__,
    {
        "bad_from_response": ".bad_pixels",
        "hot_from_dark": ".bad_pixels",
        "repair": ".bad_pixels",
        "build_inputs": ".builders",
        "flat_level_means": ".builders",
        "flat_response": ".builders",
        "run_mean": ".builders",
        "view_inputs": ".builders",
        "CorrectedImages": ".chain",
        "CorrectionChain": ".chain",
        "CorrectionInputs": ".chain",
        "STEP_ORDER": ".config",
        "Crop": ".config",
        "MaskRegion": ".config",
        "PreprocessConfig": ".config",
        "CroppedCamera": ".cropped_camera",
        "correct_chunk": ".kernels",
        "region_pixels": ".masks",
        "view_mask": ".masks",
        "IntensifierResponse": ".response",
        "fit_response": ".response",
        "corrected_bin_images": ".streaming",
        "stream_corrected_means": ".streaming",
    },
)
