"""Numba kernels of the matrix-free projector (see :mod:`reconstruction.projector` for the model).

Every kernel walks the volume voxel by voxel, in parallel over ``ix``. For one column ``(ix, iy)`` and
one view the rational camera map reduces to three cubics in z (``U(z), V(z), W(z)``); their
coefficients are computed once per column and evaluated by Horner's rule along the column, so a voxel
costs nine multiply-adds and a division per view before its footprint weights.

The footprint of a voxel in a view is a separable box of ``2 * half_w[view, 0]`` by
``2 * half_w[view, 1]`` pixels centred on the projected voxel centre; the weight of a pixel is the
fraction of the box that falls inside it. Forward and back projection share :func:`_taps` and
:func:`_overlap`, so they are exact adjoints.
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
def _project(polys, v, z):
    """``(u, v, ok)`` of the voxel at depth ``z`` in view ``v``; ok is False behind the camera."""
    pu = ((polys[v, 0, 3] * z + polys[v, 0, 2]) * z + polys[v, 0, 1]) * z + polys[v, 0, 0]
    pv = ((polys[v, 1, 3] * z + polys[v, 1, 2]) * z + polys[v, 1, 1]) * z + polys[v, 1, 0]
    pw = ((polys[v, 2, 3] * z + polys[v, 2, 2]) * z + polys[v, 2, 1]) * z + polys[v, 2, 0]
    if pw <= 0.0:
        return 0.0, 0.0, False
    inv = 1.0 / pw
    return pu * inv, pv * inv, True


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
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            if not np.any(column):
                continue
            _column_polys(coeffs, x, y0 + iy * h, polys)
            for v in range(nv):
                hu = half_w[v, 0]
                hv = half_w[v, 1]
                rows = shapes[v, 0]
                cols = shapes[v, 1]
                img = acc[v]
                bilinear = hu == 0.5 and hv == 0.5
                scale = 1.0 / (4.0 * hu * hv)
                for iz in range(nz):
                    e = column[iz]
                    if e == 0.0:
                        continue
                    u, w, ok = _project(polys, v, z0 + iz * h)
                    if not ok:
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
                    c_lo, c_hi = _taps(u, hu, cols)
                    r_lo, r_hi = _taps(w, hv, rows)
                    for r in range(r_lo, r_hi + 1):
                        wr = _overlap(w, hv, r) * scale * e
                        for c in range(c_lo, c_hi + 1):
                            img[r, c] += wr * _overlap(u, hu, c)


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
        num = np.empty(nz)
        den = np.empty(nz)
        log_sum = np.empty(nz)
        seen = np.empty(nz, dtype=np.int64)
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            if skip_zero and not np.any(column):
                continue
            _column_polys(coeffs, x, y0 + iy * h, polys)
            num[:] = 0.0
            den[:] = 0.0
            log_sum[:] = 0.0
            seen[:] = 0
            for v in range(nv):
                hu = half_w[v, 0]
                hv = half_w[v, 1]
                rows = shapes[v, 0]
                cols = shapes[v, 1]
                im = img[v]
                va = valid[v]
                bilinear = hu == 0.5 and hv == 0.5
                scale = 1.0 / (4.0 * hu * hv)
                for iz in range(nz):
                    if skip_zero and column[iz] == 0.0:
                        continue
                    u, w, ok = _project(polys, v, z0 + iz * h)
                    if not ok:
                        continue
                    n_sum = 0.0
                    d_sum = 0.0
                    r0, c0, b, a, inside = _bilinear(u, w, rows, cols)
                    if bilinear and inside:
                        w00 = (1.0 - a) * (1.0 - b)
                        w01 = a * (1.0 - b)
                        w10 = (1.0 - a) * b
                        w11 = a * b
                        n_sum = (w00 * im[r0, c0] + w01 * im[r0, c0 + 1]
                                 + w10 * im[r0 + 1, c0] + w11 * im[r0 + 1, c0 + 1])
                        if need_den:
                            d_sum = (w00 * va[r0, c0] + w01 * va[r0, c0 + 1]
                                     + w10 * va[r0 + 1, c0] + w11 * va[r0 + 1, c0 + 1])
                    else:
                        c_lo, c_hi = _taps(u, hu, cols)
                        r_lo, r_hi = _taps(w, hv, rows)
                        for r in range(r_lo, r_hi + 1):
                            wr = _overlap(w, hv, r) * scale
                            for c in range(c_lo, c_hi + 1):
                                wt = wr * _overlap(u, hu, c)
                                n_sum += wt * im[r, c]
                                d_sum += wt * va[r, c]
                    if mode == MFG:
                        if d_sum > 0.0:
                            seen[iz] += 1
                            log_sum[iz] += math.log(n_sum) if n_sum > 0.0 else -math.inf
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
                    if seen[iz] > 0 and log_sum[iz] > -math.inf:
                        out[ix, iy, iz] = math.exp(log_sum[iz] / seen[iz])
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
        x = x0 + ix * h
        for iy in range(ny):
            _column_polys(coeffs, x, y0 + iy * h, polys)
            for iz in range(nz):
                j = (ix * ny + iy) * nz + iz
                u, w, ok = _project(polys, 0, z0 + iz * h)
                n = 0
                k = indptr[j]
                if ok:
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
