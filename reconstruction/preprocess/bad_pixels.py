"""Hot and dead pixels: found from the dark frame and the intensifier response, repaired by neighbours.

Found (a fixed map, from calibration runs, not from the flame images):

- hot: the mean dark level exceeds its 3x3 median by more than ``hot_sigma`` robust sigmas (1.4826 x
  the median absolute deviation of that difference over the image);
- dead or wild: small-signal gain below ``dead_gain_below`` or above ``hot_gain_above``, a linearity fit
  residual above ``max_fit_residual``, or no fit at all.

Repaired: each bad pixel becomes the mean of its good 8-neighbours; clusters are filled from the
outside in (repeated passes). With a fixed map this is a linear operation, so it commutes with
averaging and runs on mean images.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from reconstruction.preprocess.response import IntensifierResponse

_OFFSETS = [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0)]


def hot_from_dark(dark_mean: np.ndarray, hot_sigma: float) -> np.ndarray:
    """(rows, cols) True where the dark level stands out of its 3x3 neighbourhood."""
    dark = np.asarray(dark_mean, dtype=np.float64)
    excess = dark - ndimage.median_filter(dark, size=3, mode="nearest")
    sigma = 1.4826 * np.median(np.abs(excess - np.median(excess)))
    return excess > hot_sigma * max(sigma, 1e-6)


def bad_from_response(
    response: IntensifierResponse, dead_gain_below: float, hot_gain_above: float, max_fit_residual: float
) -> np.ndarray:
    """(rows, cols) True where the gain or the linearity fit says the pixel cannot be trusted."""
    residual = np.nan_to_num(response.fit_residual, nan=np.inf)
    return (
        (response.gain < dead_gain_below) | (response.gain > hot_gain_above) | (residual > max_fit_residual)
    )


def repair(images: np.ndarray, bad: np.ndarray, max_passes: int = 8) -> np.ndarray:
    """Copy of ``images`` ((rows, cols) or (n, rows, cols)) with ``bad`` pixels set from good neighbours.

    Works on the bad pixels only (gathers of their 8 neighbours), so its cost does not grow with the
    image. A pixel with no good neighbour after ``max_passes`` passes (a cluster wider than 16 px) keeps
    its value.
    """
    out = np.array(images, dtype=np.float32, copy=True)
    todo = np.asarray(bad, dtype=bool).copy()
    rows, cols = todo.shape
    for _ in range(max_passes):
        r, c = np.nonzero(todo)
        if r.size == 0:
            break
        total = np.zeros((*out.shape[:-2], r.size), np.float64)
        count = np.zeros(r.size)
        for dr, dc in _OFFSETS:
            rr, cc = r + dr, c + dc
            inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
            rr, cc = np.where(inside, rr, 0), np.where(inside, cc, 0)
            use = inside & ~todo[rr, cc]
            total += np.where(use, out[..., rr, cc], 0.0)
            count += use
        fill = count > 0
        if not fill.any():
            break
        out[..., r[fill], c[fill]] = (total[..., fill] / count[fill]).astype(np.float32)
        todo[r[fill], c[fill]] = False
    return out
