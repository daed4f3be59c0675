"""The Soloff polynomial camera: image coordinates as polynomials of the world coordinates.

Soloff, Adrian & Liu (1997) map a world point ``(X, Y, Z)`` (mm) to a pixel ``(u, v)`` by two
polynomials. Ours have every monomial ``X^a Y^b Z^c`` with total degree ``a + b + c <= order`` (3: cubic
in X and Y) and ``c <= z_order``. A calibration plate only fixes the dependence on Z at the Z levels it
occupies, so ``z_order`` is at most *levels - 1*: a dual-plane plate (two levels) gives a model linear
in Z; a quadratic Z term needs three levels (the plate at two or more positions of a traverse; the
default stops there, Soloff's model) and a cubic one, when asked for, four. A fit that would be
rank-deficient is refused (:class:`~reconstruction.cameras.errors.CalibrationError`) with the cause.

Coordinates are normalised internally (world points by the centre and half-range of the fitted data,
pixels by the image centre and half-size) so that the least-squares problem is well conditioned;
:meth:`PolynomialCamera.as_rational` expands the normalisation back into coefficients of raw mm.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reconstruction.cameras.base import MAX_DEGREE, RationalMap
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.fit_report import FitReport
from reconstruction.cameras.normalised_frame import NormalisedFrame
from reconstruction.robust import irls_lstsq

Z_LEVEL_TOLERANCE_MM = 1e-3
MAX_ORDER = 5  # orders above MAX_DEGREE (3) serve calibration diagnostics only: no RationalMap
MAX_Z_ORDER = 3  # a cubic Z term needs >= 4 plate levels (a traverse of the plate, or two orientations)
DEFAULT_MAX_Z_ORDER = 2  # Soloff's; a cubic Z term is opt-in (better in some views, worse in others)
RANK_TOLERANCE = 1e-9
MIN_RESIDUAL_SCALE_PX = 0.02  # below this a residual is measurement precision, never an outlier


def monomial_terms(order: int, z_order: int) -> list[tuple[int, int, int]]:
    """Exponents ``(a, b, c)`` with ``a + b + c <= order`` and ``c <= z_order``, in a fixed order."""
    return [
        (a, b, c)
        for c in range(z_order + 1)
        for total in range(order - c + 1)
        for b in range(total + 1)
        for a in (total - b,)
    ]


def distinct_levels(values: np.ndarray, tolerance: float = Z_LEVEL_TOLERANCE_MM) -> np.ndarray:
    """Sorted distinct values of ``values`` (values closer than ``tolerance`` count as one level)."""
    s = np.sort(np.asarray(values, dtype=np.float64))
    if s.size == 0:
        return s
    starts = np.concatenate([[True], np.diff(s) > tolerance])
    return s[starts]


def monomial_basis(points_n: np.ndarray, terms: Sequence[tuple[int, int, int]]) -> np.ndarray:
    """Design matrix (N, P) of normalised points."""
    max_exp = max(max(t) for t in terms)
    powers = np.ones((3, max_exp + 1, points_n.shape[0]))
    for e in range(1, max_exp + 1):
        powers[:, e] = powers[:, e - 1] * points_n.T
    return np.stack([powers[0, a] * powers[1, b] * powers[2, c] for a, b, c in terms], axis=1)


def raw_mm_coefficients(
    terms: Sequence[tuple[int, int, int]],
    coeffs: np.ndarray,
    centre_mm: np.ndarray,
    scale_mm: np.ndarray,
) -> list[np.ndarray]:
    """A polynomial over normalised coordinates ``(p - centre) / scale`` as (4, 4, 4) coefficient arrays
    over raw-mm monomials ``x^a y^b z^c``, one per column of ``coeffs`` (P, K) (binomial expansion).

    The exponents of ``terms`` must be at most :data:`~reconstruction.cameras.base.MAX_DEGREE` on every axis.
    """
    size = MAX_DEGREE + 1
    axis_powers = []
    for k in range(3):  # ((x - c) / s)^e as polynomials in raw x, zero-padded to degree 3
        base = np.array([-centre_mm[k], 1.0]) / scale_mm[k]
        rows = np.zeros((size, size))
        for e in range(size):
            poly = np.polynomial.polynomial.polypow(base, e)
            rows[e, : poly.size] = poly
        axis_powers.append(rows)
    coeffs = np.asarray(coeffs, dtype=np.float64).reshape(len(terms), -1)
    out = [np.zeros((size,) * 3) for _ in range(coeffs.shape[1])]
    for (a, b, c), row in zip(terms, coeffs, strict=True):
        block = np.einsum("i,j,k->ijk", axis_powers[0][a], axis_powers[1][b], axis_powers[2][c])
        for arr, coef in zip(out, row, strict=True):
            arr += coef * block
    return out


def checked_points(world_mm: np.ndarray, image_px: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Calibration points as float arrays (N, 3) mm and (N, 2) px; ``ValueError`` if misshaped or infinite."""
    world = np.asarray(world_mm, dtype=np.float64)
    image = np.asarray(image_px, dtype=np.float64)
    if world.ndim != 2 or world.shape[1] != 3 or image.shape != (world.shape[0], 2):
        raise ValueError(f"world_mm must be (N, 3) and image_px (N, 2), got {world.shape}, {image.shape}")
    if not (np.all(np.isfinite(world)) and np.all(np.isfinite(image))):
        raise ValueError("world_mm and image_px must be finite")
    return world, image


@dataclass(frozen=True)
class NormalisedDesign:
    """The monomials a fit uses and their design matrix over the normalised points."""

    z_order: int
    terms: list[tuple[int, int, int]]
    centre_mm: np.ndarray
    scale_mm: np.ndarray
    matrix: np.ndarray  # (N, len(terms))


def normalised_design(
    world: np.ndarray, order: int, z_order: int | None, *, model: str = "polynomial camera"
) -> NormalisedDesign:
    """Choose and check the terms of a polynomial of ``order`` in the points ``world`` (N, 3) mm.

    ``z_order=None`` picks the largest Z degree up to ``min(order - 1, levels - 1, DEFAULT_MAX_Z_ORDER)``
    (at least 1) that the points determine (*levels*: distinct Z values); an explicit ``z_order`` (up
    to 3) is checked against the number of levels. Raises :class:`CalibrationError` (naming ``model``)
    if the design would be rank-deficient.
    """
    if not 1 <= order <= MAX_ORDER:
        raise CalibrationError(f"{model} order = {order} is outside the allowed range 1..{MAX_ORDER}")
    levels = distinct_levels(world[:, 2])
    if z_order is None:
        # the largest Z degree the data determine: at most levels - 1, and less when the plate is
        # tilted (its planes are not Z = const, so many Z values but few independent ones)
        candidates = range(min(max(order - 1, 1), len(levels) - 1, DEFAULT_MAX_Z_ORDER), -1, -1)
    elif z_order > len(levels) - 1:
        shown = ", ".join(f"{z:g}" for z in levels[:6]) + (", ..." if len(levels) > 6 else "")
        raise CalibrationError(
            f"z_order = {z_order} needs at least {z_order + 1} distinct Z levels of calibration points, "
            f"the data have {len(levels)} (Z = {shown} mm): a Z^{z_order} term would be "
            f"rank-deficient; place the plate at more Z positions or use z_order <= {len(levels) - 1}"
        )
    elif not 0 <= z_order <= min(order, MAX_Z_ORDER):
        allowed = min(order, MAX_Z_ORDER)
        raise CalibrationError(f"z_order = {z_order} is outside the allowed range 0..{allowed}")
    else:
        candidates = [z_order]
    centre = 0.5 * (world.min(axis=0) + world.max(axis=0))
    scale = 0.5 * (world.max(axis=0) - world.min(axis=0))
    scale[scale <= 0] = 1.0
    for z_order in candidates:
        terms = monomial_terms(order, z_order)
        if world.shape[0] < len(terms):
            raise CalibrationError(
                f"a {model} of order {order} (z_order {z_order}) has {len(terms)} coefficients "
                f"per image axis but only {world.shape[0]} points were given"
            )
        design = monomial_basis((world - centre) / scale, terms)
        singular = np.linalg.svd(design, compute_uv=False)
        rank = int(np.count_nonzero(singular > RANK_TOLERANCE * singular[0]))
        if rank == len(terms):
            return NormalisedDesign(z_order, terms, centre, scale, design)
    raise CalibrationError(
        f"the calibration points determine only {rank} of the {len(terms)} coefficients of a "
        f"{model} of order {order} (z_order {z_order}): the points do not spread over "
        f"enough distinct X, Y (and Z) values for this model; lower the order or add points"
    )


class PolynomialCamera(NormalisedFrame):
    """A world -> image polynomial camera (Soloff et al. 1997).

    Usually made by :meth:`fit`. ``coeffs`` is (P, 2): the u and v coefficients of ``terms`` over the
    normalised world coordinates ``(p - world_centre_mm) / world_scale_mm``, giving normalised pixel
    coordinates ``(uv - image_centre_px) / image_scale_px``.
    """

    def __init__(
        self,
        *,
        image_shape: Sequence[int],
        order: int,
        z_order: int,
        coeffs: np.ndarray,
        world_centre_mm: Sequence[float],
        world_scale_mm: Sequence[float],
        fit_report: FitReport | None = None,
        fit_summary: dict | None = None,
    ) -> None:
        self._set_frame(image_shape, world_centre_mm, world_scale_mm, fit_report, fit_summary)
        if not 1 <= order <= MAX_ORDER:
            raise ValueError(f"order must be 1..{MAX_ORDER}, got {order}")
        if not 0 <= z_order <= min(order, MAX_Z_ORDER):
            raise ValueError(f"z_order must be 0..{min(order, MAX_Z_ORDER)}, got {z_order}")
        self.terms = monomial_terms(order, z_order)
        coeffs = np.asarray(coeffs, dtype=np.float64)
        if coeffs.shape != (len(self.terms), 2) or not np.all(np.isfinite(coeffs)):
            raise ValueError(f"coeffs must be finite, shaped ({len(self.terms)}, 2), got {coeffs.shape}")
        self.order = int(order)
        self.z_order = int(z_order)
        self.coeffs = coeffs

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
    ) -> PolynomialCamera:
        """Fit the model to world points (N, 3) mm and their pixel positions (N, 2) by robust least squares.

        ``z_order`` defaults to the largest degree up to ``min(order - 1, levels - 1, 2)`` (*levels*: the
        number of distinct Z values in ``world_mm``) that the points determine (a tilted plate has many Z
        values but its two planes still determine only a linear Z dependence). ``z_order=3`` (a full
        cubic) needs four levels and is only used when asked for. Outliers are
        down-weighted (Tukey bisquare IRLS, as MATLAB's ``robustfit`` that the thesis used); the
        residuals are in ``camera.fit_report``. Raises :class:`CalibrationError` if the fit would be
        rank-deficient.
        """
        world, image = checked_points(world_mm, image_px)
        design = normalised_design(world, order, z_order)
        z_order, terms, centre, scale = design.z_order, design.terms, design.centre_mm, design.scale_mm
        cam = cls(
            image_shape=image_shape,
            order=order,
            z_order=z_order,
            coeffs=np.zeros((len(terms), 2)),
            world_centre_mm=centre,
            world_scale_mm=scale,
        )
        targets = (image - cam.image_centre_px) / cam.image_scale_px
        min_scale = MIN_RESIDUAL_SCALE_PX / cam.image_scale_px
        coeffs, weights = irls_lstsq(design.matrix, targets, min_scale=min_scale)
        cam.coeffs = coeffs
        cam.fit_report = FitReport(residuals_px=image - cam.project(world), weights=weights)
        cam.fit_summary = cam.fit_report.summary()
        return cam

    # ------------------------------------------------------------------------------- Camera protocol
    def project(self, points_mm: np.ndarray) -> np.ndarray:
        return self.pixels(monomial_basis(self.normalised_points(points_mm), self.terms) @ self.coeffs)

    def as_rational(self) -> RationalMap:
        """Coefficients over raw-mm monomials (normalisation expanded); ``cw = 1``.

        Only models of order <= 3 fit the projector's (4, 4, 4) layout; higher orders (for calibration
        diagnostics) raise ``ValueError``.
        """
        if self.order > MAX_DEGREE:
            raise ValueError(
                f"a polynomial camera of order {self.order} has no RationalMap (the projector takes order <= "
                f"{MAX_DEGREE}); refit with order={MAX_DEGREE}"
            )
        cu, cv = raw_mm_coefficients(self.terms, self.coeffs, self.world_centre_mm, self.world_scale_mm)
        cu *= self.image_scale_px
        cv *= self.image_scale_px
        cu[0, 0, 0] += self.image_centre_px[0]
        cv[0, 0, 0] += self.image_centre_px[1]
        cw = np.zeros((MAX_DEGREE + 1,) * 3)
        cw[0, 0, 0] = 1.0
        return RationalMap(cu, cv, cw)

    # ------------------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict:
        data = {
            "model": "polynomial",
            "order": self.order,
            "z_order": self.z_order,
            "terms": [list(t) for t in self.terms],
            "coeffs": self.coeffs.tolist(),
            **self.frame_dict(),
        }
        if self.fit_summary is not None:
            data["fit"] = dict(self.fit_summary)
        return data

    @classmethod
    def from_dict(cls, data: dict) -> PolynomialCamera:
        if data.get("model") != "polynomial":
            raise ValueError(f"not a polynomial camera: model = {data.get('model')!r}")
        cam = cls(
            image_shape=data["image_shape"],
            order=int(data["order"]),
            z_order=int(data["z_order"]),
            coeffs=np.asarray(data["coeffs"], dtype=np.float64),
            world_centre_mm=data["world_centre_mm"],
            world_scale_mm=data["world_scale_mm"],
            fit_summary=data.get("fit"),
        )
        stored = [tuple(int(e) for e in t) for t in data.get("terms", cam.terms)]
        if stored != cam.terms:
            raise ValueError(f"stored terms {stored} do not match order {cam.order}, z_order {cam.z_order}")
        return cam

    def __repr__(self) -> str:
        fit = f", rms_px={self.fit_summary['rms_px']:.4f}" if self.fit_summary else ""
        shape = self.image_shape
        return f"PolynomialCamera(order={self.order}, z_order={self.z_order}, image_shape={shape}{fit})"
