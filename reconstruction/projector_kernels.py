"""Numba kernels of the matrix-free projector (see :mod:`reconstruction.projector` for the model).

Every kernel walks the volume voxel by voxel, in parallel over ``ix``. For one column ``(ix, iy)`` and
one view the rational camera map reduces to three cubics in z (``U(z), V(z), W(z)``); their
coefficients are computed once per column and evaluated by Horner's rule along the column, so a voxel
costs nine multiply-adds and a division per view before its footprint weights.

The footprint of a voxel in a view is a separable box of ``2 * half_w[view, 0]`` by
``2 * half_w[view, 1]`` pixels centred on the projected voxel centre; the weight of a pixel is the
fraction of the box that falls inside it. Three evaluations of the same weights serve different
widths: :func:`_bilinear` (box of one pixel), :func:`_three_taps` (up to two pixels, away from the
image border) and :func:`_box_weights` (any width, any position); forward projection, the gathers and
:func:`weights` use the same ones, so they are exact adjoints of each other.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# Modes of :func:`gather`.
BACK = 0  # out += sum_v sum_i w_ij img_i
MART = 1  # vol *= exp(mu * sum_v sum_i w_ij img_i)               (zero voxels skipped)
SMART = 2  # vol *= exp(mu * sum w img / sum w valid)              (zero voxels skipped)
ADDITIVE = 3  # vol = max(0, vol + mu * sum w img / sum w valid)
MFG = 4  # out = geometric mean over seeing views of sum_i w_ij img_i

_JIT = dict(nogil=True, cache=True, fastmath=True)
MAX_TAPS = 64  # pixels per axis a footprint may touch (a voxel projected 63 px wide)


@numba.njit(inline="always", **_JIT)
def _column_polys(coeffs, x, y, out):
    """z-cubic coefficients ``out[view, q, c]`` of the three rational parts at column ``(x, y)``."""
    nv = coeffs.shape[0]
    for v in range(nv):
        for q in range(3):
            for c in range(4):
                acc = 0.0
                xa = 1.0
                for a in range(4):
                    yb = 1.0
                    for b in range(4):
                        acc += coeffs[v, q, a, b, c] * xa * yb
                        yb *= y
                    xa *= x
                out[v, q, c] = acc


@numba.njit(inline="always", **_JIT)
def _nonzero_range(column):
    """``(lo, hi)``: the first non-zero voxel of a column and one past the last (``(0, 0)`` if none)."""
    n = column.shape[0]
    lo = 0
    while lo < n and column[lo] == 0.0:
        lo += 1
    hi = n
    while hi > lo and column[hi - 1] == 0.0:
        hi -= 1
    return lo, hi


@numba.njit(inline="always", **_JIT)
def _project_column(polys, v, zs, us, vs, ws, lo, hi):
    """Project the voxel centres ``lo..hi-1`` (depths ``zs``) of a column in view ``v`` to ``(us, vs)``.

    ``ws`` is the rational denominator; ``ws <= 0`` marks voxels behind the camera. A branch-free loop,
    so that it vectorises; the footprint loops then read the arrays.
    """
    a0, a1, a2, a3 = polys[v, 0, 0], polys[v, 0, 1], polys[v, 0, 2], polys[v, 0, 3]
    b0, b1, b2, b3 = polys[v, 1, 0], polys[v, 1, 1], polys[v, 1, 2], polys[v, 1, 3]
    c0, c1, c2, c3 = polys[v, 2, 0], polys[v, 2, 1], polys[v, 2, 2], polys[v, 2, 3]
    for iz in range(lo, hi):
        z = zs[iz]
        w = ((c3 * z + c2) * z + c1) * z + c0
        ws[iz] = w
        inv = 1.0 / w
        us[iz] = (((a3 * z + a2) * z + a1) * z + a0) * inv
        vs[iz] = (((b3 * z + b2) * z + b1) * z + b0) * inv


@numba.njit(inline="always", **_JIT)
def _taps(centre, half, n):
    """First and last pixel index (clipped to ``0..n-1``) that the box ``centre +- half`` touches."""
    lo = int(math.floor(centre - half + 0.5))
    hi = int(math.floor(centre + half + 0.5))
    if lo < 0:
        lo = 0
    if hi > n - 1:
        hi = n - 1
    return lo, hi


@numba.njit(inline="always", **_JIT)
def _overlap(centre, half, k):
    """Length of the box ``centre +- half`` inside pixel ``k`` (``[k - 0.5, k + 0.5]``)."""
    a = centre - half
    b = centre + half
    lo = k - 0.5 if k - 0.5 > a else a
    hi = k + 0.5 if k + 0.5 < b else b
    return hi - lo if hi > lo else 0.0


@numba.njit(inline="always", **_JIT)
def _box_weights(centre, half, n, out):
    """Fill ``out`` with the box's overlaps with pixels ``lo..hi`` (see :func:`_taps`); return lo, count."""
    lo, hi = _taps(centre, half, n)
    for k in range(lo, hi + 1):
        out[k - lo] = _overlap(centre, half, k)
    return lo, hi - lo + 1


@numba.njit(inline="always", **_JIT)
def _three_taps(centre, half):
    """Nearest pixel ``k`` and overlaps with ``k - 1, k, k + 1`` of a box with ``0.5 <= half <= 1``."""
    kf = math.floor(centre + 0.5)
    d = centre - kf
    left = half - 0.5 - d
    right = d + half - 0.5
    left = left if left > 0.0 else 0.0
    right = right if right > 0.0 else 0.0
    return int(kf), left, 2.0 * half - left - right, right


@numba.njit(inline="always", **_JIT)
def _bilinear(u, w, rows, cols):
    """Pixel ``(r0, c0)`` and fractions ``(a, b)`` of bilinear weights; ``inside`` if all 4 taps are."""
    c0f = math.floor(u)
    r0f = math.floor(w)
    c0 = int(c0f)
    r0 = int(r0f)
    inside = c0 >= 0 and r0 >= 0 and c0 + 1 < cols and r0 + 1 < rows
    return r0, c0, w - r0f, u - c0f, inside


@numba.njit(parallel=True, **_JIT)
def forward(vol, coeffs, geom, half_w, shapes, out):
    """Add the projections of ``vol`` (nx, ny, nz) in every view to ``out`` (threads, views, rows, cols).

    ``geom`` = (x0, y0, z0, h): centre of voxel (0, 0, 0) and the voxel size (mm). ``out[t]`` is the
    private accumulator of thread ``t``; the caller sums over the first axis.
    """
    nx, ny, nz = vol.shape
    nv = coeffs.shape[0]
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    for ix in numba.prange(nx):
        acc = out[numba.get_thread_id()]
        polys = np.empty((nv, 3, 4))
        us = np.empty(nz)
        vs = np.empty(nz)
        ws = np.empty(nz)
        zs = z0 + h * np.arange(nz)
        wu = np.empty(MAX_TAPS)
        wv = np.empty(MAX_TAPS)
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            lo, hi = _nonzero_range(column)
            if lo == hi:
                continue
            _column_polys(coeffs, x, y0 + iy * h, polys)
            for v in range(nv):
                hu = half_w[v, 0]
                hv = half_w[v, 1]
                rows = shapes[v, 0]
                cols = shapes[v, 1]
                img = acc[v]
                bilinear = hu == 0.5 and hv == 0.5
                three = hu <= 1.0 and hv <= 1.0
                scale = 1.0 / (4.0 * hu * hv)
                _project_column(polys, v, zs, us, vs, ws, lo, hi)
                for iz in range(lo, hi):
                    e = column[iz]
                    if e == 0.0:
                        continue
                    if ws[iz] <= 0.0:
                        continue
                    u = us[iz]
                    w = vs[iz]
                    if three and not bilinear:
                        c1, a0, a1, a2 = _three_taps(u, hu)
                        r1, b0, b1, b2 = _three_taps(w, hv)
                        if c1 >= 1 and r1 >= 1 and c1 + 1 < cols and r1 + 1 < rows:
                            es = e * scale
                            for dr, b in ((-1, b0), (0, b1), (1, b2)):
                                eb = es * b
                                img[r1 + dr, c1 - 1] += eb * a0
                                img[r1 + dr, c1] += eb * a1
                                img[r1 + dr, c1 + 1] += eb * a2
                            continue
                    if bilinear:
                        r0, c0, b, a, inside = _bilinear(u, w, rows, cols)
                        if inside:
                            eb = e * b
                            e1 = e - eb
                            img[r0, c0] += e1 - e1 * a
                            img[r0, c0 + 1] += e1 * a
                            img[r0 + 1, c0] += eb - eb * a
                            img[r0 + 1, c0 + 1] += eb * a
                            continue
                    c_lo, nc = _box_weights(u, hu, cols, wu)
                    r_lo, nr = _box_weights(w, hv, rows, wv)
                    for r in range(nr):
                        wr = wv[r] * scale * e
                        for c in range(nc):
                            img[r_lo + r, c_lo + c] += wr * wu[c]


@numba.njit(inline="always", **_JIT)
def _weighted_sums(im, va, u, w, hu, hv, rows, cols, need_den, wu, wv):
    """``(sum_i w_ij im_i, sum_i w_ij va_i)`` over the footprint of a voxel projected to ``(u, w)``."""
    n_sum = 0.0
    d_sum = 0.0
    if hu == 0.5 and hv == 0.5:
        r0, c0, b, a, inside = _bilinear(u, w, rows, cols)
        if inside:
            top = im[r0, c0] + a * (im[r0, c0 + 1] - im[r0, c0])
            bottom = im[r0 + 1, c0] + a * (im[r0 + 1, c0 + 1] - im[r0 + 1, c0])
            n_sum = top + b * (bottom - top)
            if need_den:
                top = va[r0, c0] + a * (va[r0, c0 + 1] - va[r0, c0])
                bottom = va[r0 + 1, c0] + a * (va[r0 + 1, c0 + 1] - va[r0 + 1, c0])
                d_sum = top + b * (bottom - top)
            return n_sum, d_sum
    elif hu <= 1.0 and hv <= 1.0:
        c1, a0, a1, a2 = _three_taps(u, hu)
        r1, b0, b1, b2 = _three_taps(w, hv)
        if c1 >= 1 and r1 >= 1 and c1 + 1 < cols and r1 + 1 < rows:
            for dr, bw in ((-1, b0), (0, b1), (1, b2)):
                r = r1 + dr
                n_sum += bw * (a0 * im[r, c1 - 1] + a1 * im[r, c1] + a2 * im[r, c1 + 1])
                if need_den:
                    d_sum += bw * (a0 * va[r, c1 - 1] + a1 * va[r, c1] + a2 * va[r, c1 + 1])
            scale = 1.0 / (4.0 * hu * hv)
            return n_sum * scale, d_sum * scale
    # general footprint, or one that crosses the image border
    c_lo, nc = _box_weights(u, hu, cols, wu)
    r_lo, nr = _box_weights(w, hv, rows, wv)
    for r in range(nr):
        row_n = 0.0
        row_d = 0.0
        for c in range(nc):
            row_n += wu[c] * im[r_lo + r, c_lo + c]
            if need_den:
                row_d += wu[c] * va[r_lo + r, c_lo + c]
        n_sum += wv[r] * row_n
        d_sum += wv[r] * row_d
    scale = 1.0 / (4.0 * hu * hv)
    return n_sum * scale, d_sum * scale


@numba.njit(parallel=True, **_JIT)
def gather_view(vol, coeffs, geom, half_w, shapes, img, valid, mode, mu, out):
    """:func:`gather` for one view (arrays of length 1) and modes BACK, MART, ADDITIVE: no buffers."""
    nx, ny, nz = vol.shape
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    hu = half_w[0, 0]
    hv = half_w[0, 1]
    rows = shapes[0, 0]
    cols = shapes[0, 1]
    im = img[0]
    va = valid[0]
    skip_zero = mode == MART
    need_den = mode == ADDITIVE
    for ix in numba.prange(nx):
        polys = np.empty((1, 3, 4))
        us = np.empty(nz)
        vs = np.empty(nz)
        ws = np.empty(nz)
        zs = z0 + h * np.arange(nz)
        wu = np.empty(MAX_TAPS)
        wv = np.empty(MAX_TAPS)
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            lo, hi = _nonzero_range(column) if skip_zero else (0, nz)
            if lo == hi:
                continue
            _column_polys(coeffs, x, y0 + iy * h, polys)
            target = out[ix, iy]
            _project_column(polys, 0, zs, us, vs, ws, lo, hi)
            for iz in range(lo, hi):
                e = column[iz]
                if skip_zero and e == 0.0:
                    continue
                if ws[iz] <= 0.0:
                    continue
                u = us[iz]
                w = vs[iz]
                n_sum, d_sum = _weighted_sums(im, va, u, w, hu, hv, rows, cols, need_den, wu, wv)
                if mode == BACK:
                    target[iz] += n_sum
                elif mode == MART:
                    column[iz] = e * math.exp(mu * n_sum)
                elif d_sum > 0.0:  # ADDITIVE
                    e = e + mu * n_sum / d_sum
                    column[iz] = e if e > 0.0 else 0.0


@numba.njit(parallel=True, **_JIT)
def gather(vol, coeffs, geom, half_w, shapes, img, valid, mode, mu, out):
    """Per voxel, weigh the pixels of every view and apply ``mode`` (module constants).

    ``img`` and ``valid`` are (views, rows, cols); ``valid`` (uint8) marks the pixels that count in the
    normalising sums ``sum w valid``. ``vol`` is read (and updated in place for MART, SMART, ADDITIVE);
    ``out`` receives BACK (accumulated) and MFG results.
    """
    nx, ny, nz = vol.shape
    nv = coeffs.shape[0]
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    skip_zero = mode == MART or mode == SMART
    need_den = mode == SMART or mode == ADDITIVE or mode == MFG
    for ix in numba.prange(nx):
        polys = np.empty((nv, 3, 4))
        us = np.empty(nz)
        vs = np.empty(nz)
        ws = np.empty(nz)
        zs = z0 + h * np.arange(nz)
        num = np.empty(nz)
        den = np.empty(nz)
        log_sum = np.empty(nz)
        prod = np.empty(nz)
        seen = np.empty(nz, dtype=np.int64)
        blank = np.empty(nz, dtype=np.uint8)
        wu = np.empty(MAX_TAPS)
        wv = np.empty(MAX_TAPS)
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            lo, hi = _nonzero_range(column) if skip_zero else (0, nz)
            if lo == hi:
                continue
            _column_polys(coeffs, x, y0 + iy * h, polys)
            num[:] = 0.0
            den[:] = 0.0
            log_sum[:] = 0.0
            prod[:] = 1.0
            seen[:] = 0
            blank[:] = 0
            for v in range(nv):
                hu = half_w[v, 0]
                hv = half_w[v, 1]
                rows = shapes[v, 0]
                cols = shapes[v, 1]
                im = img[v]
                va = valid[v]
                _project_column(polys, v, zs, us, vs, ws, lo, hi)
                for iz in range(lo, hi):
                    if (skip_zero and column[iz] == 0.0) or blank[iz]:
                        continue
                    if ws[iz] <= 0.0:
                        continue
                    u = us[iz]
                    w = vs[iz]
                    n_sum, d_sum = _weighted_sums(im, va, u, w, hu, hv, rows, cols, need_den, wu, wv)
                    if mode == MFG:
                        if d_sum > 0.0:  # a product, with its logarithm taken only when it gets extreme
                            seen[iz] += 1
                            if n_sum > 0.0:
                                prod[iz] *= n_sum
                                if prod[iz] < 1e-150 or prod[iz] > 1e150:
                                    log_sum[iz] += math.log(prod[iz])
                                    prod[iz] = 1.0
                            else:
                                blank[iz] = 1
                    else:
                        num[iz] += n_sum
                        den[iz] += d_sum
            for iz in range(nz):
                e = column[iz]
                if mode == BACK:
                    out[ix, iy, iz] += num[iz]
                elif mode == MART:
                    if e != 0.0:
                        column[iz] = e * math.exp(mu * num[iz])
                elif mode == SMART:
                    if e != 0.0 and den[iz] > 0.0:
                        column[iz] = e * math.exp(mu * num[iz] / den[iz])
                elif mode == ADDITIVE:
                    if den[iz] > 0.0:
                        e = e + mu * num[iz] / den[iz]
                        column[iz] = e if e > 0.0 else 0.0
                else:  # MFG: geometric mean over the views that see the voxel; 0 if any sees nothing
                    if seen[iz] > 0 and blank[iz] == 0:
                        out[ix, iy, iz] = math.exp((log_sum[iz] + math.log(prod[iz])) / seen[iz])
                    else:
                        out[ix, iy, iz] = 0.0


@numba.njit(parallel=True, **_JIT)
def weights(shape, coeffs, geom, half_w, shapes, count_only, indptr, pixel, weight):
    """Explicit weights of one view (``coeffs`` etc. of length 1), voxel-major (CSC of ``A``).

    With ``count_only`` it writes the number of taps of voxel ``j`` into ``indptr[j + 1]``; otherwise it
    fills ``pixel`` (flat index ``r * cols + c``) and ``weight`` from ``indptr[j]`` on.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    hu = half_w[0, 0]
    hv = half_w[0, 1]
    rows = shapes[0, 0]
    cols = shapes[0, 1]
    scale = 1.0 / (4.0 * hu * hv)
    for ix in numba.prange(nx):
        polys = np.empty((1, 3, 4))
        us = np.empty(nz)
        vs = np.empty(nz)
        ws = np.empty(nz)
        zs = z0 + h * np.arange(nz)
        x = x0 + ix * h
        for iy in range(ny):
            _column_polys(coeffs, x, y0 + iy * h, polys)
            _project_column(polys, 0, zs, us, vs, ws, 0, nz)
            for iz in range(nz):
                j = (ix * ny + iy) * nz + iz
                u = us[iz]
                w = vs[iz]
                n = 0
                k = indptr[j]
                if ws[iz] > 0.0:
                    c_lo, c_hi = _taps(u, hu, cols)
                    r_lo, r_hi = _taps(w, hv, rows)
                    for r in range(r_lo, r_hi + 1):
                        wr = _overlap(w, hv, r) * scale
                        for c in range(c_lo, c_hi + 1):
                            wt = wr * _overlap(u, hu, c)
                            if wt > 0.0:
                                if not count_only:
                                    pixel[k + n] = r * cols + c
                                    weight[k + n] = wt
                                n += 1
                if count_only:
                    indptr[j + 1] = n
