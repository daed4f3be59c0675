"""Image-plane corrections of a camera, and the corrected camera the projector can use.

A :class:`ImageCorrection` is a smooth displacement field of the image plane, a polynomial of total
degree ``order`` (0: a shift, 1: affine, 2: quadratic) in normalised pixel coordinates::

    u' = u + du(s, t),   v' = v + dv(s, t),   s = (u - u_c) / h,  t = (v - v_c) / h

with ``(u_c, v_c)`` the image centre and ``h`` half the larger image side (as
:class:`~reconstruction.cameras.polynomial.PolynomialCamera` normalises pixels). :class:`CorrectedCamera` maps a
world point through its base camera and then through the correction.

For the projector the corrected camera must be a :class:`~reconstruction.cameras.base.RationalMap`. An affine
correction composes exactly (``u' = a u + b v + c`` gives ``cu' = a cu + b cv + c cw``); a quadratic one
does not fit the (4, 4, 4) layout, so the corrected camera is then approximated by a cubic Soloff
polynomial fitted to its own projections on a lattice over ``fit_box_mm`` (the reconstruction volume),
and the largest deviation on that lattice is kept in ``rational_error_px``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from reconstruction.cameras.base import Camera, RationalMap

MAX_CORRECTION_ORDER = 2
RATIONAL_FIT_LATTICE = 9  # points per axis of the lattice the quadratic case is refitted on


def correction_terms(order: int) -> list[tuple[int, int]]:
    """Exponents ``(i, j)`` of ``s^i t^j`` with ``i + j <= order``: (0,0), (1,0), (0,1), (2,0), ..."""
    return [(total - j, j) for total in range(order + 1) for j in range(total + 1)]


def image_normalisation(image_shape: Sequence[int]) -> tuple[np.ndarray, float]:
    """``(centre_px (u_c, v_c), half_size_px)`` used to normalise pixel coordinates."""
    rows, cols = (int(n) for n in image_shape)
    return np.array([(cols - 1) / 2.0, (rows - 1) / 2.0]), max(rows, cols) / 2.0


@dataclass(frozen=True)
class ImageCorrection:
    """A polynomial displacement of the image plane (px), see the module docstring.

    ``coeffs`` is (P, 2): the du and dv coefficients of ``correction_terms(order)``, in px.
    """

    order: int
    coeffs: np.ndarray
    centre_px: tuple[float, float]
    scale_px: float

    def __post_init__(self) -> None:
        if not 0 <= int(self.order) <= MAX_CORRECTION_ORDER:
            raise ValueError(f"correction order must be 0..{MAX_CORRECTION_ORDER}, got {self.order}")
        coeffs = np.asarray(self.coeffs, dtype=np.float64)
        n = len(correction_terms(int(self.order)))
        if coeffs.shape != (n, 2) or not np.all(np.isfinite(coeffs)):
            raise ValueError(f"correction coeffs must be finite, shaped ({n}, 2), got {coeffs.shape}")
        if not self.scale_px > 0:
            raise ValueError(f"scale_px must be positive, got {self.scale_px}")
        object.__setattr__(self, "order", int(self.order))
        object.__setattr__(self, "coeffs", coeffs)
        object.__setattr__(self, "centre_px", tuple(float(c) for c in self.centre_px))
        object.__setattr__(self, "scale_px", float(self.scale_px))

    @classmethod
    def identity(cls, image_shape: Sequence[int], order: int = 1) -> ImageCorrection:
        centre, scale = image_normalisation(image_shape)
        return cls(order, np.zeros((len(correction_terms(order)), 2)), tuple(centre), scale)

    @classmethod
    def shift(cls, image_shape: Sequence[int], du_px: float, dv_px: float) -> ImageCorrection:
        """A uniform shift of the image by ``(du_px, dv_px)``."""
        centre, scale = image_normalisation(image_shape)
        return cls(0, np.array([[du_px, dv_px]]), tuple(centre), scale)

    def basis(self, uv_px: np.ndarray) -> np.ndarray:
        """Design matrix (N, P) of the normalised monomials at pixel positions (N, 2)."""
        st = (np.asarray(uv_px, dtype=np.float64) - np.asarray(self.centre_px)) / self.scale_px
        return np.stack([st[:, 0] ** i * st[:, 1] ** j for i, j in correction_terms(self.order)], axis=1)

    def displacement(self, uv_px: np.ndarray) -> np.ndarray:
        """The displacement ``(du, dv)`` px (N, 2) at pixel positions ``uv_px`` (N, 2)."""
        return self.basis(uv_px) @ self.coeffs

    def apply(self, uv_px: np.ndarray) -> np.ndarray:
        """Corrected pixel positions ``uv + displacement(uv)``."""
        uv = np.asarray(uv_px, dtype=np.float64)
        return uv + self.displacement(uv)

    def invert(self, uv_px: np.ndarray, iterations: int = 8) -> np.ndarray:
        """Positions ``x`` with ``apply(x) = uv_px`` (fixed-point iteration; the field is small and smooth)."""
        uv = np.asarray(uv_px, dtype=np.float64)
        x = uv.copy()
        for _ in range(iterations):
            x = uv - self.displacement(x)
        return x

    @property
    def is_identity(self) -> bool:
        return not np.any(self.coeffs)

    def affine_matrix(self) -> np.ndarray:
        """``A`` (2, 3) with ``[u', v'] = A [u, v, 1]`` (order <= 1 only)."""
        if self.order > 1:
            raise ValueError("a quadratic correction is not affine")
        c = np.zeros((3, 2))
        c[: self.coeffs.shape[0]] = self.coeffs  # rows: 1, s, t
        h = self.scale_px
        uc, vc = self.centre_px
        lin = np.eye(2) + np.stack([c[1], c[2]], axis=1) / h  # d(u', v') / d(u, v)
        offset = c[0] - (np.stack([c[1], c[2]], axis=1) / h) @ np.array([uc, vc])
        return np.hstack([lin, offset[:, None]])

    def to_dict(self) -> dict:
        return {
            "order": self.order,
            "terms": [list(t) for t in correction_terms(self.order)],
            "coeffs_px": self.coeffs.tolist(),
            "centre_px": list(self.centre_px),
            "scale_px": self.scale_px,
        }

    @classmethod
    def from_dict(cls, data: dict) -> ImageCorrection:
        order = int(data["order"])
        stored = [tuple(int(e) for e in t) for t in data.get("terms", correction_terms(order))]
        if stored != correction_terms(order):
            raise ValueError(f"stored correction terms {stored} do not match order {order}")
        return cls(
            order,
            np.asarray(data["coeffs_px"], dtype=np.float64),
            tuple(data["centre_px"]),
            float(data["scale_px"]),
        )


def _lattice(box_mm: np.ndarray, n: int) -> np.ndarray:
    axes = [np.linspace(lo, hi, n) for lo, hi in box_mm]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


@dataclass
class CorrectedCamera:
    """``base`` followed by the image-plane ``correction``; a :class:`~reconstruction.cameras.base.Camera`.

    ``fit_box_mm`` ((3, 2): x, y, z bounds) is the region over which a quadratic correction is turned
    into the projector's rational form (see the module docstring); ``record`` is free JSON-ready data
    kept with the camera (the self-calibration's history of this view).
    """

    base: Camera
    correction: ImageCorrection
    fit_box_mm: np.ndarray | None = None
    record: dict = field(default_factory=dict)
    rational_error_px: float = 0.0

    def __post_init__(self) -> None:
        if self.fit_box_mm is not None:
            self.fit_box_mm = np.asarray(self.fit_box_mm, dtype=np.float64).reshape(3, 2)
        if self.correction.order > 1 and self.fit_box_mm is None:
            raise ValueError("a quadratic correction needs fit_box_mm (the volume its rational form covers)")
        self._rational: RationalMap | None = None

    @property
    def image_shape(self) -> tuple[int, int]:
        return self.base.image_shape

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        return self.correction.apply(self.base.project(points_mm))

    def as_rational(self) -> RationalMap:
        if self._rational is None:
            self._rational = self._compose() if self.correction.order <= 1 else self._refit()
        return self._rational

    def _compose(self) -> RationalMap:
        r = self.base.as_rational()
        a = self.correction.affine_matrix()
        cu = a[0, 0] * r.cu + a[0, 1] * r.cv + a[0, 2] * r.cw
        cv = a[1, 0] * r.cu + a[1, 1] * r.cv + a[1, 2] * r.cw
        return RationalMap(cu, cv, r.cw.copy())

    def _refit(self) -> RationalMap:
        from reconstruction.cameras.polynomial import PolynomialCamera

        box = self.fit_box_mm
        pad = 0.1 * (box[:, 1] - box[:, 0])[:, None] * np.array([-1.0, 1.0])
        points = _lattice(box + pad, RATIONAL_FIT_LATTICE)
        uv = self.project(points)
        poly = PolynomialCamera.fit(points, uv, self.image_shape, order=3, z_order=2)
        check = _lattice(box, RATIONAL_FIT_LATTICE - 1)  # off the fitted nodes
        rational = poly.as_rational()
        self.rational_error_px = float(
            np.max(np.linalg.norm(rational.evaluate(check) - self.project(check), axis=1))
        )
        return rational

    def to_dict(self) -> dict:
        data = {
            "model": "corrected",
            "base": self.base.to_dict(),
            "correction": self.correction.to_dict(),
            "image_shape": list(self.image_shape),
        }
        if self.fit_box_mm is not None:
            data["fit_box_mm"] = self.fit_box_mm.tolist()
        if self.record:
            data["record"] = self.record
        return data

    @classmethod
    def from_dict(cls, data: dict) -> CorrectedCamera:
        from reconstruction.cameras.io import camera_from_dict

        if data.get("model") != "corrected":
            raise ValueError(f"not a corrected camera: model = {data.get('model')!r}")
        base = camera_from_dict(data["base"], "corrected camera base")
        box = data.get("fit_box_mm")
        return cls(
            base,
            ImageCorrection.from_dict(data["correction"]),
            None if box is None else np.asarray(box, dtype=np.float64),
            dict(data.get("record", {})),
        )

    def __repr__(self) -> str:
        return f"CorrectedCamera(base={self.base!r}, correction order {self.correction.order})"
