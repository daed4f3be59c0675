"""Numba kernels of the matrix-free projector (see :mod:`reconstruction.projectors.matrix_free` for the model).

Every kernel walks the volume voxel by voxel, in parallel over ``ix``. For one column ``(ix, iy)`` and
one view, :mod:`reconstruction.projectors.footprint_kernels` gives each voxel its projected centre and its own
footprint (half widths ``hu, hv``, amplitude ``A``, ``F = 1 / (4 hu hv)``); the weight of pixel ``i``
is ``w_ij = A * ov_u * ov_v``, the product of the box's overlaps with the pixel along u and v.
:func:`splat_column` (forward) and :func:`sums_column` (gathers) use the same overlaps (the closed
form's 3 x 3 pixels, or :func:`axis_weights` for wider footprints), and :func:`weights` the same
ones, so the operators are exact adjoints of each other. The per-voxel loops are functions of a
column, compiled once and shared by the kernels (numba-level inlining multiplies compile time); a
constant argument is passed as ``np.int64(k)``, since a literal one (``Literal[int](k)``) would compile
its callee once more.

Gather modes use either ``w_ij`` (BACK, SMART, ADDITIVE: sums that the update normalises itself) or the
footprint fractions ``w_ij / a_j = F * ov_u * ov_v`` that sum to 1 (MART, MFG: a weighted geometric
mean of the pixels' corrections, and the mean image value over the footprint).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from reconstruction.projectors.footprint_kernels import (
    JIT,
    MAX_TAPS,
    TAPS,
    axis_weights,
    column_polys,
    fast_exp,
    project_column,
    thread_buffers,
)

ONE = np.uint64(1)
TWO = np.uint64(2)

# Modes of :func:`gather`.
BACK = 0  # out += sum_v sum_i w_ij img_i
MART = 1  # vol *= exp(mu * sum_v sum_i (w_ij / a_j) img_i)        (zero voxels skipped)
SMART = 2  # vol *= exp(mu * sum w img / sum w valid)              (zero voxels skipped)
ADDITIVE = 3  # vol = max(0, vol + mu * sum w img / sum w valid)
MFG = 4  # out = geometric mean over seeing views of sum_i (w_ij / a_j) img_i

# How :func:`sums_column` forms the normalising sums ``sum w valid``.
NO_DEN = 0  # not needed
DEN_VALID = 1  # from the view's valid pixels
DEN_ALL_VALID = 2  # every pixel of the view is valid: from the overlaps alone

__all__ = [
    "ADDITIVE",
    "BACK",
    "MART",
    "MAX_TAPS",
    "MFG",
    "SMART",
    "forward",
    "gather",
    "gather_view",
    "mart_step",
    "weights",
]


@numba.njit(**JIT)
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


@numba.njit(**JIT)
def splat_column(img, column, cols, lo, hi, rows, n_cols, closed, taps):
    """Add ``E * A * ov_u * ov_v`` of every non-zero voxel ``lo..hi-1`` of ``column`` (its column
    buffers ``cols``, closed form or not) to ``img``."""
    amps = cols[7]
    if closed:
        first_c = cols[TAPS + 6]
        first_r = cols[TAPS + 7]
        ou0, ou1, ou2 = cols[TAPS], cols[TAPS + 1], cols[TAPS + 2]
        ov0, ov1, ov2 = cols[TAPS + 3], cols[TAPS + 4], cols[TAPS + 5]
        for i in range(np.uint64(hi - lo)):  # unsigned indices: no tests for negative ones
            iz = np.uint64(lo) + i
            e = column[iz]
            if e == 0.0:
                continue
            e *= amps[iz]
            c0 = np.uint64(np.int64(first_c[iz]))
            r0 = np.uint64(np.int64(first_r[iz]))
            c1, c2, r1, r2 = c0 + ONE, c0 + TWO, r0 + ONE, r0 + TWO
            u0 = e * ou0[iz]
            u1 = e * ou1[iz]
            u2 = e * ou2[iz]
            for r, ov in ((r0, ov0[iz]), (r1, ov1[iz]), (r2, ov2[iz])):
                img[r, c0] += ov * u0
                img[r, c1] += ov * u1
                img[r, c2] += ov * u2
        return
    wu = taps[0]
    wv = taps[1]
    ws = cols[2]
    for iz in range(lo, hi):
        e = column[iz]
        if e == 0.0 or ws[iz] <= 0.0:
            continue
        e *= amps[iz]
        c_lo, nc = axis_weights(cols[0, iz], cols[3, iz], cols[4, iz], n_cols, wu)
        r_lo, nr = axis_weights(cols[1, iz], cols[5, iz], cols[6, iz], rows, wv)
        for r in range(nr):
            er = wv[r] * e
            for c in range(nc):
                img[r_lo + r, c_lo + c] += er * wu[c]


@numba.njit(**JIT)
def sums_column(im, va, cols, lo, hi, rows, n_cols, need_den, closed, taps, sums):
    """``sums[0, iz] = sum ov_u ov_v im`` and (if ``need_den``) ``sums[1, iz] = sum ov_u ov_v va`` over
    the footprint of each voxel ``lo..hi-1`` (no amplitude; 0 behind the camera).

    ``need_den`` is :data:`NO_DEN`, :data:`DEN_VALID` (read ``va``) or :data:`DEN_ALL_VALID` (every pixel
    of the view is valid: ``sum ov_u ov_v`` from the overlaps alone, the same sum without reading ``va``).
    """
    num = sums[0]
    den = sums[1]
    read_va = need_den == DEN_VALID
    all_valid = need_den == DEN_ALL_VALID
    if closed:
        first_c = cols[TAPS + 6]
        first_r = cols[TAPS + 7]
        ou0, ou1, ou2 = cols[TAPS], cols[TAPS + 1], cols[TAPS + 2]
        ov0, ov1, ov2 = cols[TAPS + 3], cols[TAPS + 4], cols[TAPS + 5]
        for i in range(np.uint64(hi - lo)):  # unsigned indices: no tests for negative ones
            iz = np.uint64(lo) + i
            c0 = np.uint64(np.int64(first_c[iz]))
            r0 = np.uint64(np.int64(first_r[iz]))
            c1, c2, r1, r2 = c0 + ONE, c0 + TWO, r0 + ONE, r0 + TWO
            u0 = ou0[iz]
            u1 = ou1[iz]
            u2 = ou2[iz]
            n_sum = 0.0
            d_sum = 0.0
            for r, ov in ((r0, ov0[iz]), (r1, ov1[iz]), (r2, ov2[iz])):
                n_sum += ov * (u0 * im[r, c0] + u1 * im[r, c1] + u2 * im[r, c2])
                if read_va:
                    d_sum += ov * (u0 * va[r, c0] + u1 * va[r, c1] + u2 * va[r, c2])
            if all_valid:
                d_sum = (ov0[iz] + ov1[iz] + ov2[iz]) * (u0 + u1 + u2)
            num[iz] = n_sum
            den[iz] = d_sum
        return
    wu = taps[0]
    wv = taps[1]
    ws = cols[2]
    for iz in range(lo, hi):
        n_sum = 0.0
        d_sum = 0.0
        if ws[iz] > 0.0:
            c_lo, nc = axis_weights(cols[0, iz], cols[3, iz], cols[4, iz], n_cols, wu)
            r_lo, nr = axis_weights(cols[1, iz], cols[5, iz], cols[6, iz], rows, wv)
            col_w = 0.0  # sum of the column overlaps: the valid sum of a row when every pixel is valid
            if all_valid:
                for c in range(nc):
                    col_w += wu[c]
            for r in range(nr):
                row_n = 0.0
                row_d = 0.0
                for c in range(nc):
                    row_n += wu[c] * im[r_lo + r, c_lo + c]
                    if read_va:
                        row_d += wu[c] * va[r_lo + r, c_lo + c]
                n_sum += wv[r] * row_n
                d_sum += wv[r] * (col_w if all_valid else row_d)
        num[iz] = n_sum
        den[iz] = d_sum


@numba.njit(**JIT)
def _den_modes(valid, need_den):
    """Per view, how :func:`sums_column` forms the normalising sums: :data:`NO_DEN` when they are not
    needed, else :data:`DEN_ALL_VALID` for a view whose pixels are all valid, :data:`DEN_VALID` otherwise."""
    modes = np.zeros(valid.shape[0], dtype=np.int64)
    if need_den:
        for v in range(valid.shape[0]):
            modes[v] = DEN_ALL_VALID if valid[v].min() > 0 else DEN_VALID
    return modes


@numba.njit(**JIT)
def update_column(column, fracs, num, mu, lo, hi):
    """MART's update of voxels ``lo..hi-1``: ``E *= exp(mu * F * num)`` (vectorises)."""
    for i in range(np.uint64(hi - lo)):
        iz = np.uint64(lo) + i
        column[iz] = column[iz] * fast_exp(mu * fracs[iz] * num[iz])


@numba.njit(parallel=True, **JIT)
def forward(vol, coeffs, geom, shapes, out):
    """Add the projections of ``vol`` (nx, ny, nz) in every view to ``out`` (threads, views, rows, cols).

    ``geom`` = (x0, y0, z0, h): centre of voxel (0, 0, 0) and the voxel size (mm). ``out[t]`` is the
    private accumulator of thread ``t``; the caller sums over the first axis.
    """
    nx, ny, nz = vol.shape
    nv = coeffs.shape[0]
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    for ix in numba.prange(nx):
        acc = out[numba.get_thread_id()]
        polys, cb, taps, _ = thread_buffers(nv, nz)
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            lo, hi = _nonzero_range(column)
            if lo == hi:
                continue
            column_polys(coeffs, x, y0 + iy * h, polys)
            for v in range(nv):
                rows = shapes[v, 0]
                cols = shapes[v, 1]
                closed = project_column(polys, v, z0, h, lo, hi, rows, cols, cb)
                splat_column(acc[v], column, cb, lo, hi, rows, cols, closed, taps)


@numba.njit(parallel=True, **JIT)
def gather_view(vol, coeffs, geom, shapes, img, valid, mode, mu, out):
    """:func:`gather` for one view (arrays of length 1) and modes BACK, MART, ADDITIVE: no buffers."""
    nx, ny, nz = vol.shape
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    rows = shapes[0, 0]
    cols = shapes[0, 1]
    im = img[0]
    va = valid[0]
    skip_zero = mode == MART
    den_mode = _den_modes(valid, mode == ADDITIVE)[0]
    for ix in numba.prange(nx):
        polys, cb, taps, sums = thread_buffers(np.int64(1), nz)
        amps = cb[7]
        fracs = cb[8]
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            lo, hi = _nonzero_range(column) if skip_zero else (0, nz)
            if lo == hi:
                continue
            column_polys(coeffs, x, y0 + iy * h, polys)
            target = out[ix, iy]
            closed = project_column(polys, np.int64(0), z0, h, lo, hi, rows, cols, cb)
            sums_column(im, va, cb, lo, hi, rows, cols, den_mode, closed, taps, sums)
            for iz in range(lo, hi):
                e = column[iz]
                if skip_zero and e == 0.0:
                    continue
                n_sum = sums[0, iz]
                d_sum = sums[1, iz]
                if mode == BACK:
                    target[iz] += amps[iz] * n_sum
                elif mode == MART:
                    column[iz] = e * math.exp(mu * fracs[iz] * n_sum)
                elif d_sum > 0.0:  # ADDITIVE: the amplitude cancels in the ratio
                    e = e + mu * n_sum / d_sum
                    column[iz] = e if e > 0.0 else 0.0


@numba.njit(parallel=True, **JIT)
def mart_step(vol, coeffs, geom, shapes, correction, mu, view_in, view_out, out):
    """One block-MART view update fused with the next view's forward projection.

    ``correction`` (rows, cols) holds ``ln(I / p)`` of view ``view_in`` (0 where a pixel carries
    none); every non-zero voxel becomes ``E * exp(mu * sum_i (w_ij / a_j) correction_i)`` and is then
    splatted into ``out[thread]`` (threads, rows, cols), the projection of view ``view_out`` (skipped
    when ``view_out < 0``).
    """
    nx, ny, nz = vol.shape
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    rows_in = shapes[view_in, 0]
    cols_in = shapes[view_in, 1]
    project = view_out >= 0
    vo = view_out if project else view_in
    rows_out = shapes[vo, 0]
    cols_out = shapes[vo, 1]
    no_valid = np.zeros((1, 1), dtype=np.uint8)  # not read: no normalising sums
    for ix in numba.prange(nx):
        img = out[numba.get_thread_id()]
        polys, cb, taps, sums = thread_buffers(np.int64(1), nz)
        fracs = cb[8]
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            lo, hi = _nonzero_range(column)
            if lo == hi:
                continue
            column_polys(coeffs[view_in : view_in + 1], x, y0 + iy * h, polys)
            closed = project_column(polys, np.int64(0), z0, h, lo, hi, rows_in, cols_in, cb)
            sums_column(
                correction, no_valid, cb, lo, hi, rows_in, cols_in, np.int64(NO_DEN), closed, taps, sums
            )
            num = sums[0]
            update_column(column, fracs, num, mu, lo, hi)
            if not project:
                continue
            column_polys(coeffs[vo : vo + 1], x, y0 + iy * h, polys)  # the two views only
            closed = project_column(polys, np.int64(0), z0, h, lo, hi, rows_out, cols_out, cb)
            splat_column(img, column, cb, lo, hi, rows_out, cols_out, closed, taps)


@numba.njit(parallel=True, **JIT)
def gather(vol, coeffs, geom, shapes, img, valid, mode, mu, out):
    """Per voxel, weigh the pixels of every view and apply ``mode`` (module constants).

    ``img`` and ``valid`` are (views, rows, cols); ``valid`` (uint8) marks the pixels that count in the
    normalising sums ``sum w valid``. ``vol`` is read (and updated in place for MART, SMART, ADDITIVE);
    ``out`` receives BACK (accumulated) and MFG results.
    """
    nx, ny, nz = vol.shape
    nv = coeffs.shape[0]
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    skip_zero = mode == MART or mode == SMART
    den_modes = _den_modes(valid, mode == SMART or mode == ADDITIVE or mode == MFG)
    for ix in numba.prange(nx):
        polys, cb, taps, sums = thread_buffers(nv, nz)
        amps = cb[7]
        fracs = cb[8]
        num = np.empty(nz)
        den = np.empty(nz)
        log_sum = np.empty(nz)
        prod = np.empty(nz)
        seen = np.empty(nz, dtype=np.int64)
        blank = np.empty(nz, dtype=np.uint8)
        x = x0 + ix * h
        for iy in range(ny):
            column = vol[ix, iy]
            lo, hi = _nonzero_range(column) if skip_zero else (0, nz)
            if lo == hi:
                continue
            column_polys(coeffs, x, y0 + iy * h, polys)
            num[:] = 0.0
            den[:] = 0.0
            log_sum[:] = 0.0
            prod[:] = 1.0
            seen[:] = 0
            blank[:] = 0
            for v in range(nv):
                rows = shapes[v, 0]
                cols = shapes[v, 1]
                im = img[v]
                va = valid[v]
                closed = project_column(polys, v, z0, h, lo, hi, rows, cols, cb)
                sums_column(im, va, cb, lo, hi, rows, cols, den_modes[v], closed, taps, sums)
                for i in range(np.uint64(hi - lo)):  # unsigned: no tests for negative indices
                    iz = np.uint64(lo) + i
                    if (skip_zero and column[iz] == 0.0) or blank[iz]:
                        continue
                    n_sum = sums[0, iz]
                    d_sum = sums[1, iz]
                    if mode == MFG:
                        if d_sum > 0.0:  # a product, with its logarithm taken only when it gets extreme
                            seen[iz] += 1
                            if n_sum > 0.0:
                                prod[iz] *= fracs[iz] * n_sum
                                if prod[iz] < 1e-150 or prod[iz] > 1e150:
                                    log_sum[iz] += math.log(prod[iz])
                                    prod[iz] = 1.0
                            else:
                                blank[iz] = 1
                    elif mode == MART:
                        num[iz] += fracs[iz] * n_sum
                    else:
                        num[iz] += amps[iz] * n_sum
                        den[iz] += amps[iz] * d_sum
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


@numba.njit(parallel=True, **JIT)
def weights(shape, coeffs, geom, shapes, fractions, count_only, indptr, pixel, weight):
    """Explicit weights of one view (``coeffs`` etc. of length 1), voxel-major (CSC of ``A``): ``w_ij``,
    or with ``fractions`` the footprint fractions ``w_ij / a_j``.

    With ``count_only`` it writes the number of taps of voxel ``j`` into ``indptr[j + 1]``; otherwise it
    fills ``pixel`` (flat index ``r * cols + c``) and ``weight`` from ``indptr[j]`` on.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    x0, y0, z0, h = geom[0], geom[1], geom[2], geom[3]
    rows = shapes[0, 0]
    cols = shapes[0, 1]
    for ix in numba.prange(nx):
        polys, cb, taps, _ = thread_buffers(np.int64(1), nz)
        ws = cb[2]
        amps = cb[7]
        fracs = cb[8]
        wu = taps[0]
        wv = taps[1]
        x = x0 + ix * h
        for iy in range(ny):
            column_polys(coeffs, x, y0 + iy * h, polys)
            closed = project_column(polys, np.int64(0), z0, h, np.int64(0), nz, rows, cols, cb)
            for iz in range(nz):
                j = (ix * ny + iy) * nz + iz
                n = 0
                k = indptr[j]
                if closed or ws[iz] > 0.0:
                    if closed:
                        c_lo, nc = int(cb[TAPS + 6, iz]), 3
                        r_lo, nr = int(cb[TAPS + 7, iz]), 3
                        for t in range(3):
                            wu[t] = cb[TAPS + t, iz]
                            wv[t] = cb[TAPS + 3 + t, iz]
                    else:
                        c_lo, nc = axis_weights(cb[0, iz], cb[3, iz], cb[4, iz], cols, wu)
                        r_lo, nr = axis_weights(cb[1, iz], cb[5, iz], cb[6, iz], rows, wv)
                    scale = fracs[iz] if fractions else amps[iz]
                    for r in range(nr):
                        for c in range(nc):
                            wt = scale * wv[r] * wu[c]
                            if wt > 0.0:
                                if not count_only:
                                    pixel[k + n] = (r_lo + r) * cols + c_lo + c
                                    weight[k + n] = wt
                                n += 1
                if count_only:
                    indptr[j + 1] = n
