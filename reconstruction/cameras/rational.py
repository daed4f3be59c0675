"""The rational polynomial camera (RPC): image coordinates as ratios of polynomials of the world point.

Photogrammetry's rational function model (Hartley & Saxena 1997; Tao & Hu 2001) maps a world point
``(X, Y, Z)`` (mm) to a pixel by::

    u = P_u(X, Y, Z) / P_w(X, Y, Z),    v = P_v(X, Y, Z) / P_w(X, Y, Z)

with numerators ``P_u, P_v`` of total degree ``order`` (3) and a common denominator ``P_w`` of total
degree ``denominator_order`` whose constant term is 1. A pinhole is the case ``order = 1``,
``denominator_order = 1``; the Soloff polynomial the case without denominator. The denominator carries
the perspective division that a polynomial can only approximate by its Z terms; the numerators the
lens and refraction distortion. It fits the projector's (4, 4, 4)
:class:`~reconstruction.cameras.base.RationalMap` exactly. The Z degree of the numerators follows the rule of
the polynomial camera (at most *levels - 1* for a plate at *levels* distinct Z values, by default at
most 2), that of the denominator at most the same.

Fit (:meth:`RationalCamera.fit`): in normalised coordinates (as the polynomial camera), the linear
"DLT" problem ``P_u - u (P_w - 1) = u`` and the same in v, one joint least-squares system, gives the
start; Levenberg-Marquardt on the reprojection error with Tukey bisquare reweighting refines it. Refused
with :class:`~reconstruction.cameras.errors.CalibrationError`: a rank-deficient numerator or denominator
design (too few Z levels or points), a rank-deficient linear system, and a denominator that comes near
zero (a pole) among the calibration points or on the segments between them. Beyond the calibrated
region a rational camera may have a pole (at +-70 degrees through the glass its quadratic denominator
follows the grazing refraction near the enclosure wall and changes sign just outside the glass):
:meth:`RationalCamera.lowest_denominator` checks any volume.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares

from reconstruction.cameras.base import MAX_DEGREE, RationalMap
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.fit_report import FitReport
from reconstruction.cameras.normalised_frame import NormalisedFrame
from reconstruction.cameras.polynomial import (
    MAX_Z_ORDER,
    MIN_RESIDUAL_SCALE_PX,
    RANK_TOLERANCE,
    NormalisedDesign,
    checked_points,
    monomial_basis,
    monomial_terms,
    normalised_design,
    raw_mm_coefficients,
)
from reconstruction.robust import bisquare_weights, residual_scale

MODEL = "rational"
DEFAULT_DENOMINATOR_ORDER = 2  # measured best at +-70 degrees through the glass (calibration-diagnostics.md)
ROBUST_ROUNDS = 5
MIN_DENOMINATOR = 0.05  # of its value 1 at the centre of the calibrated region: no pole among the points
HULL_SAMPLES = 4000  # points on segments between calibration points where the denominator is checked


def denominator_terms(denominator_order: int, z_order: int) -> list[tuple[int, int, int]]:
    """The denominator's monomials without the constant term (whose coefficient is fixed at 1)."""
    return monomial_terms(denominator_order, min(z_order, denominator_order))[1:]


class RationalCamera(NormalisedFrame):
    """A world -> image rational polynomial camera (see the module docstring).

    ``coeffs`` (P, 2) are the u and v numerator coefficients of ``terms``, ``denominator_coeffs`` (Q,) the
    denominator's of ``denominator_terms`` (constant term 1), all over the normalised world coordinates
    ``(p - world_centre_mm) / world_scale_mm``, giving normalised pixels ``(uv - image_centre_px) /
    image_scale_px``.
    """

    def __init__(
        self,
        *,
        image_shape: Sequence[int],
        order: int,
        z_order: int,
        denominator_order: int,
        coeffs: np.ndarray,
        denominator_coeffs: np.ndarray,
        world_centre_mm: Sequence[float],
        world_scale_mm: Sequence[float],
        fit_report: FitReport | None = None,
        fit_summary: dict | None = None,
    ) -> None:
        self._set_frame(image_shape, world_centre_mm, world_scale_mm, fit_report, fit_summary)
        if not 1 <= order <= MAX_DEGREE:
            raise ValueError(f"order must be 1..{MAX_DEGREE}, got {order}")
        if not 0 <= z_order <= min(order, MAX_Z_ORDER):
            raise ValueError(f"z_order must be 0..{min(order, MAX_Z_ORDER)}, got {z_order}")
        if not 1 <= denominator_order <= order:
            raise ValueError(f"denominator_order must be 1..{order}, got {denominator_order}")
        self.terms = monomial_terms(order, z_order)
        self.denominator_terms = denominator_terms(denominator_order, z_order)
        coeffs = np.asarray(coeffs, dtype=np.float64)
        den = np.asarray(denominator_coeffs, dtype=np.float64).reshape(-1)
        if coeffs.shape != (len(self.terms), 2) or not np.all(np.isfinite(coeffs)):
            raise ValueError(f"coeffs must be finite, shaped ({len(self.terms)}, 2), got {coeffs.shape}")
        if den.shape != (len(self.denominator_terms),) or not np.all(np.isfinite(den)):
            raise ValueError(
                f"denominator_coeffs must be {len(self.denominator_terms)} finite numbers, got {den.shape}"
            )
        self.order = int(order)
        self.z_order = int(z_order)
        self.denominator_order = int(denominator_order)
        self.coeffs = coeffs
        self.denominator_coeffs = den

    # ----------------------------------------------------------------------------------------- fit
    @classmethod
    def fit(
        cls,
        world_mm: np.ndarray,
        image_px: np.ndarray,
        image_shape: Sequence[int],
        order: int = 3,
        *,
        z_order: int | None = None,
        denominator_order: int | None = None,
    ) -> RationalCamera:
        """Fit to world points (N, 3) mm and their pixels (N, 2): linear start, robust refinement.

        ``z_order`` (the numerators' Z degree) defaults as for the polynomial camera (at most 2: a cubic Z
        numerator measured no better, the denominator carries the depth);
        ``denominator_order`` defaults to 2, or 1 where the points do not determine a quadratic
        denominator without a pole (one plate position of a near-pinhole view: measured). Raises
        :class:`CalibrationError` if the points do not determine the model or its denominator has a pole
        among them.
        """
        world, image = checked_points(world_mm, image_px)
        if not 1 <= order <= MAX_DEGREE:
            raise CalibrationError(
                f"rational camera order = {order} is outside the allowed range 1..{MAX_DEGREE}"
            )
        if denominator_order is not None and not 1 <= denominator_order <= order:
            raise CalibrationError(
                f"rational camera denominator_order = {denominator_order} is outside the allowed range "
                f"1..{order}"
            )
        design = normalised_design(world, order, z_order, model="rational camera")
        if denominator_order is not None:
            return cls._fit(world, image, image_shape, order, design, denominator_order)
        try:
            return cls._fit(world, image, image_shape, order, design, min(DEFAULT_DENOMINATOR_ORDER, order))
        except CalibrationError:
            if order == 1:
                raise
            return cls._fit(world, image, image_shape, order, design, 1)

    @classmethod
    def _fit(
        cls,
        world: np.ndarray,
        image: np.ndarray,
        image_shape: Sequence[int],
        order: int,
        design: NormalisedDesign,
        denominator_order: int,
    ) -> RationalCamera:
        cam = cls(
            image_shape=image_shape,
            order=order,
            z_order=design.z_order,
            denominator_order=denominator_order,
            coeffs=np.zeros((len(design.terms), 2)),
            denominator_coeffs=np.zeros(len(denominator_terms(denominator_order, design.z_order))),
            world_centre_mm=design.centre_mm,
            world_scale_mm=design.scale_mm,
        )
        num = design.matrix
        den = monomial_basis((world - design.centre_mm) / design.scale_mm, cam.denominator_terms)
        _check_rank(np.hstack([np.ones((len(world), 1)), den]), "denominator", cam)
        target = (image - cam.image_centre_px) / cam.image_scale_px
        n, p, q = len(world), num.shape[1], den.shape[1]
        linear = np.zeros((2 * n, 2 * p + q))
        linear[:n, :p], linear[n:, p : 2 * p] = num, num
        linear[:n, 2 * p :], linear[n:, 2 * p :] = -target[:, :1] * den, -target[:, 1:] * den
        _check_rank(linear, "linear (DLT)", cam)
        x = np.linalg.lstsq(linear, target.T.ravel(), rcond=None)[0]

        def model(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            w = 1.0 + den @ x[2 * p :]
            return np.stack([num @ x[:p], num @ x[p : 2 * p]], axis=1) / w[:, None], w

        def residuals(x: np.ndarray, sw: np.ndarray) -> np.ndarray:
            return ((model(x)[0] - target) * sw[:, None]).T.ravel()

        def jacobian(x: np.ndarray, sw: np.ndarray) -> np.ndarray:
            uv, w = model(x)
            jac = np.zeros((2, n, 2 * p + q))
            for axis in range(2):
                jac[axis, :, axis * p : (axis + 1) * p] = num / w[:, None]
                jac[axis, :, 2 * p :] = -den * (uv[:, axis] / w)[:, None]
            return (jac * sw[None, :, None]).reshape(2 * n, -1)

        weights = np.ones(n)
        min_scale = MIN_RESIDUAL_SCALE_PX / cam.image_scale_px
        for _ in range(ROBUST_ROUNDS):
            sw = np.sqrt(weights)
            x = least_squares(residuals, x, jac=jacobian, args=(sw,), method="lm", xtol=1e-14, ftol=1e-14).x
            norms = np.linalg.norm(model(x)[0] - target, axis=1)
            new = bisquare_weights(norms, max(residual_scale(norms, 2), min_scale))
            if np.allclose(new, weights, atol=1e-6):
                break
            weights = new
        cam.coeffs = x[: 2 * p].reshape(2, p).T.copy()
        cam.denominator_coeffs = x[2 * p :].copy()
        lowest = cam.lowest_denominator_between(world)
        if lowest < MIN_DENOMINATOR:
            raise CalibrationError(
                f"the fitted rational camera (order {order}, denominator order {denominator_order}) has its "
                f"denominator fall to {lowest:.3g} (1 at the centre) between the calibration points: a pole "
                f"inside the calibrated region; use a lower denominator order, more plate positions, or the "
                f"polynomial model"
            )
        cam.fit_report = FitReport(residuals_px=image - cam.project(world), weights=weights)
        cam.fit_summary = cam.fit_report.summary()
        return cam

    def lowest_denominator(
        self, lo_mm: Sequence[float], hi_mm: Sequence[float], points_per_axis: int = 9
    ) -> float:
        """The smallest denominator (1 at the calibrated centre) on a grid over the box ``lo_mm..hi_mm``.

        Positive: no pole in the box. Check a reconstruction volume with it: the projector treats
        voxels with a denominator <= 0 as behind the camera.
        """
        axes = [np.linspace(lo, hi, points_per_axis) for lo, hi in zip(lo_mm, hi_mm, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return float(np.min(self._denominator(self.normalised_points(grid))))

    def lowest_denominator_between(self, points_mm: np.ndarray, samples: int = HULL_SAMPLES) -> float:
        """The smallest denominator at ``points_mm`` and on random segments between them (a sample of
        their convex hull, where the calibration holds)."""
        p = np.asarray(points_mm, dtype=np.float64)
        rng = np.random.default_rng(0)
        a, b = rng.integers(0, len(p), (2, samples))
        t = rng.uniform(0.0, 1.0, (samples, 1))
        q = np.vstack([p, p[a] + t * (p[b] - p[a])])
        return float(np.min(self._denominator(self.normalised_points(q))))

    def _denominator(self, points_n: np.ndarray) -> np.ndarray:
        if not self.denominator_terms:
            return np.ones(len(points_n))
        return 1.0 + monomial_basis(points_n, self.denominator_terms) @ self.denominator_coeffs

    # ------------------------------------------------------------------------------- Camera protocol
    def project(self, points_mm: np.ndarray) -> np.ndarray:
        pn = self.normalised_points(points_mm)
        return self.pixels(monomial_basis(pn, self.terms) @ self.coeffs / self._denominator(pn)[:, None])

    def as_rational(self) -> RationalMap:
        """Numerators and denominator over raw-mm monomials (normalisation expanded): exact."""
        cu, cv = raw_mm_coefficients(self.terms, self.coeffs, self.world_centre_mm, self.world_scale_mm)
        (cw,) = raw_mm_coefficients(
            [(0, 0, 0), *self.denominator_terms],
            np.concatenate([[1.0], self.denominator_coeffs]),
            self.world_centre_mm,
            self.world_scale_mm,
        )
        cu = self.image_scale_px * cu + self.image_centre_px[0] * cw
        cv = self.image_scale_px * cv + self.image_centre_px[1] * cw
        return RationalMap(cu, cv, cw)

    # ------------------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        data = {
            "model": MODEL,
            "order": self.order,
            "z_order": self.z_order,
            "denominator_order": self.denominator_order,
            "terms": [list(t) for t in self.terms],
            "coeffs": self.coeffs.tolist(),
            "denominator_terms": [list(t) for t in self.denominator_terms],
            "denominator_coeffs": self.denominator_coeffs.tolist(),
            **self.frame_dict(),
        }
        if self.fit_summary is not None:
            data["fit"] = dict(self.fit_summary)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> RationalCamera:
        if data.get("model") != MODEL:
            raise ValueError(f"not a rational camera: model = {data.get('model')!r}")
        cam = cls(
            image_shape=data["image_shape"],
            order=int(data["order"]),
            z_order=int(data["z_order"]),
            denominator_order=int(data["denominator_order"]),
            coeffs=np.asarray(data["coeffs"], dtype=np.float64),
            denominator_coeffs=np.asarray(data["denominator_coeffs"], dtype=np.float64),
            world_centre_mm=data["world_centre_mm"],
            world_scale_mm=data["world_scale_mm"],
            fit_summary=data.get("fit"),
        )
        for key, expected in (("terms", cam.terms), ("denominator_terms", cam.denominator_terms)):
            stored = [tuple(int(e) for e in t) for t in data.get(key, expected)]
            if stored != expected:
                raise ValueError(f"stored {key} {stored} do not match the orders of the camera")
        return cam

    def __repr__(self) -> str:
        fit = f", rms_px={self.fit_summary['rms_px']:.4f}" if self.fit_summary else ""
        return (
            f"RationalCamera(order={self.order}, z_order={self.z_order}, "
            f"denominator_order={self.denominator_order}, image_shape={self.image_shape}{fit})"
        )


def _check_rank(matrix: np.ndarray, what: str, cam: RationalCamera) -> None:
    """Refuse a rank-deficient design with the count of what the points determine."""
    if matrix.shape[0] < matrix.shape[1]:
        raise CalibrationError(
            f"a rational camera of order {cam.order} (z_order {cam.z_order}, denominator order "
            f"{cam.denominator_order}) has {matrix.shape[1]} unknowns in its {what} system but only "
            f"{matrix.shape[0]} equations: give more points"
        )
    singular = np.linalg.svd(matrix, compute_uv=False)
    rank = int(np.count_nonzero(singular > RANK_TOLERANCE * singular[0]))
    if rank < matrix.shape[1]:
        raise CalibrationError(
            f"the calibration points determine only {rank} of the {matrix.shape[1]} unknowns of the {what} "
            f"system of a rational camera of order {cam.order} (z_order {cam.z_order}, denominator order "
            f"{cam.denominator_order}): the points do not spread over enough distinct X, Y and Z values; "
            f"lower the orders or add plate positions"
        )
