"""Global parametric registration: the smooth warp between a recorded image and a reprojection.

The recorded image ``I`` is modelled as the reprojection ``P`` displaced by a polynomial field ``d(x)``
(an :class:`ImageCorrection`: shift, affine or quadratic) with a free gain and offset::

    I(x) = g P(x - d(x)) + b

fitted over the whole image at once by Gauss-Newton (forward-additive Lucas-Kanade): at the current
``d``, ``P`` is resampled (cubic spline), and ``I = g P_w - g grad P_w . B(x) dc + b`` is linear in
``(g, b, g dc)``; repeated until the step moves no pixel of the flame by more than 1e-4 px. The start
is the integer peak of the images' cross-correlation, so shifts of several pixels are found. Every
pixel takes part, so a handful of warp parameters is fitted from thousands of pixels: far less noisy
than fitting a field to windows (on a thin flame most windows see an edge and suffer the aperture
problem). ``covariance`` is the parameters' covariance from the residuals; the residuals of a judge's
reprojection are dominated by its artefacts, which are correlated, so it is optimistic and the loop does
not use it as its significance test (see ``self_calibrate``: the judges' own bias is measured instead).

Sign: ``d`` is recorded minus reprojected position, as in :mod:`.disparity`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.ndimage

from reconstruction.self_calibration.correction import ImageCorrection, correction_terms
from reconstruction.self_calibration.disparity import image_pair, integer_shift

GN_MAX_STEPS = 30
GN_TOLERANCE_PX = 1e-4
SUPPORT_FRACTION = 0.02  # pixels where either image exceeds this fraction of its maximum take part
SUPPORT_DILATION_PX = 4


@dataclass(frozen=True)
class WarpFit:
    """A fitted warp: ``warp`` the displacement field (px), ``gain``/``offset`` of the model,
    ``covariance`` (2P, 2P) of the du then dv coefficients, ``correlation`` after alignment, ``steps``."""

    warp: ImageCorrection
    gain: float
    offset: float
    covariance: np.ndarray
    correlation: float
    steps: int


def register_warp(
    recorded: np.ndarray, reprojected: np.ndarray, order: int = 1, max_shift_px: float = 6.0
) -> WarpFit:
    """Fit ``recorded(x) = g reprojected(x - d(x)) + b`` with ``d`` polynomial of total degree ``order``."""
    rec, rep = image_pair(recorded, reprojected)
    rows, cols = rec.shape
    support = (rec > SUPPORT_FRACTION * max(rec.max(), 1e-300)) | (
        rep > SUPPORT_FRACTION * max(rep.max(), 1e-300)
    )
    support = scipy.ndimage.binary_dilation(
        support, iterations=SUPPORT_DILATION_PX + int(np.ceil(max_shift_px))
    )
    vv, uu = np.nonzero(support)
    uv = np.stack([uu, vv], axis=1).astype(np.float64)
    warp = ImageCorrection.identity(rec.shape, order)
    basis = warp.basis(uv)
    n_terms = basis.shape[1]
    coeffs = np.zeros((n_terms, 2))
    coeffs[0] = integer_shift(rec, rep, max_shift_px)
    spline = scipy.ndimage.spline_filter(rep, order=3)
    y = rec[vv, uu]
    steps = 0
    for steps in range(1, GN_MAX_STEPS + 1):  # noqa: B007 (the count is reported)
        d = basis @ coeffs
        at = [vv - d[:, 1], uu - d[:, 0]]
        pw = scipy.ndimage.map_coordinates(spline, at, order=3, mode="nearest", prefilter=False)
        gu = _spline_derivative(spline, at, axis=1)
        gv = _spline_derivative(spline, at, axis=0)
        a = np.concatenate(
            [pw[:, None], np.ones((pw.size, 1)), -gu[:, None] * basis, -gv[:, None] * basis], axis=1
        )
        theta = np.linalg.lstsq(a, y, rcond=None)[0]
        gain = float(theta[0])
        if not gain > 0:
            raise ValueError("registration failed: the reprojection does not correlate with the image")
        delta = np.stack([theta[2 : 2 + n_terms], theta[2 + n_terms :]], axis=1) / gain
        coeffs = coeffs + delta
        if np.max(np.abs(basis @ delta)) < GN_TOLERANCE_PX:
            break
    residual = y - a @ theta
    sigma2 = float(residual @ residual) / max(y.size - a.shape[1], 1)
    cov = sigma2 * np.linalg.pinv(a.T @ a)[2:, 2:] / gain**2
    model = a[:, :2] @ theta[:2]
    corr = float(np.corrcoef(model, y)[0, 1])
    return WarpFit(replace(warp, coeffs=coeffs), gain, float(theta[1]), cov, corr, steps)


def _spline_derivative(spline: np.ndarray, at: list[np.ndarray], axis: int) -> np.ndarray:
    """Derivative along ``axis`` of the cubic spline (coefficients ``spline``) at points ``at``: a
    central difference of the interpolant over +-0.5 px (exact for the quadratic part)."""
    lo = [c.copy() for c in at]
    hi = [c.copy() for c in at]
    lo[axis] = lo[axis] - 0.5
    hi[axis] = hi[axis] + 0.5
    return scipy.ndimage.map_coordinates(
        spline, hi, order=3, mode="nearest", prefilter=False
    ) - scipy.ndimage.map_coordinates(spline, lo, order=3, mode="nearest", prefilter=False)


def warp_difference(a: ImageCorrection, b: ImageCorrection) -> ImageCorrection:
    """``a - b`` term by term (both on the same normalisation; the lower order is padded)."""
    order = max(a.order, b.order)
    coeffs = np.zeros((len(correction_terms(order)), 2))
    coeffs[: a.coeffs.shape[0]] += a.coeffs
    coeffs[: b.coeffs.shape[0]] -= b.coeffs
    return replace(a, order=order, coeffs=coeffs)
