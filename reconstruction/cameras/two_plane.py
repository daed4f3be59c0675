"""The thesis's own camera model (2.1.6): image -> world polynomials on two plate planes.

For each calibration plane ``Z = z_k`` two polynomials of the image coordinates give the world point a
pixel sees on that plane (thesis eq. 2.3, cubic in u and v: 10 terms each). A pixel's line of sight is
the straight line through its two plane points. World -> image, which the projector needs, has no closed
form: :meth:`TwoPlaneCamera.project` inverts the model by Newton's method (the point's Z fixes the
position along every line of sight, leaving two equations in ``(u, v)``).

``as_rational()`` is an approximation: a Soloff polynomial fitted to ``project`` on a grid over the
calibrated region, extended in Z by ``RATIONAL_Z_EXTENSION`` plane gaps on either side; the largest
deviation found on that grid is kept in ``rational_error_px``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from reconstruction.cameras.base import RationalMap
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.fit_report import FitReport
from reconstruction.cameras.polynomial import MIN_RESIDUAL_SCALE_PX, PolynomialCamera, distinct_levels
from reconstruction.robust import irls_lstsq

NEWTON_ITERATIONS = 20
NEWTON_TOLERANCE_PX = 1e-9
RATIONAL_Z_EXTENSION = 3.0


def _image_terms(order: int) -> list[tuple[int, int]]:
    return [(total - b, b) for total in range(order + 1) for b in range(total + 1)]


def _basis_and_derivatives(uvn: np.ndarray, terms: Sequence[tuple[int, int]]) -> tuple[np.ndarray, ...]:
    """Monomials (N, P) of normalised image coordinates and their u and v derivatives."""
    u, v = uvn[:, 0], uvn[:, 1]

    def power(x: np.ndarray, e: int) -> np.ndarray:
        return x**e if e >= 0 else np.zeros_like(x)

    basis = np.stack([power(u, a) * power(v, b) for a, b in terms], axis=1)
    du = np.stack([a * power(u, a - 1) * power(v, b) for a, b in terms], axis=1)
    dv = np.stack([b * power(u, a) * power(v, b - 1) for a, b in terms], axis=1)
    return basis, du, dv


class TwoPlaneCamera:
    """Lines of sight from image -> world polynomials on two planes ``Z = planes_z_mm`` (thesis 2.1.6).

    ``coeffs`` is (2, P, 2): for plane k, the X and Y coefficients (mm) over the monomials ``terms`` of
    the normalised image coordinates ``(uv - image_centre_px) / image_scale_px``.
    """

    def __init__(
        self,
        *,
        image_shape: Sequence[int],
        order: int,
        planes_z_mm: Sequence[float],
        coeffs: np.ndarray,
        guess_matrix: np.ndarray,
        region_mm: Sequence[Sequence[float]],
        fit_report: FitReport | None = None,
        fit_summary: dict | None = None,
    ) -> None:
        rows, cols = (int(n) for n in image_shape)
        self._image_shape = (rows, cols)
        self.order = int(order)
        self.terms = _image_terms(self.order)
        self.planes_z_mm = np.asarray(planes_z_mm, dtype=np.float64).reshape(2)
        if self.planes_z_mm[0] == self.planes_z_mm[1]:
            raise ValueError("the two planes of a two-plane camera must differ in Z")
        self.coeffs = np.asarray(coeffs, dtype=np.float64)
        if self.coeffs.shape != (2, len(self.terms), 2):
            raise ValueError(f"coeffs must be shaped (2, {len(self.terms)}, 2), got {self.coeffs.shape}")
        self.guess_matrix = np.asarray(guess_matrix, dtype=np.float64).reshape(2, 4)  # affine world -> image
        self.region_mm = np.asarray(region_mm, dtype=np.float64).reshape(2, 3)  # (min, max) of the data
        self.image_centre_px = np.array([(cols - 1) / 2.0, (rows - 1) / 2.0])
        self.image_scale_px = max(rows, cols) / 2.0
        self.fit_report = fit_report
        self.fit_summary = fit_report.summary() if fit_report is not None else fit_summary
        self.rational_error_px: float | None = None

    @classmethod
    def fit(
        cls, world_mm: np.ndarray, image_px: np.ndarray, image_shape: Sequence[int], order: int = 3
    ) -> TwoPlaneCamera:
        """Fit the plane polynomials robustly to dots on exactly two Z levels."""
        world = np.asarray(world_mm, dtype=np.float64)
        image = np.asarray(image_px, dtype=np.float64)
        levels = distinct_levels(world[:, 2])
        if len(levels) != 2:
            raise CalibrationError(
                f"the two-plane model needs dots on exactly two Z levels (one dual-plane plate, not turned), "
                f"the data have {len(levels)}"
            )
        if not 1 <= order <= 5:
            raise CalibrationError(f"two-plane order = {order} is outside the allowed range 1..5")
        terms = _image_terms(order)
        rows, cols = (int(n) for n in image_shape)
        centre, scale = np.array([(cols - 1) / 2.0, (rows - 1) / 2.0]), max(rows, cols) / 2.0
        coeffs = np.zeros((2, len(terms), 2))
        weights = np.zeros(world.shape[0])
        for k, z in enumerate(levels):
            on = np.abs(world[:, 2] - z) <= 1e-3
            if np.count_nonzero(on) < 2 * len(terms):
                raise CalibrationError(
                    f"the two-plane model of order {order} needs at least {2 * len(terms)} dots per plane, "
                    f"plane Z = {z:g} mm has {np.count_nonzero(on)}"
                )
            design, _, _ = _basis_and_derivatives((image[on] - centre) / scale, terms)
            # robust scale floor: 0.02 px of detection precision, in mm on this plane
            mm_per_px = np.ptp(world[on, :2], axis=0).max() / max(np.ptp(image[on], axis=0).max(), 1.0)
            coeffs[k], weights[on] = irls_lstsq(
                design, world[on, :2], min_scale=MIN_RESIDUAL_SCALE_PX * mm_per_px
            )
        guess = np.linalg.lstsq(np.hstack([world, np.ones((world.shape[0], 1))]), image, rcond=None)[0].T
        region = np.stack([world.min(axis=0), world.max(axis=0)])
        cam = cls(
            image_shape=image_shape,
            order=order,
            planes_z_mm=levels,
            coeffs=coeffs,
            guess_matrix=guess,
            region_mm=region,
        )
        cam.fit_report = FitReport(residuals_px=image - cam.project(world), weights=weights)
        cam.fit_summary = cam.fit_report.summary()
        return cam

    @property
    def image_shape(self) -> tuple[int, int]:
        return self._image_shape

    def plane_points(self, image_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) that pixels (N, 2) see on the first and on the second plane."""
        basis, _, _ = _basis_and_derivatives(
            (np.asarray(image_px, float) - self.image_centre_px) / self.image_scale_px, self.terms
        )
        out = []
        for k in range(2):
            xy = basis @ self.coeffs[k]
            out.append(np.hstack([xy, np.full((xy.shape[0], 1), self.planes_z_mm[k])]))
        return out[0], out[1]

    def line_of_sight(self, image_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(point on the first plane (N, 3), unit direction towards the second plane (N, 3))."""
        p0, p1 = self.plane_points(image_px)
        d = p1 - p0
        return p0, d / np.linalg.norm(d, axis=1, keepdims=True)

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        p = np.asarray(points_mm, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points_mm must be shaped (N, 3), got {p.shape}")
        z0, z1 = self.planes_z_mm
        t = ((p[:, 2] - z0) / (z1 - z0))[:, None]
        uv = np.hstack([p, np.ones((p.shape[0], 1))]) @ self.guess_matrix.T
        for _ in range(NEWTON_ITERATIONS):
            uvn = (uv - self.image_centre_px) / self.image_scale_px
            basis, du, dv = _basis_and_derivatives(uvn, self.terms)
            c = (1 - t)[:, :, None] * self.coeffs[0][None] + t[:, :, None] * self.coeffs[1][None]  # (N, P, 2)
            f = np.einsum("np,npk->nk", basis, c) - p[:, :2]
            jac = np.stack(
                [np.einsum("np,npk->nk", du, c), np.einsum("np,npk->nk", dv, c)], axis=2
            )  # (N, 2, 2)
            step = np.linalg.solve(jac, f[:, :, None])[:, :, 0] * self.image_scale_px
            uv = uv - step
            if np.max(np.abs(step)) < NEWTON_TOLERANCE_PX:
                break
        return uv

    def as_rational(self) -> RationalMap:
        lo, hi = self.region_mm
        gap = hi[2] - lo[2]
        axes = [np.linspace(lo[k], hi[k], 11) for k in range(2)]
        axes.append(np.linspace(lo[2] - RATIONAL_Z_EXTENSION * gap, hi[2] + RATIONAL_Z_EXTENSION * gap, 7))
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        approx = PolynomialCamera.fit(grid, self.project(grid), self.image_shape, order=3)
        self.rational_error_px = float(
            np.max(np.linalg.norm(approx.project(grid) - self.project(grid), axis=1))
        )
        return approx.as_rational()

    def to_dict(self) -> dict:
        data = {
            "model": "two_plane",
            "image_shape": list(self.image_shape),
            "order": self.order,
            "planes_z_mm": self.planes_z_mm.tolist(),
            "coeffs_mm": self.coeffs.tolist(),
            "guess_matrix": self.guess_matrix.tolist(),
            "region_mm": self.region_mm.tolist(),
        }
        if self.fit_summary is not None:
            data["fit"] = dict(self.fit_summary)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> TwoPlaneCamera:
        if data.get("model") != "two_plane":
            raise ValueError(f"not a two-plane camera: model = {data.get('model')!r}")
        return cls(
            image_shape=data["image_shape"],
            order=int(data["order"]),
            planes_z_mm=data["planes_z_mm"],
            coeffs=np.asarray(data["coeffs_mm"]),
            guess_matrix=np.asarray(data["guess_matrix"]),
            region_mm=np.asarray(data["region_mm"]),
            fit_summary=data.get("fit"),
        )

    def __repr__(self) -> str:
        planes = self.planes_z_mm.tolist()
        return f"TwoPlaneCamera(order={self.order}, planes_z_mm={planes}, image_shape={self.image_shape})"
