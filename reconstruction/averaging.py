"""Streaming mean and per-bin mean images of a run's frames, with the input checksum in the same pass.

Frames are read in chunks of ``chunk_frames`` and never held as a stack: memory is
``O(n_bins * rows * cols)`` whatever the frame count. Sums are float64 (exact for 12-bit counts up
to 2^40 frames). One numba kernel, parallel over image rows, adds each frame to its bin and folds it
into the checksum, so averaging runs at close to the file's read rate; an h5py dataset is read with
``read_direct`` into two preallocated buffers, and the kernel sums one while the next chunk is read.

Checksum (``fnv1a-pixel64``): for every pixel, ``h = 0xcbf29ce484222325``, then for each frame in file
order ``h = (h XOR value) * 0x100000001b3 mod 2^64`` (FNV-1a over the pixel's time series); the digest is
BLAKE2b-160 of the ``(rows, cols)`` array of ``h`` as little-endian uint64 bytes. It depends on every
value, its pixel and its frame order, not on the chunking; :func:`frames_checksum` recomputes it.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from reconstruction.errors import ReconstructionInputError

FNV_OFFSET = np.uint64(0xCBF29CE484222325)
FNV_PRIME = np.uint64(0x100000001B3)


@dataclass(frozen=True)
class BinMeans:
    """Mean image of all frames used, and of each bin."""

    mean: np.ndarray
    """(rows, cols) float64 mean of the frames with a bin (all frames when no bins were given)."""
    bin_means: np.ndarray
    """(n_bins, rows, cols) float64; NaN for an empty bin."""
    counts: np.ndarray
    """(n_bins,) frames in each bin."""
    frames_read: int
    checksum: str
    """``fnv1a-pixel64:<hex>`` of every frame read (see the module docstring)."""


@numba.njit(parallel=True, cache=True, nogil=True)
def _accumulate(chunk, bins, sums, hashes):  # pragma: no cover - compiled
    n, rows, cols = chunk.shape
    for r in numba.prange(rows):
        for f in range(n):
            b = bins[f]
            for c in range(cols):
                v = chunk[f, r, c]
                hashes[r, c] = (hashes[r, c] ^ numba.uint64(v)) * FNV_PRIME
                if b >= 0:
                    sums[b, r, c] += v


def _digest(hashes: np.ndarray) -> str:
    return "fnv1a-pixel64:" + hashlib.blake2b(hashes.astype("<u8").tobytes(), digest_size=20).hexdigest()


Kernel = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
"""``kernel(chunk (n, rows, cols) uint16, bins (n,), sums (n_bins, rows, cols), hashes (rows, cols))``:
adds each frame to its bin's sum and folds its raw values into the checksum, in place."""


def stream_binned(
    frames: Any, bin_index: np.ndarray | None, n_bins: int, chunk_frames: int, kernel: Kernel
) -> BinMeans:
    """The streaming pass shared by every binned average: checks, double-buffered reads, ``kernel``
    summing one chunk while the next is read, then the means and the checksum."""
    if frames.ndim != 3:
        raise ReconstructionInputError(f"frames must be shaped (N, rows, cols), got {frames.shape}")
    n, rows, cols = frames.shape
    bins = np.zeros(n, dtype=np.int64) if bin_index is None else np.asarray(bin_index, dtype=np.int64)
    if bins.shape != (n,):
        raise ReconstructionInputError(f"bin_index has {bins.shape[0]} entries for {n} frames")
    if bins.size and (bins.max() >= n_bins or bins.min() < -1):
        raise ReconstructionInputError(f"bin_index values must lie in -1..{n_bins - 1}")
    sums = np.zeros((n_bins, rows, cols), np.float64)
    hashes = np.full((rows, cols), FNV_OFFSET, np.uint64)
    direct = hasattr(frames, "read_direct") and frames.dtype == np.uint16
    # two preallocated buffers: the file is read into one while the kernel sums the other
    buffers = [
        np.empty((min(chunk_frames, n), rows, cols), np.uint16) for _ in range(2 if n > chunk_frames else 1)
    ]
    with ThreadPoolExecutor(max_workers=1) as worker:  # sum chunk i while chunk i+1 is read
        pending = None
        for i, start in enumerate(range(0, n, chunk_frames)):
            stop = min(n, start + chunk_frames)
            buf = buffers[i % len(buffers)][: stop - start]
            if direct:
                frames.read_direct(buf, np.s_[start:stop], np.s_[0 : stop - start])
            else:
                buf[...] = frames[start:stop]
            if pending is not None:
                pending.result()
            pending = worker.submit(kernel, buf, bins[start:stop], sums, hashes)
        if pending is not None:
            pending.result()
    counts = np.bincount(bins[bins >= 0], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        bin_means = sums / counts[:, None, None]
    used = int(counts.sum())
    mean = sums.sum(axis=0) / used if used else np.full((rows, cols), np.nan)
    return BinMeans(mean, bin_means, counts, n, _digest(hashes))


def stream_bin_means(
    frames: Any, bin_index: np.ndarray | None = None, n_bins: int = 1, chunk_frames: int = 256
) -> BinMeans:
    """Mean and per-bin mean images of ``frames`` (an h5py dataset or array shaped (N, rows, cols)).

    ``bin_index`` gives each frame's bin (0..n_bins-1, or -1 to leave it out); ``None`` puts every
    frame in bin 0.
    """
    return stream_binned(frames, bin_index, n_bins, chunk_frames, _accumulate)


def frames_checksum(frames: np.ndarray) -> str:
    """The ``fnv1a-pixel64`` checksum of a (N, rows, cols) uint16 stack, in plain numpy (reference)."""
    frames = np.asarray(frames, dtype=np.uint16)
    h = np.full(frames.shape[1:], FNV_OFFSET, np.uint64)
    with np.errstate(over="ignore"):
        for frame in frames:
            h = (h ^ frame.astype(np.uint64)) * FNV_PRIME
    return _digest(h)
