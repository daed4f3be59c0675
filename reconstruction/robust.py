"""Robust linear least squares by iteratively reweighted least squares (IRLS).

The thesis fitted its calibration polynomials with MATLAB's ``robustfit`` (bisquare weights, tuning
constant 4.685, scale from the median absolute deviation). :func:`irls_lstsq` does the same for several
right-hand sides at once, with one weight per *point* computed from the norm of its residual vector,
so a wrongly detected dot is down-weighted in u and v together.
"""

from __future__ import annotations

import numpy as np

BISQUARE_TUNING = 4.685
HUBER_TUNING = 1.345
# median of a 2D residual norm with independent N(0, s^2) components is s * sqrt(2 ln 2)
_RAYLEIGH_MEDIAN = float(np.sqrt(2.0 * np.log(2.0)))


def residual_scale(norms: np.ndarray, n_dims: int) -> float:
    """Robust per-component scale of residual vectors from the median of their norms."""
    med = float(np.median(norms))
    if n_dims == 1:
        return med / 0.6745
    if n_dims == 2:
        return med / _RAYLEIGH_MEDIAN
    return med / np.sqrt(n_dims - 2.0 / 3.0)  # Wilson-Hilferty approximation of the chi median


def bisquare_weights(norms: np.ndarray, scale: float) -> np.ndarray:
    """Tukey bisquare weights of residual norms (0 beyond ``BISQUARE_TUNING * scale``)."""
    r = np.asarray(norms) / scale
    return np.where(r < BISQUARE_TUNING, (1.0 - (r / BISQUARE_TUNING) ** 2) ** 2, 0.0)


def irls_lstsq(
    design: np.ndarray,
    targets: np.ndarray,
    *,
    min_scale: float = 0.0,
    huber_iterations: int = 3,
    max_iterations: int = 50,
    tolerance: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``design @ coeffs ~ targets`` robustly.

    ``design`` is (N, P), ``targets`` (N, K); returns ``coeffs`` (P, K) and per-point ``weights`` (N,) in
    [0, 1] (0: rejected as an outlier). ``min_scale`` floors the robust residual scale (in target
    units), so that a nearly exact fit does not reject points for model errors below the measurement
    precision. A few Huber iterations from the ordinary least-squares start
    are followed by Tukey bisquare iterations until the coefficients stop changing.
    """
    a = np.asarray(design, dtype=np.float64)
    b = np.asarray(targets, dtype=np.float64)
    if b.ndim == 1:
        b = b[:, None]
    weights = np.ones(a.shape[0])
    coeffs = np.linalg.lstsq(a, b, rcond=None)[0]
    for iteration in range(max_iterations):
        norms = np.linalg.norm(b - a @ coeffs, axis=1)
        scale = max(residual_scale(norms, b.shape[1]), min_scale)
        if scale <= 1e-12 * (1.0 + float(np.max(np.abs(b)))):
            break  # exact data: nothing to down-weight
        if iteration < huber_iterations:
            weights = np.minimum(1.0, HUBER_TUNING * scale / np.maximum(norms, 1e-300))
        else:
            weights = bisquare_weights(norms, scale)
        sw = np.sqrt(weights)[:, None]
        new = np.linalg.lstsq(a * sw, b * sw, rcond=None)[0]
        change = float(np.max(np.abs(new - coeffs)))
        coeffs = new
        if iteration >= huber_iterations and change <= tolerance * (1.0 + float(np.max(np.abs(coeffs)))):
            break
    return coeffs, weights
