"""Matrix-free forward and back projection of a voxel grid through a list of cameras.

The model: view ``v`` records ``p_i = sum_j w_ij E_j`` for every pixel ``i``, where ``E_j`` is the
emission of voxel ``j``. The weights are never stored; the kernels in
:mod:`reconstruction.projectors.kernels` recompute them voxel by voxel from ``camera.as_rational()``, so
any camera model works and memory stays O(volume + images).

Footprint rule (the distance-driven projector of De Man and Basu, 2004, and ASTRA's strip kernel are
the references): a pixel records the line integral of the emission averaged over the pixel, in units
of the voxel size ``h``, so a voxel's weights in a view sum to its *projected area* ``a_j`` in px^2,
not to one, and a voxel nearer the camera deposits more light. Each voxel gets its own footprint from
the camera's Jacobian ``J = d(u, v)/d(x, y, z)`` at the voxel (:mod:`reconstruction.projectors.footprint_kernels`):

- a separable box of ``2 hu = h |grad u|`` by ``2 hv = h |grad v|`` pixels centred on the projected
  voxel centre: the box with the second moments of the voxel's true shadow (a cube seen obliquely
  casts the convolution of boxes ``h |du/dx|``, ``h |du/dy|``, ``h |du/dz|``); face-on it is the shadow;
- ``w_ij = A ov_u ov_v``, ``ov`` the length of the box inside pixel ``i`` along u and v, and
  ``A = a_j / (4 hu hv)`` with ``a_j = h^2 |grad u x grad v|``: the area magnification across the
  ray, so that ``sum_i w_ij = a_j`` exactly (the volume integral of a line-integral image). Since
  ``|grad u x grad v| <= |grad u| |grad v|``, ``A <= 1`` and every ``w_ij <= 1``;
- the same rule in both regimes: voxels smaller than a pixel (the experiment, 0.875 px) touch 2 x 2
  pixels, larger ones (the thesis's phantom set-up, 1.5 px) 3 x 3 or more; a uniform slab seen face-on
  projects to a uniform image at every depth, since adjacent boxes tile the image exactly.

Pixels outside an image, and voxels behind a camera, carry no weight. Forward and back projection use
the same weights in the same order: exact adjoints.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse

from reconstruction.cameras.base import Camera, RationalMap
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.projectors import kernels as K

log = logging.getLogger(__name__)


class Projector:
    """Forward/back projector for ``cameras`` looking at ``grid``.

    ``mask`` is an optional sequence (one per camera) of boolean images, True where a pixel counts;
    masked pixels contribute nothing to the reconstruction's updates.
    """

    def __init__(self, cameras: Sequence[Camera], grid: Grid, mask: Sequence[np.ndarray] | None = None):
        if not isinstance(grid, Grid):
            raise ReconstructionError(f"grid must be a reconstruction.Grid, got {type(grid).__name__}")
        cameras = list(cameras)
        if not cameras:
            raise ReconstructionError("cameras is empty: at least one camera is needed")
        self.grid = grid
        self.cameras = cameras
        coeffs = []
        for k, cam in enumerate(cameras):
            try:
                rational = cam.as_rational()
            except AttributeError:
                raise ReconstructionError(
                    f"camera {k} ({type(cam).__name__}) has no as_rational(): not a reconstruction camera"
                ) from None
            coeffs.append(np.stack([rational.cu, rational.cv, rational.cw]))
        self._coeffs = np.ascontiguousarray(np.stack(coeffs), dtype=np.float64)
        self.shapes = np.array([cam.image_shape for cam in cameras], dtype=np.int64)
        self.image_stack_shape = (len(cameras), int(self.shapes[:, 0].max()), int(self.shapes[:, 1].max()))
        h = grid.spacing_mm
        self._geom = np.array([*(o + 0.5 * h for o in grid.origin_mm), h], dtype=np.float64)
        facts = [_camera_facts(cam, grid) for cam in cameras]
        for k, (cam, f) in enumerate(zip(cameras, facts, strict=True)):
            _check_sees_volume(k, cam, grid, f)
            _check_footprint_size(k, grid, f)
        self.half_widths_px = np.array([f.half_widths_px for f in facts])
        """Half widths (u, v) of each view's footprint at the grid centre, px (information only)."""
        self.valid = self._valid_pixels(mask)

    @property
    def n_views(self) -> int:
        return len(self.cameras)

    def _valid_pixels(self, mask: Sequence[np.ndarray] | None) -> np.ndarray:
        valid = np.zeros(self.image_stack_shape, dtype=np.uint8)
        if mask is not None and len(mask) != self.n_views:
            raise ReconstructionError(f"mask has {len(mask)} images for {self.n_views} cameras")
        for k, (rows, cols) in enumerate(self.shapes):
            if mask is None:
                valid[k, :rows, :cols] = 1
                continue
            m = np.asarray(mask[k])
            if m.shape != (rows, cols):
                raise ReconstructionError(f"mask {k} has shape {m.shape}; camera {k} records {(rows, cols)}")
            valid[k, :rows, :cols] = m.astype(bool)
        return valid

    def stack(self, images: Sequence[np.ndarray], name: str = "images") -> np.ndarray:
        """``images`` (one per camera) as a float32 (views, rows, cols) stack, checked."""
        if len(images) != self.n_views:
            raise ReconstructionError(f"{name}: got {len(images)} images for {self.n_views} cameras")
        out = np.zeros(self.image_stack_shape, dtype=np.float32)
        for k, (rows, cols) in enumerate(self.shapes):
            img = np.asarray(images[k])
            if img.shape != (rows, cols):
                raise ReconstructionError(
                    f"{name}[{k}] has shape {img.shape}; camera {k} records (rows, cols) = {(rows, cols)}"
                )
            if not np.all(np.isfinite(img)):
                raise ReconstructionError(f"{name}[{k}] contains NaN or infinite pixels")
            out[k, :rows, :cols] = img
        return out

    def unstack(self, stack: np.ndarray) -> list[np.ndarray]:
        """The per-camera images of a (views, rows, cols) stack."""
        return [stack[k, :rows, :cols] for k, (rows, cols) in enumerate(self.shapes)]

    def _views(self, views: Sequence[int] | None) -> np.ndarray:
        return np.arange(self.n_views) if views is None else np.asarray(views, dtype=np.int64).reshape(-1)

    def forward_stack(self, volume: np.ndarray, views: Sequence[int] | None = None) -> np.ndarray:
        """Projections (len(views), rows, cols) float32 of ``volume`` in ``views`` (default all)."""
        idx = self._views(views)
        vol = self.grid.check_volume(volume)
        with threads_for(vol.size * len(idx)) as n_threads:
            acc = np.zeros((n_threads, len(idx), *self.image_stack_shape[1:]), dtype=np.float64)
            K.forward(vol, self._coeffs[idx], self._geom, self.shapes[idx], acc)
        return acc.sum(axis=0).astype(np.float32)

    def gather(
        self,
        volume: np.ndarray,
        stack: np.ndarray,
        mode: int,
        mu: float = 1.0,
        views: Sequence[int] | None = None,
        valid: np.ndarray | None = None,
        out: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """Run the gather kernel (``projector_kernels`` modes) on ``stack`` (len(views), rows, cols).

        ``valid`` (same shape, default the projector's mask) marks the pixels of the normalising sums.
        Updates ``volume`` in place for the MART/SMART/ADDITIVE modes; returns ``out`` for BACK/MFG.
        """
        idx = self._views(views)
        if out is None and mode in (K.BACK, K.MFG):
            out = self.grid.zeros()
        valid = self.valid[idx] if valid is None else np.ascontiguousarray(valid, dtype=np.uint8)
        kernel = K.gather_view if len(idx) == 1 and mode in (K.BACK, K.MART, K.ADDITIVE) else K.gather
        with threads_for(volume.size * len(idx)):
            kernel(
                volume,
                self._coeffs[idx],
                self._geom,
                self.shapes[idx],
                np.ascontiguousarray(stack, dtype=np.float32),
                valid,
                mode,
                float(mu),
                out if out is not None else volume,
            )
        return out

    def mart_step(
        self, volume: np.ndarray, correction: np.ndarray, mu: float, view_in: int, view_out: int | None
    ) -> np.ndarray | None:
        """Block-MART update of ``volume`` (in place) from view ``view_in``'s ``correction`` = ln(I/p).

        Fused with the forward projection of ``view_out``: returns that view's projection (rows, cols)
        float32 of the updated volume, or None when ``view_out`` is None.
        """
        rows, cols = self.image_stack_shape[1:]
        with threads_for(volume.size) as n_threads:
            acc = np.zeros((n_threads if view_out is not None else 1, rows, cols), dtype=np.float64)
            K.mart_step(
                volume,
                self._coeffs,
                self._geom,
                self.shapes,
                np.ascontiguousarray(correction, dtype=np.float32).reshape(rows, cols),
                float(mu),
                int(view_in),
                -1 if view_out is None else int(view_out),
                acc,
            )
        return None if view_out is None else acc.sum(axis=0).astype(np.float32)

    def matrix(self, view: int, fractions: bool = False) -> scipy.sparse.csr_matrix:
        """The explicit weights ``A_v`` of one view as CSR (pixels ``r * cols + c`` x voxels, C order).

        The same operator as the matrix-free kernels; meant for references and baselines on small grids.
        With ``fractions`` the weights are divided by each voxel's projected area ``a_j`` (they sum to 1
        over a footprint inside the image: the weights of MART's updates).
        """
        idx = self._views([view])
        args = (np.asarray(self.grid.shape, dtype=np.int64), self._coeffs[idx], self._geom, self.shapes[idx])
        indptr = np.zeros(self.grid.size + 1, dtype=np.int64)
        K.weights(*args, fractions, True, indptr, np.empty(0, np.int32), np.empty(0, np.float32))
        np.cumsum(indptr, out=indptr)
        pixel = np.empty(indptr[-1], dtype=np.int32)
        weight = np.empty(indptr[-1], dtype=np.float32)
        K.weights(*args, fractions, False, indptr, pixel, weight)
        rows, cols = self.shapes[view]
        csc = scipy.sparse.csc_matrix((weight, pixel, indptr), shape=(int(rows * cols), self.grid.size))
        return csc.tocsr()

    def forward(self, volume: np.ndarray) -> list[np.ndarray]:
        """The image (rows, cols) float32 that every camera records of ``volume``: ``p = A E``."""
        return self.unstack(self.forward_stack(volume))

    def back(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Back projection ``A^T I`` (float32 volume) of one image per camera; masked pixels count 0."""
        stack = self.stack(images) * self.valid
        return self.gather(self.grid.zeros(), stack, K.BACK)


SERIAL_BELOW_VOXEL_VIEWS = 250_000
"""Kernels on fewer voxel-views than this run on one thread. Measured (benchmarks/
bench_projector_kernels.py part (c), forward projection, 13 views, 2-core machine): at load average 6.5,
one thread 6x faster at 7 k voxel-views, 1.8x at 53 k, even near 180 k, two threads 1.5x faster at 430 k;
with the closed-form kernels at load average 11, one thread 1.6x faster at 180 k, even at 430 k, two
threads 1.2x faster from 1.4 M; at load average 1.8, even at 180 k, two threads 1.45x faster at 430 k."""


@contextmanager
def threads_for(voxel_views: int) -> Iterator[int]:
    """Run the enclosed kernels on one thread if the work is small, else on all of numba's threads."""
    previous = numba.get_num_threads()
    n = 1 if voxel_views < SERIAL_BELOW_VOXEL_VIEWS else previous
    numba.set_num_threads(n)
    try:
        yield n
    finally:
        numba.set_num_threads(previous)


def _centre(grid: Grid) -> np.ndarray:
    return np.asarray(grid.origin_mm) + 0.5 * np.asarray(grid.shape) * grid.spacing_mm


def footprint(camera: Camera, grid: Grid, points_mm: Sequence[Sequence[float]]) -> np.ndarray:
    """``(hu, hv, A, a)`` (N, 4) of a voxel of ``grid`` centred at each point: half widths (px),
    amplitude and projected area (px^2) of its footprint, from the Jacobian by central differences.
    """
    return _footprint_of(camera.as_rational(), grid, points_mm)


def _footprint_of(rational: RationalMap, grid: Grid, points_mm: Sequence[Sequence[float]]) -> np.ndarray:
    """:func:`footprint` of a camera's rational map."""
    h = grid.spacing_mm
    pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 3)
    steps = 1e-3 * h * np.eye(3)
    jac = np.stack([(rational.evaluate(pts + d) - rational.evaluate(pts - d)) / 2e-3 for d in steps], axis=2)
    grad_u, grad_v = jac[:, 0], jac[:, 1]  # (N, 3): px per voxel step along x, y, z
    wu = np.linalg.norm(grad_u, axis=1)
    wv = np.linalg.norm(grad_v, axis=1)
    area = np.linalg.norm(np.cross(grad_u, grad_v), axis=1)
    return np.stack([0.5 * wu, 0.5 * wv, area / (wu * wv), area], axis=1)


@dataclass(frozen=True)
class _CameraFacts:
    """What :class:`Projector` checks of one camera on one grid (see :func:`_camera_facts`)."""

    sees_volume: bool  # some lattice point of the grid projects into the image, in front of the camera
    behind: int  # lattice points with the denominator <= 0
    lattice: int
    centre_width_px: float  # the footprint's width at the grid's centre
    centre_too_wide: bool
    corners_too_wide: int
    half_widths_px: np.ndarray  # (u, v) at the grid's centre


FACTS_CACHE_SIZE = 256
_facts_cache: OrderedDict[tuple, _CameraFacts] = OrderedDict()
_facts_lock = threading.Lock()


def _camera_facts(camera: Camera, grid: Grid) -> _CameraFacts:
    """The checks of one camera on ``grid``, kept (least recently used, by the camera's rational
    coefficients, image shape and the grid) for the next projector of the same camera: self-calibration
    and leave-one-out reconstructions build many projectors of the same cameras."""
    rational = camera.as_rational()
    shape = tuple(int(n) for n in camera.image_shape)
    key = (rational.cu.tobytes(), rational.cv.tobytes(), rational.cw.tobytes(), shape, grid)
    with _facts_lock:
        found = _facts_cache.get(key)
        if found is not None:
            _facts_cache.move_to_end(key)
            return found
    sees, behind, lattice = _sees_volume(rational, shape, grid)
    width, too_wide = _footprint_widths(rational, grid)
    facts = _CameraFacts(
        sees_volume=sees,
        behind=behind,
        lattice=lattice,
        centre_width_px=float(width[0]),
        centre_too_wide=bool(too_wide[0]),
        corners_too_wide=int(too_wide.sum()),
        half_widths_px=_footprint_of(rational, grid, [_centre(grid)])[0, :2],
    )
    with _facts_lock:
        _facts_cache[key] = facts
        if len(_facts_cache) > FACTS_CACHE_SIZE:
            _facts_cache.popitem(last=False)
    return facts


def _footprint_widths(rational: RationalMap, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """Footprint widths (px) at the grid's centre and corners, and which exceed the kernels' buffers
    (points behind the camera excluded)."""
    points = np.vstack([_centre(grid), grid.corners_mm()])
    with np.errstate(divide="ignore", invalid="ignore"):
        width = 2 * _footprint_of(rational, grid, points)[:, :2].max(axis=1)
    powers = [np.stack([points[:, k] ** e for e in range(4)], axis=1) for k in range(3)]
    too_wide = (np.einsum("na,nb,nc,abc->n", *powers, rational.cw) > 0) & ~(width <= K.MAX_TAPS - 2)
    return width, too_wide


def _sees_volume(rational: RationalMap, image_shape: tuple[int, ...], grid: Grid, n: int = 9):
    """(some point of an n^3 lattice of the grid projects into the image, points behind the camera, n^3)."""
    axes = [
        np.linspace(grid.origin_mm[k], grid.origin_mm[k] + grid.shape[k] * grid.spacing_mm, n)
        for k in range(3)
    ]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    powers = [np.stack([pts[:, k] ** e for e in range(4)], axis=1) for k in range(3)]
    w = np.einsum("na,nb,nc,abc->n", *powers, rational.cw)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = rational.evaluate(pts)
    rows, cols = image_shape
    u, v = uv[:, 0], uv[:, 1]
    inside = (w > 0) & (u > -0.5) & (u < cols - 0.5) & (v > -0.5) & (v < rows - 0.5)
    return bool(inside.any()), int(np.count_nonzero(w <= 0)), int(w.size)


def _check_footprint_size(index: int, grid: Grid, facts: _CameraFacts) -> None:
    """Refuse a camera in which the voxel at the grid's centre projects wider than the kernels' tap
    buffers, and warn if one at a corner does (its footprint is cut at that width); points behind the
    camera are left to :func:`_check_sees_volume`."""
    if facts.centre_too_wide:
        raise ReconstructionError(
            f"camera {index}: a voxel projects {facts.centre_width_px:.1f} px wide; at most {K.MAX_TAPS - 2} px are "
            "supported: use more voxels per mm"
        )
    if facts.corners_too_wide:
        log.warning(
            "camera %d: voxels at %d corners of the grid project wider than %d px; their "
            "footprints are cut at that width",
            index,
            facts.corners_too_wide,
            K.MAX_TAPS - 2,
        )


def _check_sees_volume(index: int, camera: Camera, grid: Grid, facts: _CameraFacts) -> None:
    """Refuse a camera whose image holds no part of the grid (checked on an n^3 lattice)."""
    if not facts.sees_volume:
        rows, cols = camera.image_shape
        raise ReconstructionError(
            f"camera {index} sees none of the volume x={grid.x_mm}, y={grid.y_mm}, z={grid.z_mm} mm: "
            f"no part of the grid projects into its {cols}x{rows} px image"
        )
    if facts.behind:
        log.warning(
            "camera %d (%s): its denominator is <= 0 at %d of %d lattice points of the volume x=%s, y=%s, "
            "z=%s mm; those voxels count as behind the camera and are not seen (a rational camera's pole "
            "inside the grid, or the camera inside the volume): shrink the grid or recalibrate",
            index,
            type(camera).__name__,
            facts.behind,
            facts.lattice,
            grid.x_mm,
            grid.y_mm,
            grid.z_mm,
        )
