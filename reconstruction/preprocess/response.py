"""Intensifier response: per-pixel gain and linearity fitted to a flat-field stack, saved as HDF5.

Input: ``K`` mean flat-field images (uniform light at known relative levels ``L_k``, e.g. intensifier
gate widths), dark subtracted: ``x_pk`` counts. For every pixel the *inverse* response is fitted as a
polynomial without constant term (no light, no counts):

    L ~ d1 x + d2 x^2 + d3 x^3          (degree 1..3; least squares over the K levels)

vectorised as one batch of small normal-equation systems (``(pixels, degree, degree)``). Fitting the
inverse directly means the correction is one Horner evaluation per pixel and frame.

From it:

- ``gain`` = (1 / d1) / median(1 / d1): the pixel's small-signal response relative to the median pixel
  (the flat field; median 1);
- ``curvature`` ``(c2, c3)`` = ``(d2 / d1, d3 / d1)``: linearised counts ``x (1 + c2 x + c3 x^2)``, which
  keep the pixel's own small-signal gain, so the linearity and flat steps are separate and commute;
- ``fit_residual``: RMS residual of the fit over the K levels, as a fraction of the top level (quality
  map; large where a pixel is dead, hot or does not follow a smooth response).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from reconstruction.errors import ReconstructionInputError

FORMAT = "ctc-intensifier-response-1"


@dataclass(frozen=True)
class IntensifierResponse:
    """Per-pixel gain and linearity of the camera + intensifier."""

    gain: np.ndarray
    """(rows, cols) float32 small-signal gain relative to the median pixel."""
    curvature: np.ndarray
    """(2, rows, cols) float32 ``c2`` (1/counts) and ``c3`` (1/counts^2) of ``x (1 + c2 x + c3 x^2)``."""
    fit_residual: np.ndarray
    """(rows, cols) float32 RMS residual / top level (NaN where the fit failed)."""
    levels: np.ndarray
    """(K,) relative light levels of the flats."""
    level_units: str = "relative"
    degree: int = 3

    @property
    def shape(self) -> tuple[int, int]:
        return self.gain.shape

    def save(self, path: str | Path) -> None:
        """Write to HDF5 (datasets with ``units``), never pickle."""
        with h5py.File(path, "w") as f:
            f.attrs["format"] = FORMAT
            f.attrs["degree"] = self.degree
            f.create_dataset("gain", data=self.gain).attrs["units"] = "1"
            curv = f.create_dataset("curvature", data=self.curvature)
            curv.attrs["units"] = ["1/counts", "1/counts^2"]
            f.create_dataset("fit_residual", data=self.fit_residual).attrs["units"] = (
                "1 (fraction of top level)"
            )
            f.create_dataset("levels", data=self.levels).attrs["units"] = self.level_units

    @classmethod
    def load(cls, path: str | Path) -> IntensifierResponse:
        """Read a file written by :meth:`save`."""
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise ReconstructionInputError(
                    f"{path} is not an intensifier response file (format {f.attrs.get('format')!r}, "
                    f"expected {FORMAT!r})"
                )
            return cls(
                gain=f["gain"][()],
                curvature=f["curvature"][()],
                fit_residual=f["fit_residual"][()],
                levels=f["levels"][()],
                level_units=str(f["levels"].attrs["units"]),
                degree=int(f.attrs["degree"]),
            )


def fit_response(
    flat_means: np.ndarray,
    levels: np.ndarray,
    *,
    degree: int = 3,
    level_units: str = "relative",
    valid: np.ndarray | None = None,
) -> IntensifierResponse:
    """Fit the per-pixel inverse response to dark-subtracted mean flats ``(K, rows, cols)`` at ``levels``.

    ``valid`` ``(K, rows, cols)`` bool leaves points out of a pixel's fit (e.g. where the flat reached
    the camera's full scale); a pixel left with fewer than ``degree`` points has no fit (NaN residual).
    """
    x = np.asarray(flat_means, dtype=np.float64)
    levels = np.asarray(levels, dtype=np.float64)
    if x.ndim != 3 or levels.shape != (x.shape[0],):
        raise ReconstructionInputError(
            f"flat_means must be (K, rows, cols) with one level each; got {x.shape} and {levels.shape} levels"
        )
    if not 1 <= degree <= 3:
        raise ReconstructionInputError(f"linearity degree = {degree}: allowed 1..3")
    if x.shape[0] < degree + 1:
        raise ReconstructionInputError(
            f"{x.shape[0]} flat levels cannot fit a degree-{degree} response with a residual: need >= {degree + 1}"
        )
    if np.any(levels <= 0) or not np.all(np.isfinite(x)):
        raise ReconstructionInputError("flat levels must be > 0 and the flat images finite")
    k, rows, cols = x.shape
    scale = max(float(np.median(x[np.argmax(levels)])), 1.0)  # conditioning: x / scale ~ 1 at the top
    xs = x.reshape(k, -1) / scale
    weight = np.ones_like(xs) if valid is None else np.asarray(valid, dtype=np.float64).reshape(k, -1)
    phi = np.stack([xs ** (j + 1) for j in range(degree)], axis=-1)  # (K, P, degree)
    normal = np.einsum("kp,kpi,kpj->pij", weight, phi, phi)
    rhs = np.einsum("kp,kpi,k->pi", weight, phi, levels)
    conditioned = np.abs(np.linalg.det(normal)) > 1e-12 * np.einsum("pii->p", normal) ** degree
    d = np.full((rows * cols, degree), np.nan)
    d[conditioned] = np.linalg.solve(normal[conditioned], rhs[conditioned, :, None])[..., 0]
    residual = np.einsum("kpi,pi->kp", phi, d) - levels[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        fit_residual = np.sqrt(np.sum(weight * residual**2, axis=0) / weight.sum(axis=0)) / levels.max()
    d1 = d[:, 0] / scale  # back to counts
    valid = conditioned & (d1 > 0)
    small_signal = np.where(valid, 1.0 / np.where(valid, d1, 1.0), 0.0)
    if not np.any(valid):
        raise ReconstructionInputError("no pixel of the flat field has a positive response")
    gain = small_signal / np.median(small_signal[valid])
    curvature = np.zeros((2, rows * cols))
    for j in range(1, degree):
        curvature[j - 1] = np.where(valid, d[:, j] / scale ** (j + 1) / np.where(valid, d1, 1.0), 0.0)
    fit_residual[~valid] = np.nan
    return IntensifierResponse(
        gain=gain.reshape(rows, cols).astype(np.float32),
        curvature=curvature.reshape(2, rows, cols).astype(np.float32),
        fit_residual=fit_residual.reshape(rows, cols).astype(np.float32),
        levels=levels,
        level_units=level_units,
        degree=degree,
    )
