"""Matrix-free forward and back projection of a voxel grid through a list of cameras.

The model: view ``v`` records ``p_i = sum_j w_ij E_j`` for every pixel ``i``, where ``E_j`` is the
emission of voxel ``j``. The weights are never stored; the kernels in
:mod:`reconstruction.projector_kernels` recompute them voxel by voxel from ``camera.as_rational()``, so
any camera model works and memory stays O(volume + images).

Footprint rule (no holes, no aliasing): voxel ``j``'s centre projects to ``(u, v)``. Its footprint is a
separable box ``W_u`` x ``W_v`` pixels centred there, with
``W_u = max(1, h * sqrt((du/dx)^2 + (du/dy)^2 + (du/dz)^2))`` (likewise ``W_v``), ``h`` the voxel size;
``w_ij`` is the fraction of the box inside pixel ``i`` (the pixel integrates the voxel's shadow).

- ``h |grad u|`` is the width of the box with the same second moment as the voxel's true shadow (a
  cube seen obliquely casts a trapezoid, the convolution of boxes ``h |du/dx|``, ``h |du/dy|``,
  ``h |du/dz|``); at theta = 0 it is the shadow itself.
- ``W = 1`` (voxels smaller than a pixel: the experiment, 0.875 px) gives exactly bilinear weights.
- When a voxel projects larger than a pixel (the thesis's phantom set-up: 1.5 px) the box covers its
  whole shadow, so a uniform slab seen at theta = 0 projects to a uniform image (plain bilinear
  splatting at 1.5 px spacing leaves a 1.5-px ripple). The price: the centroid of a pixel-integrated
  box that is not a whole number of pixels wide moves by up to ~0.08 px with the sub-pixel position.
- The widths are evaluated once per view at the grid centre (magnification varies by a few per cent
  over the volume).

Weights of one voxel in one view sum to 1 when its footprint lies inside the image, so every
``w_ij <= 1`` (the block MART's requirement). Pixels outside an image, and voxels behind a camera,
carry no weight.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numba
import numpy as np
import scipy.sparse

from reconstruction import projector_kernels as K
from reconstruction.camera import Camera
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid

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
        for k, cam in enumerate(cameras):
            _check_sees_volume(k, cam, grid)
        self.half_widths_px = np.array([_half_widths(cam, grid) for cam in cameras], dtype=np.float64)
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
        acc = np.zeros((numba.get_num_threads(), len(idx), *self.image_stack_shape[1:]), dtype=np.float64)
        K.forward(vol, self._coeffs[idx], self._geom, self.half_widths_px[idx], self.shapes[idx], acc)
        return acc.sum(axis=0).astype(np.float32)

    def gather(self, volume: np.ndarray, stack: np.ndarray, mode: int, mu: float = 1.0,
               views: Sequence[int] | None = None, valid: np.ndarray | None = None,
               out: np.ndarray | None = None) -> np.ndarray | None:
        """Run the gather kernel (``projector_kernels`` modes) on ``stack`` (len(views), rows, cols).

        ``valid`` (same shape, default the projector's mask) marks the pixels of the normalising sums.
        Updates ``volume`` in place for the MART/SMART/ADDITIVE modes; returns ``out`` for BACK/MFG.
        """
        idx = self._views(views)
        if out is None and mode in (K.BACK, K.MFG):
            out = self.grid.zeros()
        valid = self.valid[idx] if valid is None else np.ascontiguousarray(valid, dtype=np.uint8)
        kernel = K.gather_view if len(idx) == 1 and mode in (K.BACK, K.MART, K.ADDITIVE) else K.gather
        kernel(volume, self._coeffs[idx], self._geom, self.half_widths_px[idx], self.shapes[idx],
               np.ascontiguousarray(stack, dtype=np.float32), valid, mode, float(mu),
               out if out is not None else volume)
        return out

    def matrix(self, view: int) -> scipy.sparse.csr_matrix:
        """The explicit weights ``A_v`` of one view as CSR (pixels ``r * cols + c`` x voxels, C order).

        The same operator as the matrix-free kernels; meant for references and baselines on small grids.
        """
        idx = self._views([view])
        args = (np.asarray(self.grid.shape, dtype=np.int64), self._coeffs[idx], self._geom,
                self.half_widths_px[idx], self.shapes[idx])
        indptr = np.zeros(self.grid.size + 1, dtype=np.int64)
        K.weights(*args, True, indptr, np.empty(0, np.int32), np.empty(0, np.float32))
        np.cumsum(indptr, out=indptr)
        pixel = np.empty(indptr[-1], dtype=np.int32)
        weight = np.empty(indptr[-1], dtype=np.float32)
        K.weights(*args, False, indptr, pixel, weight)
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


def _half_widths(camera: Camera, grid: Grid) -> tuple[float, float]:
    """Half the footprint box (u, v) in pixels: the voxel's projected extent, at least one pixel."""
    rational = camera.as_rational()
    h = grid.spacing_mm
    centre = np.asarray(grid.origin_mm) + 0.5 * np.asarray(grid.shape) * h
    steps = np.vstack([centre + d for d in 0.5 * h * np.vstack([np.eye(3), -np.eye(3)])])
    uv = rational.evaluate(steps)
    jac = uv[:3] - uv[3:]  # (axis, uv): change of (u, v) over one voxel along each axis
    extent = np.sqrt((jac**2).sum(axis=0))
    if not np.all(np.isfinite(extent)):
        raise ReconstructionError("a camera's projection is not finite at the grid centre")
    if extent.max() > K.MAX_TAPS - 2:
        raise ReconstructionError(
            f"a voxel projects {extent.max():.1f} px wide; at most {K.MAX_TAPS - 2} px are supported: "
            "use more voxels per mm"
        )
    return tuple(0.5 * np.maximum(extent, 1.0))


def _check_sees_volume(index: int, camera: Camera, grid: Grid, n: int = 9) -> None:
    """Refuse a camera whose image holds no part of the grid (checked on an n^3 lattice)."""
    axes = [np.linspace(grid.origin_mm[k], grid.origin_mm[k] + grid.shape[k] * grid.spacing_mm, n)
            for k in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    r = camera.as_rational()
    powers = [np.stack([pts[:, k] ** e for e in range(4)], axis=1) for k in range(3)]
    w = np.einsum("na,nb,nc,abc->n", *powers, r.cw)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = r.evaluate(pts)
    rows, cols = camera.image_shape
    u, v = uv[:, 0], uv[:, 1]
    inside = (w > 0) & (u > -0.5) & (u < cols - 0.5) & (v > -0.5) & (v < rows - 0.5)
    if not inside.any():
        raise ReconstructionError(
            f"camera {index} sees none of the volume x={grid.x_mm}, y={grid.y_mm}, z={grid.z_mm} mm: "
            f"no part of the grid projects into its {cols}x{rows} px image"
        )
    behind = int(np.count_nonzero(w <= 0))
    if behind:
        log.warning(
            "camera %d (%s): its denominator is <= 0 at %d of %d lattice points of the volume x=%s, y=%s, "
            "z=%s mm; those voxels count as behind the camera and are not seen (a rational camera's pole "
            "inside the grid, or the camera inside the volume): shrink the grid or recalibrate",
            index, type(camera).__name__, behind, w.size, grid.x_mm, grid.y_mm, grid.z_mm,
        )
