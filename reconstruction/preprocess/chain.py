"""The correction chain: a config plus its calibration inputs, applied to frames or to mean images.

Steps run in :data:`~reconstruction.preprocess.config.STEP_ORDER`. They split in two stages:

- **frame stage** (per frame, :meth:`CorrectionChain.frame_stage`, a numba kernel): the linearity
  correction is non-linear, so it must see every frame, and the dark must come off before it. With the
  linearity on, the frame stage is dark + linearity; with it off, the frame stage is empty and the raw
  frames may be averaged as they are.
- **image stage** (:meth:`CorrectionChain.image_stage`, on a mean image or on frames): everything that
  is linear in the image and commutes with averaging: dark (when not done per frame), flat-field
  division, background subtraction, hot/dead pixel repair (a fixed map and a neighbour mean), then the
  clip to ``clip_epsilon_counts`` and the crop. Clipping is not linear, but it belongs to the image that
  goes to the reconstruction: clipping each frame before averaging would bias every noise-dominated
  pixel upwards (the mean of ``max(x, eps)`` exceeds ``max(mean x, eps)``), so it runs last, on
  whatever image is the output (a frame, when frames are corrected one by one).

The background image is the mean of a background run in raw counts; the chain carries it through the
same steps as the data (frame stage on the mean, then dark/flat), so switching a step off keeps data
and background in the same units. Running the frame stage on the background's mean instead of on each
of its frames is exact up to second order in its temporal noise (a static glow: ``c2 var(x)``, about
1e-4 counts for the simulated camera).

Masks are not applied to the pixel values: :attr:`CorrectionChain.mask` (True = use, cropped) goes to
``reconstruct(mask=...)``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import h5py
import numpy as np

from reconstruction.cameras.base import Camera
from reconstruction.errors import ReconstructionInputError
from reconstruction.preprocess.bad_pixels import bad_from_response, hot_from_dark, repair
from reconstruction.preprocess.config import PreprocessConfig
from reconstruction.preprocess.cropped_camera import CroppedCamera
from reconstruction.preprocess.kernels import correct_chunk
from reconstruction.preprocess.masks import view_mask
from reconstruction.preprocess.response import IntensifierResponse

INPUTS_FORMAT = "ctc-preprocess-inputs-1"


@dataclass(frozen=True)
class CorrectionInputs:
    """What the chain corrects with, all full-sensor ``(rows, cols)``; ``None`` when not measured."""

    dark: np.ndarray | None = None
    """mean dark frame, counts."""
    background: np.ndarray | None = None
    """mean background frame (glow, no flame), raw counts (dark included)."""
    response: IntensifierResponse | None = None
    sources: dict = field(default_factory=dict)
    """provenance: for each input its run path, frame count and checksum."""

    def save(self, path: str | Path) -> None:
        """One HDF5 file (datasets with ``units``; the response in group ``response``), never pickle."""
        with h5py.File(path, "w") as f:
            f.attrs["format"] = INPUTS_FORMAT
            f.attrs["sources"] = json.dumps(self.sources, sort_keys=True)
            for name in ("dark", "background"):
                image = getattr(self, name)
                if image is not None:
                    f.create_dataset(name, data=image).attrs["units"] = "counts"
        if self.response is not None:
            response_path = Path(path).with_suffix(".response.h5")
            self.response.save(response_path)
            with h5py.File(path, "a") as f:
                f.attrs["response_file"] = response_path.name

    @classmethod
    def load(cls, path: str | Path) -> CorrectionInputs:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != INPUTS_FORMAT:
                raise ReconstructionInputError(f"{path} is not a preprocess inputs file ({INPUTS_FORMAT})")
            images = {name: (f[name][()] if name in f else None) for name in ("dark", "background")}
            sources = json.loads(f.attrs["sources"])
            response_file = f.attrs.get("response_file")
        response = IntensifierResponse.load(path.parent / response_file) if response_file else None
        return cls(response=response, sources=sources, **images)


@dataclass(frozen=True)
class CorrectedImages:
    """The chain's output: images and the mask of the pixels to use (True = use)."""

    images: np.ndarray
    """(rows', cols') or (n, rows', cols') float32, cropped."""
    mask: np.ndarray
    """(rows', cols') bool."""
    chain: dict
    """:meth:`CorrectionChain.to_dict` of the chain that made them."""


class CorrectionChain:
    """A :class:`PreprocessConfig` bound to its :class:`CorrectionInputs` for one view.

    Refuses, naming the step, an enabled step whose input is missing, and inputs of different shapes.
    An auto step (``None``) is decided here: on when ``inputs`` hold what it needs
    (:meth:`PreprocessConfig.resolved`); ``config`` is the decided config, ``requested`` the one given.
    """

    def __init__(
        self, config: PreprocessConfig, inputs: CorrectionInputs, *, view_angle_deg: float | None = None
    ) -> None:
        available = {name for name in ("dark", "background", "response") if getattr(inputs, name) is not None}
        self.requested = config
        config = self.config = config.resolved(available)
        self.inputs = inputs
        self.view_angle_deg = view_angle_deg
        needs = {"dark": "dark", "linearity": "response", "flat": "response", "background": "background"}
        steps = config.enabled_steps()
        for step, name in needs.items():
            if step in steps and getattr(inputs, name) is None:
                raise ReconstructionInputError(
                    f"preprocess step {step!r} is on but no {name} was given: measure it or set {step} = false"
                )
        shapes = {
            n: np.shape(getattr(inputs, n)) for n in ("dark", "background") if getattr(inputs, n) is not None
        }
        if inputs.response is not None:
            shapes["response"] = inputs.response.shape
        if len(set(shapes.values())) > 1:
            raise ReconstructionInputError(f"preprocess inputs differ in shape: {shapes}")
        self.shape: tuple[int, int] | None = next(iter(shapes.values()), None)
        self.frame_steps = [s for s in ("dark", "linearity") if s in steps] if "linearity" in steps else []
        self.image_steps = [s for s in steps if s not in self.frame_steps and s != "masks"]
        self._build_maps(steps)

    def _build_maps(self, steps: list[str]) -> None:
        cfg, inp = self.config, self.inputs
        zeros = np.zeros(self.shape or (1, 1), np.float32)
        self._dark = np.asarray(inp.dark, np.float32) if "dark" in steps else zeros
        response = inp.response
        if "linearity" in steps:
            self._c2, self._c3 = (np.ascontiguousarray(c, np.float32) for c in response.curvature)
        else:
            self._c2 = self._c3 = zeros
        self._gain = None
        if "flat" in steps:
            gain = np.asarray(response.gain, np.float32)
            self._gain = np.where(gain > 0, gain, 1.0).astype(np.float32)  # dead pixels are repaired later
        bad = np.zeros(self.shape or (1, 1), bool)
        if "hot_pixels" in steps:
            if inp.dark is not None:
                bad |= hot_from_dark(inp.dark, cfg.hot_sigma)
            if response is not None:
                bad |= bad_from_response(
                    response, cfg.dead_gain_below, cfg.hot_gain_above, cfg.max_fit_residual
                )
        self.bad_pixels = bad
        """(rows, cols) full-sensor map of the pixels the hot_pixels step repairs."""
        self._background = None
        if "background" in steps:
            background = self.frame_stage(np.asarray(inp.background, np.float32)[None])
            self._background = self._to_light_units(background)[0]

    # -- stages ----------------------------------------------------------------------------------
    def frame_stage(self, frames: np.ndarray) -> np.ndarray:
        """Per-frame steps of ``frames`` (n, rows, cols) -> float32; just a float copy if there are none."""
        frames = self._check(frames, 3)
        if not self.frame_steps:
            return frames.astype(np.float32)
        out = np.empty(frames.shape, np.float32)
        # the kernel reads every pixel as float32: raw uint16 frames as they are, anything else as float32
        # (the same values, and one compiled variant fewer)
        raw = np.ascontiguousarray(frames, dtype=np.uint16 if frames.dtype == np.uint16 else np.float32)
        correct_chunk(raw, self._dark, self._c2, self._c3, out)
        return out

    def image_stage(self, images: np.ndarray) -> CorrectedImages:
        """The remaining steps on frame-stage output: a mean image (rows, cols) or frames (n, rows, cols)."""
        images = self._check(images, None)
        out = self._to_light_units(images) if images.ndim == 3 else self._to_light_units(images[None])[0]
        if self._background is not None:
            out -= self._background
        if "hot_pixels" in self.image_steps:
            out = repair(out, self.bad_pixels)
        if self.config.clip:
            np.maximum(out, np.float32(self.config.clip_epsilon_counts), out=out)
        mask = self.mask if self.shape is not None else self.mask_for(images.shape[-2:])
        return CorrectedImages(self._crop(out), mask, self.to_dict())

    def correct(self, frames: np.ndarray) -> CorrectedImages:
        """Every step, frame by frame: raw (n, rows, cols) -> corrected float32 frames."""
        return self.image_stage(self.frame_stage(frames))

    def correct_mean(self, raw_mean: np.ndarray) -> CorrectedImages:
        """Every step on the mean of raw frames; refused when a step must run per frame (linearity)."""
        if self.frame_steps:
            raise ReconstructionInputError(
                f"preprocess steps {self.frame_steps} run per frame: average frame_stage output "
                "(stream_corrected_means) and call image_stage, or set linearity = false"
            )
        return self.image_stage(raw_mean)

    def _to_light_units(self, frames: np.ndarray) -> np.ndarray:
        """Frame stage output -> dark off (if not yet) and divided by the gain: float32 (n, rows, cols)."""
        out = np.array(frames, dtype=np.float32, copy=True)
        if "dark" in self.config.enabled_steps() and "dark" not in self.frame_steps:
            out -= self._dark
        if self._gain is not None:
            out /= self._gain
        return out

    @property
    def frame_maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(dark, c2, c3) float32 maps of the per-frame kernels (zeros for a step that is off)."""
        return self._dark, self._c2, self._c3

    # -- geometry --------------------------------------------------------------------------------
    @property
    def crop_offset_px(self) -> tuple[int, int]:
        """(row, col) of the cropped image's first pixel in the full sensor (shift cameras by it)."""
        crop = self.config.crop
        return (0, 0) if crop is None else (crop.rows[0], crop.cols[0])

    def crop_camera(self, camera: Camera) -> Camera:
        """``camera`` (calibrated on full-sensor images) made to match this chain's cropped images."""
        crop = self.config.crop
        if crop is None:
            return camera
        return CroppedCamera(
            camera, self.crop_offset_px, (crop.rows[1] - crop.rows[0], crop.cols[1] - crop.cols[0])
        )

    @cached_property
    def mask(self) -> np.ndarray:
        """(rows', cols') True where the reconstruction may use a pixel (masks of this view, cropped)."""
        if self.shape is None:
            raise ReconstructionInputError("the chain has no inputs, so it does not know the image shape")
        return self.mask_for(self.shape)

    def mask_for(self, shape: tuple[int, int]) -> np.ndarray:
        """The (cropped) mask of full-sensor images of ``shape`` (a chain without inputs knows no shape)."""
        return self._crop(view_mask(self.config.masks, tuple(shape), self.view_angle_deg))

    def _crop(self, image: np.ndarray) -> np.ndarray:
        crop = self.config.crop
        if crop is None:
            return image
        rows, cols = image.shape[-2:]
        if crop.rows[1] > rows or crop.cols[1] > cols:
            raise ReconstructionInputError(
                f"crop rows {list(crop.rows)} cols {list(crop.cols)} exceed the image ({rows}, {cols})"
            )
        return image[..., crop.rows[0] : crop.rows[1], crop.cols[0] : crop.cols[1]]

    def _check(self, images: np.ndarray, ndim: int | None) -> np.ndarray:
        images = np.asarray(images)
        if ndim is not None and images.ndim != ndim or images.ndim not in (2, 3):
            raise ReconstructionInputError(
                f"images must be (n, rows, cols) or (rows, cols), got {images.shape}"
            )
        if self.shape is not None and images.shape[-2:] != self.shape:
            raise ReconstructionInputError(
                f"images are {images.shape[-2:]}, the calibration inputs are {self.shape}"
            )
        return images

    # -- record ----------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """What was done: config (auto steps decided), as requested, steps per stage, view, crop offset,
        inputs' provenance."""
        return {
            "config": self.config.to_dict(),
            "requested": self.requested.to_dict(),
            "frame_steps": list(self.frame_steps),
            "image_steps": list(self.image_steps),
            "masks_applied": bool(self.config.masks),
            "view_angle_deg": self.view_angle_deg,
            "crop_offset_px": list(self.crop_offset_px),
            "bad_pixels_repaired": int(self.bad_pixels.sum()) if "hot_pixels" in self.image_steps else 0,
            "sources": self.inputs.sources,
        }

    def attrs(self) -> dict[str, str]:
        """HDF5 attributes for a processed output: ``preprocess`` = :meth:`to_dict` as JSON."""
        return {"preprocess": json.dumps(self.to_dict(), sort_keys=True)}
