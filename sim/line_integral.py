"""Camera images as line integrals of a continuous emission field, by rays marched through it.

The simulator's independent forward model (it shares nothing with the reconstruction's projector):

- **the field** is continuous: the trilinear interpolant of values given at the voxel centres of a
  :class:`reconstruction.grid.Grid` (extended by the edge values up to the grid's faces, zero outside);
- **the rays**: each pixel is sampled by ``supersample x supersample`` sub-pixel rays, each the camera's
  own line of sight (:func:`lines_of_sight`): a pinhole's back-projection; for
  :class:`sim.optics.RefractedCamera` (and its tabulated or in-view forms) the pinhole's ray traced by
  Snell's law through both walls of the quartz enclosure, whose last segment (inside the enclosure, in
  air) is straight; for any other model (``project`` only), the straight line through the two points
  where ``project`` reaches the pixel on two planes either side of the grid (Newton iteration);
- **the integral** of the field along each ray, by the midpoint rule with steps of at most
  ``step_mm`` (default half a voxel) over the part of the ray inside the field's support; blocks of
  2 x 2 x 2 voxels that hold no emission are skipped;
- **photometry**: a pixel records the radiance along its line of sight (the line integral, field x mm)
  times its solid angle, so a point's total in the image falls with the square of the magnification at
  its depth, as with a real lens (the reconstruction's voxel model deposits the same total at every
  depth). :func:`pixel_area_mm2` gives the object-space area of a pixel at a reference point (the grid
  centre): ``line integral x area`` is then emission x mm^3 per pixel, exact at that point.

Optional depth blur: each sample is sorted by the blur-circle diameter ``c`` of the thin lens at its
optical distance (``RefractedCamera.lens``, distances in equivalent air path) into classes of
``blur_step_px`` of ``c / 4``; the caller blurs each class's image (see :func:`sim.flame_camera.render_basis`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import scipy.ndimage

from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.grid import Grid
from sim.optics import RefractedCamera, trace

BLOCK_VOXELS = 2
"""Edge of the blocks of voxels whose emptiness lets a ray skip its samples there."""
NEWTON_ITERATIONS = 20
NEWTON_TOLERANCE_PX = 1e-7


@dataclass(frozen=True)
class Rays:
    """Straight rays in the field's medium: ``origin + t direction`` for ``t >= t_min``."""

    origin: np.ndarray
    """(N, 3) mm."""
    direction: np.ndarray
    """(N, 3) unit vectors (NaN where no ray reaches the scene)."""
    t_min: float
    """Where the rays start (0 from a camera centre or a glass surface; -inf for a line of sight)."""
    depth0_mm: np.ndarray | None = None
    """(N,) with ``depth_per_mm``: the optical distance along the camera axis of ``origin + t direction``
    is ``depth0_mm + t depth_per_mm`` (for the lens blur); None when the camera has no lens model."""
    depth_per_mm: np.ndarray | None = None


def _exact_camera(camera):
    """The model behind a tabulated or in-view wrapper (their lines of sight are the exact ones)."""
    while hasattr(camera, "exact") or hasattr(camera, "camera"):
        camera = camera.exact if hasattr(camera, "exact") else camera.camera
    return camera


def _pinhole_directions(pinhole: PinholeCamera, uv: np.ndarray, towards_mm: np.ndarray) -> np.ndarray:
    """Unit directions from the pinhole's centre through pixel coordinates ``uv`` (N, 2)."""
    m = pinhole.matrix[:, :3]
    homogeneous = np.column_stack([uv, np.ones(len(uv))])
    d = np.linalg.solve(m, homogeneous.T).T
    if float(m[2] @ (towards_mm - pinhole.centre_mm)) * float(m[2] @ d[0]) < 0:
        d = -d  # the matrix's sign: point the rays at the scene
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _perpendicular_pair(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to the unit ``axis`` and to each other."""
    e1 = np.cross(axis, [0.0, 1.0, 0.0] if abs(axis[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(axis, e1)


def _newton_lines(camera, uv: np.ndarray, centre_mm: np.ndarray, half_depth_mm: float) -> Rays:
    """Lines of sight of a model known only by ``project``: through its solutions on two planes."""
    c = np.asarray(centre_mm, dtype=np.float64)
    h = 1e-3
    uv_c = camera.project(c[None, :])[0]
    jac = np.stack([(camera.project((c + h * e)[None, :])[0] - uv_c) / h for e in np.eye(3)], axis=1)
    axis = np.cross(jac[0], jac[1])  # the direction that does not move the image point
    axis /= np.linalg.norm(axis)
    e1, e2 = _perpendicular_pair(axis)
    basis = np.stack([e1, e2], axis=1)  # (3, 2)
    ends = []
    for side in (-1.0, 1.0):
        plane = c + side * half_depth_mm * axis
        ab = np.linalg.solve(jac @ basis, (uv - uv_c).T).T  # the linear guess
        for _ in range(NEWTON_ITERATIONS):
            points = plane + ab @ basis.T
            at = camera.project(points)
            miss = at - uv
            if np.nanmax(np.abs(miss), initial=0.0) < NEWTON_TOLERANCE_PX:
                break
            local = np.stack([(camera.project(points + h * e) - at) / h for e in (e1, e2)], axis=2)
            with np.errstate(invalid="ignore"):
                ab = ab - np.linalg.solve(local, miss[:, :, None])[:, :, 0]
        ends.append(plane + ab @ basis.T)
    d = ends[1] - ends[0]
    return Rays(ends[0], d / np.linalg.norm(d, axis=1, keepdims=True), -math.inf)


def lines_of_sight(camera, uv: np.ndarray, centre_mm: np.ndarray, half_depth_mm: float) -> Rays:
    """The camera's rays through pixel coordinates ``uv`` (N, 2), straight where they meet the scene
    about ``centre_mm`` (within ``half_depth_mm``; only the generic models need these two)."""
    uv = np.asarray(uv, dtype=np.float64)
    exact = _exact_camera(camera)
    if isinstance(exact, PinholeCamera):
        d = _pinhole_directions(exact, uv, centre_mm)
        return Rays(np.broadcast_to(exact.centre_mm, d.shape).copy(), d, 0.0)
    if isinstance(exact, RefractedCamera):
        d0 = _pinhole_directions(exact.base, uv, centre_mm)
        cos_axis = d0 @ exact.forward
        if exact.enclosure is None:
            return Rays(
                np.broadcast_to(exact.centre_mm, d0.shape).copy(), d0, 0.0, np.zeros(len(d0)), cos_axis
            )
        surfaces = np.full(len(d0), 2, dtype=np.int64)
        traced = trace(exact.centre_mm, d0, exact.enclosure, exact.n_glass, surfaces)
        return Rays(traced.origin, traced.direction, 0.0, traced.air_path_mm * cos_axis, cos_axis)
    return _newton_lines(camera, uv, centre_mm, half_depth_mm)


def grid_centre_mm(grid: Grid) -> np.ndarray:
    """The centre of the grid's box, mm."""
    return np.asarray(grid.origin_mm) + 0.5 * np.asarray(grid.shape) * grid.spacing_mm


def pixel_area_mm2(camera, point_mm: np.ndarray, half_depth_mm: float = 10.0) -> float:
    """Object-space area (mm^2) of one pixel at ``point_mm``, across the camera's line of sight there."""
    p = np.asarray(point_mm, dtype=np.float64)
    uv = camera.project(p[None, :])
    axis = lines_of_sight(camera, uv, p, half_depth_mm).direction[0]
    e1, e2 = _perpendicular_pair(axis)
    h = 1e-2
    cols = [(camera.project((p + h * e)[None, :])[0] - camera.project((p - h * e)[None, :])[0]) / (2 * h)
            for e in (e1, e2)]  # fmt: skip
    return 1.0 / abs(float(np.linalg.det(np.stack(cols, axis=1))))


def auto_supersample(camera, grid: Grid) -> int:
    """Sub-pixel rays per pixel axis so that neighbouring rays are at most half a voxel apart at the
    grid centre (pixels smaller than that need one ray: the field is linear within a voxel)."""
    pixel_mm = math.sqrt(pixel_area_mm2(camera, grid_centre_mm(grid)))
    return max(1, math.ceil(2.0 * pixel_mm / grid.spacing_mm))


def subpixel_uv(image_shape: tuple[int, int], supersample: int) -> np.ndarray:
    """``(rows * cols * s^2, 2)`` sub-pixel sample points, the ``s^2`` of each pixel together."""
    rows, cols = image_shape
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    su, sv = np.meshgrid(offsets, offsets, indexing="xy")
    vv, uu = np.meshgrid(np.arange(rows, dtype=np.float64), np.arange(cols, dtype=np.float64), indexing="ij")
    u = uu.reshape(-1, 1) + su.reshape(1, -1)
    v = vv.reshape(-1, 1) + sv.reshape(1, -1)
    return np.stack([u.ravel(), v.ravel()], axis=1)


def _support(fields: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Occupied blocks (a trilinear sample reads the next voxel too, so dilated by one) and the
    support's bounding box in voxel coordinates (lo, hi)."""
    nonzero = np.any(fields != 0, axis=0)
    if not nonzero.any():
        return np.zeros((1, 1, 1), np.bool_), np.zeros(3), -np.ones(3)
    grown = scipy.ndimage.binary_dilation(nonzero, structure=np.ones((3, 3, 3), bool))
    padded = np.pad(grown, [(0, (-n) % BLOCK_VOXELS) for n in grown.shape])
    nbx, nby, nbz = (n // BLOCK_VOXELS for n in padded.shape)
    blocks = padded.reshape(nbx, BLOCK_VOXELS, nby, BLOCK_VOXELS, nbz, BLOCK_VOXELS).any(axis=(1, 3, 5))
    idx = np.argwhere(nonzero)
    shape = np.asarray(nonzero.shape)
    lo = np.maximum(idx.min(axis=0) - 1.0, -0.5)
    hi = np.minimum(idx.max(axis=0) + 1.0, shape - 0.5)
    return np.ascontiguousarray(blocks), lo, hi


@numba.njit(parallel=True, cache=True, fastmath=True)
def _march(
    q0,
    dq,
    t_min,
    step_mm,
    n_sub,
    lo,
    hi,
    fields,
    blocks,
    block,
    depth0,
    ddepth,
    class_of_depth,
    depth_lo,
    inv_depth_step,
    out,
):  # pragma: no cover - compiled
    """out[class, field, pixel] += the line integrals (field x mm) of the pixel's rays, / n_sub.

    Rays ``q0 + t dq`` in voxel coordinates (voxel centres at integers, ``dq`` per mm of path); ``fields``
    is ``(nx, ny, nz, n_fields)`` (the fields of a voxel side by side)."""
    nx, ny, nz, n_fields = fields.shape
    n_pix = out.shape[2]
    n_classes = class_of_depth.shape[0]
    n_depth = class_of_depth.shape[0] if depth0.shape[0] > 0 else 0
    bx, by, bz = blocks.shape
    for pix in numba.prange(n_pix):
        for s in range(n_sub):
            r = pix * n_sub + s
            t0 = t_min
            t1 = 1e30
            ok = True
            for a in range(3):
                d = dq[r, a]
                if not (d == d):
                    ok = False
                    break
                if abs(d) < 1e-15:
                    if q0[r, a] < lo[a] or q0[r, a] > hi[a]:
                        ok = False
                        break
                    continue
                ta = (lo[a] - q0[r, a]) / d
                tb = (hi[a] - q0[r, a]) / d
                t0 = max(t0, min(ta, tb))
                t1 = min(t1, max(ta, tb))
            if not ok or t1 <= t0:
                continue
            n = int(math.ceil((t1 - t0) / step_mm))
            h = (t1 - t0) / n
            w = h / n_sub
            k = 0
            while k < n:
                t = t0 + (k + 0.5) * h
                x = q0[r, 0] + t * dq[r, 0]
                y = q0[r, 1] + t * dq[r, 1]
                z = q0[r, 2] + t * dq[r, 2]
                ib = min(max(int((x + 0.5) / block), 0), bx - 1)
                jb = min(max(int((y + 0.5) / block), 0), by - 1)
                kb = min(max(int((z + 0.5) / block), 0), bz - 1)
                if not blocks[ib, jb, kb]:
                    # an empty block: jump to the first sample beyond where the ray leaves it
                    t_exit = 1e30
                    for a, p, ia in ((0, x, ib), (1, y, jb), (2, z, kb)):
                        d = dq[r, a]
                        if d > 1e-15:
                            t_exit = min(t_exit, t + ((ia + 1) * block - 0.5 - p) / d)
                        elif d < -1e-15:
                            t_exit = min(t_exit, t + (ia * block - 0.5 - p) / d)
                    k = max(k + 1, int(math.floor((t_exit - t0) / h - 0.5)) + 1)
                    continue
                k += 1
                fx, fy, fz = math.floor(x), math.floor(y), math.floor(z)
                ax, ay, az = x - fx, y - fy, z - fz
                i0 = min(max(int(fx), 0), nx - 1)
                j0 = min(max(int(fy), 0), ny - 1)
                k0 = min(max(int(fz), 0), nz - 1)
                i1 = min(max(int(fx) + 1, 0), nx - 1)
                j1 = min(max(int(fy) + 1, 0), ny - 1)
                k1 = min(max(int(fz) + 1, 0), nz - 1)
                cls = 0
                if n_depth > 0:
                    depth = depth0[r] + t * ddepth[r]
                    ci = int((depth - depth_lo) * inv_depth_step + 0.5)
                    cls = class_of_depth[min(max(ci, 0), n_classes - 1)]
                w000 = (1 - ax) * (1 - ay) * (1 - az) * w
                w100 = ax * (1 - ay) * (1 - az) * w
                w010 = (1 - ax) * ay * (1 - az) * w
                w110 = ax * ay * (1 - az) * w
                w001 = (1 - ax) * (1 - ay) * az * w
                w101 = ax * (1 - ay) * az * w
                w011 = (1 - ax) * ay * az * w
                w111 = ax * ay * az * w
                for b in range(n_fields):
                    out[cls, b, pix] += (
                        w000 * fields[i0, j0, k0, b]
                        + w100 * fields[i1, j0, k0, b]
                        + w010 * fields[i0, j1, k0, b]
                        + w110 * fields[i1, j1, k0, b]
                        + w001 * fields[i0, j0, k1, b]
                        + w101 * fields[i1, j0, k1, b]
                        + w011 * fields[i0, j1, k1, b]
                        + w111 * fields[i1, j1, k1, b]
                    )


@dataclass(frozen=True)
class DepthClasses:
    """Samples sorted by lens blur: ``class_of_depth[i]`` for optical distance ``lo_mm + i / inv_step``
    (clamped at both ends); class ``k`` has the blur sigma ``sigma_px[k]`` (``c / 4`` of the blur circle
    ``c``, rounded to steps)."""

    class_of_depth: np.ndarray
    lo_mm: float
    inv_step: float
    sigma_px: np.ndarray

    @property
    def count(self) -> int:
        return int(self.sigma_px.size)


def depth_classes(
    camera, points_mm: np.ndarray, blur_step_px: float, depth_step_mm: float = 0.05
) -> DepthClasses:
    """Blur classes of ``blur_step_px`` over the optical distances of ``points_mm`` (the corners of what
    is rendered), through the camera's thin lens (a ``RefractedCamera`` or a wrapper of one)."""
    exact = _exact_camera(camera)
    depths = exact.optical_distance_mm(np.asarray(points_mm, dtype=np.float64))
    lo, hi = float(np.nanmin(depths)) - 1.0, float(np.nanmax(depths)) + 1.0
    depth = np.arange(lo, hi + depth_step_mm, depth_step_mm)
    sigma_px = exact.lens.blur_diameter_mm(depth) / exact.pixel_pitch_mm / 4.0
    steps = np.rint(sigma_px / blur_step_px).astype(np.int64)
    used, compact = np.unique(steps, return_inverse=True)
    return DepthClasses(compact.astype(np.int64), lo, 1.0 / depth_step_mm, used * float(blur_step_px))


def line_integrals(
    fields: np.ndarray,
    grid: Grid,
    camera,
    *,
    supersample: int = 2,
    step_mm: float | None = None,
    rays: Rays | None = None,
    classes: DepthClasses | None = None,
) -> np.ndarray:
    """``(classes, fields, rows, cols)`` float64: the mean over each pixel's sub-pixel rays of the line
    integral (field x mm) of each field ``(n_fields, nx, ny, nz)`` on ``grid``.

    ``rays`` (default: the camera's :func:`lines_of_sight` through :func:`subpixel_uv`) may be any rays,
    ``supersample^2`` per pixel in that order (a mirror image of the camera's, for a reflection).
    ``classes`` sorts the samples by their depth along ``rays``' own ``depth0_mm`` / ``depth_per_mm``.
    """
    f = np.ascontiguousarray(fields, dtype=np.float32)
    if f.ndim != 4 or f.shape[1:] != tuple(grid.shape):
        raise ValueError(f"fields must be (n, {grid.shape}), got {f.shape}")
    if supersample < 1:
        raise ValueError(f"supersample = {supersample}: must be >= 1")
    rows, cols = camera.image_shape
    n_sub = supersample * supersample
    centre = grid_centre_mm(grid)
    half_depth = 0.5 * float(np.linalg.norm(np.asarray(grid.shape) * grid.spacing_mm)) + 1.0
    if rays is None:
        rays = lines_of_sight(camera, subpixel_uv((rows, cols), supersample), centre, half_depth)
    if len(rays.origin) != rows * cols * n_sub:
        raise ValueError(f"{len(rays.origin)} rays for {rows} x {cols} pixels x {n_sub} sub-pixel rays")
    step = float(step_mm) if step_mm is not None else 0.5 * grid.spacing_mm
    q0 = np.ascontiguousarray((rays.origin - np.asarray(grid.origin_mm)) / grid.spacing_mm - 0.5)
    dq = np.ascontiguousarray(rays.direction / grid.spacing_mm)
    blocks, lo, hi = _support(f)
    n_classes = classes.count if classes is not None else 1
    out = np.zeros((n_classes, f.shape[0], rows * cols), np.float64)
    if classes is not None and rays.depth0_mm is not None:
        depth0 = np.ascontiguousarray(rays.depth0_mm, dtype=np.float64)
        ddepth = np.ascontiguousarray(rays.depth_per_mm, dtype=np.float64)
        table, depth_lo, inv = classes.class_of_depth, classes.lo_mm, classes.inv_step
    else:
        depth0 = ddepth = np.zeros(0)
        table, depth_lo, inv = np.zeros(1, np.int64), 0.0, 1.0
    if np.all(hi >= lo):
        _march(q0, dq, float(rays.t_min) if math.isfinite(rays.t_min) else -1e30, step, n_sub,
               np.ascontiguousarray(lo), np.ascontiguousarray(hi), np.ascontiguousarray(np.moveaxis(f, 0, -1)),
               blocks, BLOCK_VOXELS,
               depth0, ddepth, np.ascontiguousarray(table, dtype=np.int64), float(depth_lo), float(inv), out)  # fmt: skip
    return out.reshape(n_classes, f.shape[0], rows, cols)
