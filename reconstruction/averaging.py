"""Streaming mean and per-bin mean images of a run's frames.

Frames are read in chunks of ``chunk_frames`` and never held as a stack: memory is
``O(n_bins * rows * cols)`` whatever the frame count. The sums are float64 (exact for 12-bit counts
up to 2^40 frames). A checksum of the raw frame bytes (BLAKE2b) is computed in the same pass, so the
provenance of a result names exactly the data it came from. While one chunk is being summed and
hashed in worker threads (numpy and hashlib release the GIL), the next is read from the file.
"""

from __future__ import annotations

import hashlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from reconstruction.errors import ReconstructionInputError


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
    """``blake2b:<hex>`` of the raw frame bytes in file order."""


def _accumulate(sums: np.ndarray, total: np.ndarray, chunk: np.ndarray, bins: np.ndarray) -> None:
    """Add each frame of ``chunk`` to the sum of its bin (frames with bin -1 are skipped)."""
    order = np.argsort(bins, kind="stable")
    sorted_bins = bins[order]
    starts = np.flatnonzero(np.r_[True, sorted_bins[1:] != sorted_bins[:-1]])
    ends = np.r_[starts[1:], sorted_bins.size]
    for start, end in zip(starts, ends, strict=True):
        b = sorted_bins[start]
        if b < 0:
            continue
        part = chunk[order[start:end]].sum(axis=0, dtype=np.float64)
        sums[b] += part
        total += part


def stream_bin_means(
    frames: Any, bin_index: np.ndarray | None = None, n_bins: int = 1, chunk_frames: int = 256
) -> BinMeans:
    """Mean and per-bin mean images of ``frames`` (an h5py dataset or array shaped (N, rows, cols)).

    ``bin_index`` gives each frame's bin (0..n_bins-1, or -1 to leave it out); ``None`` puts every
    frame in bin 0.
    """
    if frames.ndim != 3:
        raise ReconstructionInputError(f"frames must be shaped (N, rows, cols), got {frames.shape}")
    n, rows, cols = frames.shape
    bins = np.zeros(n, dtype=np.int64) if bin_index is None else np.asarray(bin_index, dtype=np.int64)
    if bins.shape != (n,):
        raise ReconstructionInputError(f"bin_index has {bins.shape[0]} entries for {n} frames")
    if bins.size and (bins.max() >= n_bins or bins.min() < -1):
        raise ReconstructionInputError(f"bin_index values must lie in -1..{n_bins - 1}")
    sums = np.zeros((n_bins, rows, cols), np.float64)
    total = np.zeros((rows, cols), np.float64)
    digest = hashlib.blake2b(digest_size=20)
    with ThreadPoolExecutor(max_workers=2) as pool:
        pending: list = []
        for start in range(0, n, chunk_frames):
            chunk = np.ascontiguousarray(frames[start : start + chunk_frames])
            for future in pending:
                future.result()
            pending = [
                pool.submit(digest.update, memoryview(chunk).cast("B")),
                pool.submit(_accumulate, sums, total, chunk, bins[start : start + chunk.shape[0]]),
            ]
        for future in pending:
            future.result()
    counts = np.bincount(bins[bins >= 0], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        bin_means = sums / counts[:, None, None]
    used = int(counts.sum())
    mean = total / used if used else np.full((rows, cols), np.nan)
    return BinMeans(mean, bin_means, counts, n, f"blake2b:{digest.hexdigest()}")
