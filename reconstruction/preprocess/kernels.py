"""The per-frame steps as numba kernels: dark subtraction and per-pixel linearisation, fused.

``x = raw - dark`` then ``x (1 + c2 x + c3 x^2)`` (see :mod:`reconstruction.preprocess.response`), one
pass over each frame, parallel over image rows. With the linearity switched off ``c2 = c3 = 0``; with
the dark switched off ``dark = 0``. :func:`accumulate_corrected` does the same inside the streaming
average and adds the frame to its bin and the raw value to the ``fnv1a-pixel64`` checksum of
:mod:`reconstruction.averaging`, so the pipeline's checksum is unchanged by the correction.
"""

from __future__ import annotations

import numba
import numpy as np

from reconstruction.averaging import FNV_PRIME


@numba.njit(inline="always", cache=True)
def _corrected(raw, dark, c2, c3):  # pragma: no cover - compiled
    """One pixel: ``x (1 + c2 x + c3 x^2)`` with ``x = raw - dark`` (float32)."""
    x = np.float32(raw) - dark
    return x * (np.float32(1.0) + x * (c2 + x * c3))


@numba.njit(parallel=True, cache=True, nogil=True)
def correct_chunk(chunk, dark, c2, c3, out):  # pragma: no cover - compiled
    """``out[f] = (chunk[f] - dark) (1 + c2 (chunk[f] - dark) + c3 (chunk[f] - dark)^2)`` for every frame."""
    n, rows, cols = chunk.shape
    for r in numba.prange(rows):
        for f in range(n):
            for c in range(cols):
                out[f, r, c] = _corrected(chunk[f, r, c], dark[r, c], c2[r, c], c3[r, c])


@numba.njit(parallel=True, cache=True, nogil=True)
def accumulate_corrected(chunk, bins, dark, c2, c3, sums, hashes):  # pragma: no cover - compiled
    """Add each frame's corrected values to ``sums[bins[f]]`` (skip ``bins[f] < 0``); hash the raw values."""
    n, rows, cols = chunk.shape
    for r in numba.prange(rows):
        for f in range(n):
            b = bins[f]
            for c in range(cols):
                v = chunk[f, r, c]
                hashes[r, c] = (hashes[r, c] ^ numba.uint64(v)) * FNV_PRIME
                if b >= 0:
                    sums[b, r, c] += _corrected(v, dark[r, c], c2[r, c], c3[r, c])
