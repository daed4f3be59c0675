"""Numba helpers of the projector: each voxel's footprint at its own depth (see :mod:`reconstruction.projectors.matrix_free`).

For one column ``(ix, iy)`` of the grid and one view, the rational camera map reduces to cubics in z:
the three parts ``U, V, W`` and their x and y derivatives (nine cubics, :func:`column_polys`). From them
:func:`project_column` gives every voxel of the column its projected centre ``(u, v)``, the denominator
``w`` (``<= 0``: behind the camera) and its footprint (:func:`footprint_at`), from the Jacobian
``J = d(u, v) / d(x, y, z)`` at the voxel (``h`` the voxel size):

- along u a trapezoid ``box(au) * box(bu)`` of height 1 for the shadow ``box(h|du/dx|) * box(h|du/dy|) *
  box(h|du/dz|)`` (:func:`_trapezoid`), likewise along v;
- the amplitude ``A = a / (au av)``, ``a = h^2 |grad u x grad v|`` the projected area (px^2), so that the
  weights sum to ``a``; ``F = 1 / (au av)`` turns the overlaps into fractions that sum to 1.

The Jacobian is evaluated exactly at nodes every :data:`NODE_VOXELS` voxels along the column and
linearly interpolated between them (the magnification of a camera 600 mm away departs from linear by
less than 2e-6 over 2 mm of depth); a column whose nodes include a point behind the camera is evaluated
voxel by voxel. :func:`axis_weights` integrates a trapezoid over the pixels it touches.

The common case, a column whose footprints are at most 2 px wide along both axes (the experiment's
0.875 px voxels, up to 1.24 px wide at 60 degrees), takes a closed form: each voxel touches at most 3
pixels per axis, so :func:`project_column` stores, per voxel, the first of 3 pixels per axis and their
3 x 2 overlaps (:func:`_three_taps`, loops without branches that vectorise) and the kernels splat and
gather 3 x 3 pixels without a loop over taps. Overlaps of pixels a footprint does not reach are exactly
0, so both forms give the same weights.
"""

from __future__ import annotations

import math

import numba
import numpy as np

JIT = dict(nogil=True, cache=True, fastmath=True, error_model="numpy")
MAX_TAPS = 64  # pixels per axis a footprint may touch (a voxel projected 63 px wide)
NODE_VOXELS = 16  # exact Jacobian every this many voxels along a column
N_POLYS = 9  # U, V, W, dU/dx, dV/dx, dW/dx, dU/dy, dV/dy, dW/dy
N_COLUMN = 17  # rows of the column buffer: u, v, w, au, bu, av, bv, A, F, 3 + 3 overlaps, first col, row
TAPS = 9  # first row of the closed form's overlaps in the column buffer (see project_column)


@numba.njit(**JIT)
def column_polys(coeffs, x, y, out):
    """z-cubic coefficients ``out[view, q, c]`` of the nine parts (see :data:`N_POLYS`) at ``(x, y)``."""
    nv = coeffs.shape[0]
    for v in range(nv):
        for q in range(3):
            for c in range(4):
                acc = 0.0
                acc_x = 0.0
                acc_y = 0.0
                xa = 1.0
                dxa = 0.0  # d(x^a)/dx
                for a in range(4):
                    yb = 1.0
                    dyb = 0.0
                    for b in range(4):
                        k = coeffs[v, q, a, b, c]
                        acc += k * xa * yb
                        acc_x += k * dxa * yb
                        acc_y += k * xa * dyb
                        dyb = (b + 1) * yb
                        yb *= y
                    dxa = (a + 1) * xa
                    xa *= x
                out[v, q, c] = acc
                out[v, 3 + q, c] = acc_x
                out[v, 6 + q, c] = acc_y


@numba.njit(inline="always", **JIT)
def _cubic(p, v, q, z):
    return ((p[v, q, 3] * z + p[v, q, 2]) * z + p[v, q, 1]) * z + p[v, q, 0]


@numba.njit(inline="always", **JIT)
def _cubic_dz(p, v, q, z):
    return (3.0 * p[v, q, 3] * z + 2.0 * p[v, q, 2]) * z + p[v, q, 1]


@numba.njit(**JIT)
def footprint_at(polys, v, z, h):
    """``(w, hu, hv, A, F)`` of a voxel at depth ``z`` of the column (exact Jacobian)."""
    uu = _cubic(polys, v, 0, z)
    vv = _cubic(polys, v, 1, z)
    ww = _cubic(polys, v, 2, z)
    if ww <= 0.0:
        return ww, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0
    inv = 1.0 / ww
    u = uu * inv
    vp = vv * inv
    wx = _cubic(polys, v, 5, z)
    wy = _cubic(polys, v, 8, z)
    wz = _cubic_dz(polys, v, 2, z)
    ux = (_cubic(polys, v, 3, z) - u * wx) * inv
    uy = (_cubic(polys, v, 6, z) - u * wy) * inv
    uz = (_cubic_dz(polys, v, 0, z) - u * wz) * inv
    vx = (_cubic(polys, v, 4, z) - vp * wx) * inv
    vy = (_cubic(polys, v, 7, z) - vp * wy) * inv
    vz = (_cubic_dz(polys, v, 1, z) - vp * wz) * inv
    au, bu = _trapezoid(h * abs(ux), h * abs(uy), h * abs(uz))
    av, bv = _trapezoid(h * abs(vx), h * abs(vy), h * abs(vz))
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    area = h * h * math.sqrt(cx * cx + cy * cy + cz * cz)
    if au <= 0.0 or av <= 0.0:
        return ww, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0
    f = 1.0 / (au * av)
    return ww, au, bu, av, bv, area * f, f


@numba.njit(inline="always", **JIT)
def _trapezoid(s0, s1, s2):
    """``(a, b)``, ``a >= b``: the trapezoid ``box(a) * box(b)`` standing for the voxel's shadow along one
    image axis, ``box(s0) * box(s1) * box(s2)``: ``a`` the widest box, ``a^2 + b^2`` the same second
    moment (exact when one of the three widths is zero: a camera turned about one grid axis)."""
    a = max(s0, s1, s2)
    rest = s0 * s0 + s1 * s1 + s2 * s2 - a * a
    return a, math.sqrt(rest) if rest > 0.0 else 0.0


@numba.njit(**JIT)
def project_column(polys, v, z0, h, lo, hi, rows, n_cols, cols):
    """Footprints of the voxels ``lo..hi-1`` of a column in view ``v`` (``rows x n_cols`` px) into
    ``cols`` (:func:`thread_buffers`); True if the column takes the closed form (module docstring).

    Voxel ``iz`` is at depth ``z0 + h * iz``. ``cols`` receives at ``lo..hi-1`` the amplitude A and
    fraction F (rows 7, 8, see :func:`footprint_at`) and then, for the closed form, the overlaps of 3
    columns and 3 rows of pixels and the first column and row (rows :data:`TAPS` on); otherwise the
    centre u, v, the denominator w and the footprint au, bu, av, bv (rows 0 to 6).
    The loops over voxels are functions of 1-D arrays, not inlined, with unsigned indices (a signed
    one costs a test for negative indices at every access), without min/max reductions and without
    ``math.floor`` (which returns an int): that is what lets LLVM vectorise them.
    """
    widest = _column_footprints(polys, v, z0, h, lo, hi, cols[3], cols[4], cols[5], cols[6], cols[7], cols[8])
    if (
        0.0 <= widest <= 2.0
        and rows >= 3
        and n_cols >= 3
        and _closed_taps(polys, v, z0, h, lo, hi, rows, n_cols, cols)
    ):
        return True
    p = polys[v]
    _centres(
        cols[0],
        cols[1],
        cols[2],
        p[0, 0],
        p[0, 1],
        p[0, 2],
        p[0, 3],
        p[1, 0],
        p[1, 1],
        p[1, 2],
        p[1, 3],
        p[2, 0],
        p[2, 1],
        p[2, 2],
        p[2, 3],
        z0,
        h,
        lo,
        hi,
    )
    if widest >= 0.0:
        return False
    for iz in range(lo, hi):  # a pole of the camera near the column: every voxel exactly
        f = footprint_at(polys, v, z0 + h * iz, h)
        for q in range(6):
            cols[3 + q][iz] = f[1 + q]
    return False


@numba.njit(inline="always", **JIT)
def _closed_taps(polys, v, z0, h, lo, hi, rows, n_cols, cols):
    """The closed form's overlaps of voxels ``lo..hi-1`` from their footprints (``cols``), one pass per
    image axis; False if a voxel is behind the camera or wider than 2 px."""
    p = polys[v]
    pw = (p[2, 0], p[2, 1], p[2, 2], p[2, 3])
    bad = _closed_axis(
        (p[0, 0], p[0, 1], p[0, 2], p[0, 3]),
        pw,
        z0,
        h,
        lo,
        hi,
        cols[3],
        cols[4],
        n_cols,
        cols[TAPS + 6],
        cols[TAPS],
        cols[TAPS + 1],
        cols[TAPS + 2],
    )
    return (
        bad == 0
        and _closed_axis(
            (p[1, 0], p[1, 1], p[1, 2], p[1, 3]),
            pw,
            z0,
            h,
            lo,
            hi,
            cols[5],
            cols[6],
            rows,
            cols[TAPS + 7],
            cols[TAPS + 3],
            cols[TAPS + 4],
            cols[TAPS + 5],
        )
        == 0
    )


@numba.njit(**JIT)
def _closed_axis(num, den, z0, h, lo, hi, a, b, n, first, ov0, ov1, ov2):
    """The closed form along one image axis of voxels ``lo..hi-1``: centre ``num(z) / den(z)`` (cubics),
    footprint ``a, b``, overlaps of :func:`_three_taps`. Returns how many voxels are behind the camera
    or wider than 2 px."""
    n0, n1, n2, n3 = num
    d0, d1, d2, d3 = den
    bad = 0
    for i in range(np.uint64(hi - lo)):  # vectorises (6 arrays written at most: LLVM's alias checks)
        iz = np.uint64(lo) + i
        z = z0 + h * (lo + np.int64(i))
        w = ((d3 * z + d2) * z + d1) * z + d0
        centre = (((n3 * z + n2) * z + n1) * z + n0) / w
        ai = a[iz]
        bi = b[iz]
        k, o0, o1, o2 = _three_taps(centre, ai, bi, n)
        first[iz] = k
        ov0[iz] = o0
        ov1[iz] = o1
        ov2[iz] = o2
        bad += (w <= 0.0) + (ai + bi > 2.0)
    return bad


@numba.njit(**JIT)
def _centres(us, vs, ws, a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3, z0, h, lo, hi):
    """Projected centres ``us, vs`` and denominators ``ws`` of voxels ``lo..hi-1``."""
    for i in range(np.uint64(hi - lo)):
        iz = np.uint64(lo) + i
        z = z0 + h * (lo + np.int64(i))
        w = ((c3 * z + c2) * z + c1) * z + c0
        ws[iz] = w
        inv = 1.0 / w
        us[iz] = (((a3 * z + a2) * z + a1) * z + a0) * inv
        vs[iz] = (((b3 * z + b2) * z + b1) * z + b0) * inv


@numba.njit(**JIT)
def _column_footprints(polys, v, z0, h, lo, hi, au, bu, av, bv, amp, frac):
    """Footprints exact at nodes lo, lo + NODE_VOXELS, ..., hi - 1 and linear in between. Returns the
    widest ``a + b`` along u or v (at a node: the widths are linear in between), or -1 if a node is
    behind the camera."""
    start = lo
    n_prev = footprint_at(polys, v, z0 + h * lo, h)
    if n_prev[0] <= 0.0:
        return -1.0
    widest = max(n_prev[1] + n_prev[2], n_prev[3] + n_prev[4])
    while start < hi - 1:
        end = min(start + NODE_VOXELS, hi - 1)
        n_next = footprint_at(polys, v, z0 + h * end, h)
        if n_next[0] <= 0.0:
            return -1.0
        widest = max(widest, n_next[1] + n_next[2], n_next[3] + n_next[4])
        inv_len = 1.0 / (end - start)
        s1 = (n_next[1] - n_prev[1]) * inv_len
        s2 = (n_next[2] - n_prev[2]) * inv_len
        s3 = (n_next[3] - n_prev[3]) * inv_len
        s4 = (n_next[4] - n_prev[4]) * inv_len
        s5 = (n_next[5] - n_prev[5]) * inv_len
        s6 = (n_next[6] - n_prev[6]) * inv_len
        for i in range(np.uint64(end - start)):  # vectorises
            iz = np.uint64(start) + i
            d = np.int64(i)
            au[iz] = n_prev[1] + d * s1
            bu[iz] = n_prev[2] + d * s2
            av[iz] = n_prev[3] + d * s3
            bv[iz] = n_prev[4] + d * s4
            amp[iz] = n_prev[5] + d * s5
            frac[iz] = n_prev[6] + d * s6
        start = end
        n_prev = n_next
    au[hi - 1], bu[hi - 1], av[hi - 1], bv[hi - 1], amp[hi - 1], frac[hi - 1] = n_prev[1:]
    return widest


@numba.njit(inline="always", **JIT)
def _three_taps(centre, a, b, n):
    """``(first, ov0, ov1, ov2)``: overlaps of a trapezoid ``box(a) * box(b)`` at most 2 px wide at
    ``centre`` with pixels ``first..first+2``, ``first`` its first pixel clamped to ``0..n-3`` (pixels
    outside ``0..n-1`` carry nothing; a clamped ``first`` drops them)."""
    inv_2b = 0.5 / max(b, 1e-12)
    k = min(max(np.floor(centre - 0.5 * (a + b) + 0.5), 0.0), n - 3.0)
    t = k - 0.5 - centre
    k0 = _cdf(t, a, b, inv_2b)
    k1 = _cdf(t + 1.0, a, b, inv_2b)
    k2 = _cdf(t + 2.0, a, b, inv_2b)
    k3 = _cdf(t + 3.0, a, b, inv_2b)
    return k, k1 - k0, k2 - k1, k3 - k2


@numba.njit(inline="always", **JIT)
def _cdf(t, a, b, inv_2b):
    """Integral up to ``t`` of the trapezoid ``box(a) * box(b)`` of height 1 (area ``a``) centred at 0,
    ``a >= b``, without branches: the cumulative of ``box(a)``, ``clamp(t + a/2, 0, a)``, plus the
    rounding of each of its edges by ``box(b)``, ``+- max(0, b/2 - |t -+ a/2|)^2 / (2 b)``. ``inv_2b``
    is ``1 / (2 b)``, or any finite value when ``b = 0``."""
    lo = t + 0.5 * a
    hi = t - 0.5 * a
    r_lo = max(0.5 * b - abs(lo), 0.0)
    r_hi = max(0.5 * b - abs(hi), 0.0)
    return min(max(lo, 0.0), a) + (r_lo * r_lo - r_hi * r_hi) * inv_2b


@numba.njit(inline="always", **JIT)
def axis_weights(centre, a, b, n, out):
    """Overlaps of the trapezoid ``box(a) * box(b)`` at ``centre`` with pixels ``lo..lo+count-1`` of
    ``0..n-1`` (pixel ``k`` spans ``[k - 0.5, k + 0.5]``) into ``out``; returns ``(lo, count)``.

    The cumulative is 0 below the first pixel and ``a`` above the last unless the image cuts the
    footprint, so a footprint of ``m`` pixels costs ``m - 1`` evaluations of :func:`_cdf`.
    """
    q = 0.5 * (a + b)
    first = int(math.floor(centre - q + 0.5))
    last = int(math.floor(centre + q + 0.5))
    lo = first if first > 0 else 0
    hi = last if last < n - 1 else n - 1
    if hi - lo >= MAX_TAPS:
        hi = lo + MAX_TAPS - 1
    if hi < lo:
        return lo, 0
    inv_2b = 0.5 / max(b, 1e-12)
    prev = 0.0 if lo == first else _cdf(lo - 0.5 - centre, a, b, inv_2b)
    for k in range(lo, hi):
        nxt = _cdf(k + 0.5 - centre, a, b, inv_2b)
        out[k - lo] = nxt - prev
        prev = nxt
    top = a if hi == last else _cdf(hi + 0.5 - centre, a, b, inv_2b)
    out[hi - lo] = top - prev
    return lo, hi - lo + 1


@numba.njit(inline="always", **JIT)
def fast_exp(x):
    """``exp(x)`` without a library call, so that loops over it vectorise: ``(Taylor_6(x / 64))^64`` with
    ``x`` clamped to [-40, 40]; relative error < 1e-10 for ``|x| <= 4``, < 1e-3 at ``|x| = 40``."""
    x = min(max(x, -40.0), 40.0)
    y = x * 0.015625
    p = 1.0 + y * (
        1.0 + y * (0.5 + y * (1.0 / 6.0 + y * (1.0 / 24.0 + y * (1.0 / 120.0 + y * (1.0 / 720.0)))))
    )
    for _ in range(6):
        p = p * p
    return p


@numba.njit(**JIT)
def thread_buffers(n_views, nz):
    """Per-thread buffers of a kernel: column polynomials (``n_views``, :data:`N_POLYS`, 4), column
    arrays (:data:`N_COLUMN`, ``nz``, see :func:`project_column`), the overlaps (2, :data:`MAX_TAPS`)
    of a footprint outside the closed form along u and v, and two sums per voxel (2, ``nz``)."""
    return (
        np.empty((n_views, N_POLYS, 4)),
        np.empty((N_COLUMN, nz)),
        np.empty((2, MAX_TAPS)),
        np.empty((2, nz)),
    )
