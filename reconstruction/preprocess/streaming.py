"""Streaming mean and per-bin means of the frame stage's output, with the raw frames' checksum.

The same pass as :func:`reconstruction.averaging.stream_bin_means` (chunks read while the previous one
is summed, memory ``O(n_bins * rows * cols)``, the ``fnv1a-pixel64`` checksum of the raw values), with
the chain's per-frame steps (dark + linearity) fused into the summing kernel. Without per-frame steps
it is ``stream_bin_means`` itself. The means are then finished by
:meth:`~reconstruction.preprocess.chain.CorrectionChain.image_stage`.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from reconstruction.averaging import FNV_OFFSET, BinMeans, _digest, stream_bin_means
from reconstruction.errors import ReconstructionInputError
from reconstruction.preprocess.chain import CorrectedImages, CorrectionChain
from reconstruction.preprocess.kernels import accumulate_corrected


def stream_corrected_means(
    frames: Any,
    chain: CorrectionChain,
    bin_index: np.ndarray | None = None,
    n_bins: int = 1,
    chunk_frames: int = 256,
) -> BinMeans:
    """Means of ``chain.frame_stage(frames)`` overall and per bin (arguments as ``stream_bin_means``)."""
    if not chain.frame_steps:
        return stream_bin_means(frames, bin_index, n_bins, chunk_frames)
    if frames.ndim != 3:
        raise ReconstructionInputError(f"frames must be shaped (N, rows, cols), got {frames.shape}")
    n, rows, cols = frames.shape
    if chain.shape is not None and (rows, cols) != chain.shape:
        raise ReconstructionInputError(f"frames are {(rows, cols)}, the calibration inputs are {chain.shape}")
    bins = np.zeros(n, dtype=np.int64) if bin_index is None else np.asarray(bin_index, dtype=np.int64)
    if bins.shape != (n,):
        raise ReconstructionInputError(f"bin_index has {bins.shape[0]} entries for {n} frames")
    if bins.size and (bins.max() >= n_bins or bins.min() < -1):
        raise ReconstructionInputError(f"bin_index values must lie in -1..{n_bins - 1}")
    sums = np.zeros((n_bins, rows, cols), np.float64)
    hashes = np.full((rows, cols), FNV_OFFSET, np.uint64)
    maps = chain.frame_maps
    with ThreadPoolExecutor(max_workers=1) as worker:  # sum chunk i while chunk i+1 is read
        pending = None
        for start in range(0, n, chunk_frames):
            chunk = np.ascontiguousarray(frames[start : start + chunk_frames], dtype=np.uint16)
            if pending is not None:
                pending.result()
            pending = worker.submit(
                accumulate_corrected, chunk, bins[start : start + chunk.shape[0]], *maps, sums, hashes
            )
        if pending is not None:
            pending.result()
    counts = np.bincount(bins[bins >= 0], minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        bin_means = sums / counts[:, None, None]
    used = int(counts.sum())
    mean = sums.sum(axis=0) / used if used else np.full((rows, cols), np.nan)
    return BinMeans(mean, bin_means, counts, n, _digest(hashes))


def corrected_bin_images(
    frames: Any,
    chain: CorrectionChain,
    bin_index: np.ndarray | None = None,
    n_bins: int = 1,
    chunk_frames: int = 256,
) -> tuple[CorrectedImages, BinMeans]:
    """Fully corrected per-bin mean images ``(n_bins, rows', cols')`` and the raw pass's :class:`BinMeans`.

    Empty bins stay NaN (the clip leaves NaN as it is).
    """
    means = stream_corrected_means(frames, chain, bin_index, n_bins, chunk_frames)
    return chain.image_stage(means.bin_means), means
