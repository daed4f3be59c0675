"""Disparity maps: where a recorded image sits relative to the reprojection of a reconstruction.

The image is cut into overlapping square windows; windows where the recorded signal is strong are
kept. In each, the recorded image ``I`` is modelled as the reprojection ``P`` moved by the disparity
``d`` (px), with a free gain and offset (a reconstruction made without the view does not reproduce its
brightness exactly)::

    I(x) = g P(x - d) + b

solved by Gauss-Newton (Lucas-Kanade): linearised, ``I = g P - g d . grad P + b`` is linear in
``(g, -g d_u, -g d_v, b)``; ``P`` is resampled at the current ``d`` (cubic spline) and the step repeated
until it moves less than 1e-3 px. The start is the integer peak of the whole image's cross-correlation,
so shifts of several pixels are found. Each window gets the standard error of ``d`` from the
residuals of its fit (its confidence is ``1 / std^2``), and the windowed normalised correlation after
alignment; ill-conditioned windows (an edge along one direction only) are dropped.

Sign: ``d`` is recorded minus reprojected position, so a camera that predicts ``u`` should predict
``u + d``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.ndimage
import scipy.signal

LK_TOLERANCE_PX = 1e-3
LK_MAX_STEPS = 20
MIN_CONDITION = 1e-3  # smallest / largest eigenvalue of a window's gradient structure tensor


@dataclass(frozen=True)
class DisparitySettings:
    """How disparities are measured (all in px, except the fractions)."""

    window_px: int = 0  # 0: one window, the whole image
    step_px: int = 12
    min_signal_fraction: float = 0.15  # of the brightest window's mean recorded signal
    max_shift_px: float = 6.0
    min_correlation: float = 0.5

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class DisparityMap:
    """Disparities of one view, one row per window.

    ``centres_px`` (M, 2) window centres (u, v); ``disparity_px`` (M, 2); ``covariance_px2`` (M, 2, 2) its
    covariance (an edge window knows the disparity across the edge, not along it); ``correlation`` (M,) normalised correlation after alignment; ``weight`` (M,) the
    robust weight the correction fit gave the window (1 until fitted, 0 = rejected as an outlier).
    """

    centres_px: np.ndarray
    disparity_px: np.ndarray
    covariance_px2: np.ndarray
    correlation: np.ndarray
    weight: np.ndarray

    @property
    def n_windows(self) -> int:
        return int(self.centres_px.shape[0])

    @property
    def std_px(self) -> np.ndarray:
        """Standard error of each window's disparity (px): sqrt of the covariance's trace."""
        return np.sqrt(np.maximum(np.trace(self.covariance_px2, axis1=1, axis2=2), 1e-18))

    @property
    def confidence(self) -> np.ndarray:
        """``1 / std^2`` per window (px^-2)."""
        return 1.0 / self.std_px**2

    def whitening(self) -> np.ndarray:
        """(M, 2, 2) matrices ``L`` with ``L^T L`` the inverse covariance (information) of each window."""
        cov = self.covariance_px2 + 1e-12 * np.eye(2)
        return np.linalg.cholesky(np.linalg.inv(cov)).transpose(0, 2, 1)

    def with_weights(self, weight: np.ndarray) -> DisparityMap:
        return DisparityMap(
            self.centres_px,
            self.disparity_px,
            self.covariance_px2,
            self.correlation,
            np.asarray(weight, dtype=np.float64),
        )

    def rms_px(self) -> float:
        """Confidence- and robust-weighted RMS of the disparity magnitudes (NaN without windows)."""
        w = self.confidence * self.weight
        if self.n_windows == 0 or w.sum() <= 0:
            return float("nan")
        return float(np.sqrt(np.sum(w * np.sum(self.disparity_px**2, axis=1)) / w.sum()))

    def rms_axes_px(self) -> np.ndarray:
        """(2,) the weighted RMS of the u and of the v disparities (NaN without windows)."""
        w = self.confidence * self.weight
        if self.n_windows == 0 or w.sum() <= 0:
            return np.full(2, np.nan)
        return np.sqrt(np.sum(w[:, None] * self.disparity_px**2, axis=0) / w.sum())

    def to_dict(self) -> dict:
        return {
            k: getattr(self, k).tolist()
            for k in ("centres_px", "disparity_px", "covariance_px2", "correlation", "weight")
        }


def integer_shift(recorded: np.ndarray, reprojected: np.ndarray, max_shift_px: float) -> np.ndarray:
    """Integer (du, dv) maximising the cross-correlation of the two images within ``max_shift_px``."""
    a = recorded - recorded.mean()
    b = reprojected - reprojected.mean()
    corr = scipy.signal.fftconvolve(a, b[::-1, ::-1], mode="full")
    rows, cols = b.shape
    centre = np.array([rows - 1, cols - 1])
    r = int(np.ceil(max_shift_px))
    sub = corr[centre[0] - r : centre[0] + r + 1, centre[1] - r : centre[1] + r + 1]
    dv, du = np.unravel_index(int(np.argmax(sub)), sub.shape)
    return np.array([du - r, dv - r], dtype=np.float64)


def _window_fit(
    rec: np.ndarray, patch: np.ndarray, margin: int, start: np.ndarray, taper: np.ndarray, max_shift_px: float
):
    """Gauss-Newton fit of ``rec = g P(x - d) + b`` in one window; (d, std, correlation) or None."""
    d = start.copy()
    n = rec.size
    y = rec.ravel()
    w = taper.ravel()
    for _ in range(LK_MAX_STEPS):
        moved = scipy.ndimage.shift(patch, (d[1], d[0]), order=3, mode="nearest")
        core = moved[margin:-margin, margin:-margin]
        gv, gu = np.gradient(moved)
        gu = gu[margin:-margin, margin:-margin].ravel()
        gv = gv[margin:-margin, margin:-margin].ravel()
        a = np.stack([core.ravel(), -gu, -gv, np.ones(n)], axis=1)
        normal = (a * w[:, None]).T @ a
        tensor = normal[1:3, 1:3]
        eig = np.linalg.eigvalsh(tensor)
        if eig[-1] <= 0 or eig[0] / eig[-1] < MIN_CONDITION:
            return None
        try:
            theta = np.linalg.solve(normal, (a * w[:, None]).T @ y)
        except np.linalg.LinAlgError:
            return None
        if theta[0] <= 0:
            return None
        step = theta[1:3] / theta[0]
        d = d + step
        if np.hypot(*(d - start)) > max_shift_px:
            return None
        if np.hypot(*step) < LK_TOLERANCE_PX:
            break
    residual = y - a @ theta
    dof = max(w.sum() - 4.0, 1.0)
    sigma2 = float(np.sum(w * residual**2) / dof)
    cov = sigma2 * np.linalg.inv(normal)
    jac = np.array(
        [[-theta[1] / theta[0] ** 2, 1.0 / theta[0], 0.0], [-theta[2] / theta[0] ** 2, 0.0, 1.0 / theta[0]]]
    )
    cov_d = jac @ cov[:3, :3] @ jac.T
    cm = core.ravel() - np.average(core.ravel(), weights=w)
    rm = y - np.average(y, weights=w)
    corr = float(np.sum(w * cm * rm) / np.sqrt(np.sum(w * cm**2) * np.sum(w * rm**2) + 1e-300))
    return d, cov_d, corr


def image_pair(recorded: np.ndarray, reprojected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The recorded and reprojected images as float64, refused unless their shapes agree."""
    rec = np.asarray(recorded, dtype=np.float64)
    rep = np.asarray(reprojected, dtype=np.float64)
    if rec.shape != rep.shape:
        raise ValueError(f"recorded {rec.shape} and reprojected {rep.shape} images differ in shape")
    return rec, rep


def measure_disparity(
    recorded: np.ndarray, reprojected: np.ndarray, settings: DisparitySettings | None = None
) -> DisparityMap:
    """The disparity map of one view: ``recorded`` image against the ``reprojected`` reconstruction."""
    s = settings or DisparitySettings()
    rec, rep = image_pair(recorded, reprojected)
    rows, cols = rec.shape
    if s.window_px == 0:  # one window: the whole image
        hv, hu, step_v, step_u = rows // 2, cols // 2, rows, cols
    else:
        hv = hu = min(s.window_px, rows, cols) // 2
        step_v = step_u = s.step_px
    margin = int(np.ceil(s.max_shift_px)) + 3
    start = integer_shift(rec, rep, s.max_shift_px)
    pad = margin + max(hv, hu)
    padded = np.pad(rep, pad, mode="edge")
    taper = np.outer(scipy.signal.windows.hann(2 * hv + 2)[1:-1], scipy.signal.windows.hann(2 * hu + 2)[1:-1])
    centres_v = np.arange(hv, rows - hv + 1, step_v)
    centres_u = np.arange(hu, cols - hu + 1, step_u)
    sums = np.array([[rec[v - hv : v + hv, u - hu : u + hu].mean() for u in centres_u] for v in centres_v])
    threshold = s.min_signal_fraction * sums.max() if sums.size and sums.max() > 0 else np.inf
    found = []
    for i, v in enumerate(centres_v):
        for j, u in enumerate(centres_u):
            if sums[i, j] < threshold:
                continue
            window = rec[v - hv : v + hv, u - hu : u + hu]
            top, left = v - hv + pad - margin, u - hu + pad - margin  # patch corner in padded
            patch = padded[top : top + 2 * hv + 2 * margin, left : left + 2 * hu + 2 * margin]
            fit = _window_fit(window, patch, margin, start, taper, s.max_shift_px)
            if fit is None or fit[2] < s.min_correlation:
                continue
            # the window [v - hv, v + hv) has its centre at v - 0.5 in pixel-centre coordinates
            found.append((u - 0.5, v - 0.5, *fit[0], *fit[1].ravel(), fit[2]))
    table = np.array(found, dtype=np.float64).reshape(-1, 9)
    return DisparityMap(
        table[:, 0:2], table[:, 2:4], table[:, 4:8].reshape(-1, 2, 2), table[:, 8], np.ones(len(table))
    )
