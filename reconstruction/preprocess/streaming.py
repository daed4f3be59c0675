"""Streaming mean and per-bin means of the frame stage's output, with the raw frames' checksum.

The same pass as :func:`reconstruction.averaging.stream_bin_means` (:func:`~reconstruction.averaging.stream_binned`:
chunks read while the previous one is summed, memory ``O(n_bins * rows * cols)``, the ``fnv1a-pixel64``
checksum of the raw values), with the chain's per-frame steps (dark + linearity) fused into its kernel. Without per-frame steps
it is ``stream_bin_means`` itself. The means are then finished by
:meth:`~reconstruction.preprocess.chain.CorrectionChain.image_stage`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from reconstruction.averaging import BinMeans, stream_bin_means, stream_binned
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
    if frames.ndim == 3 and chain.shape is not None and tuple(frames.shape[1:]) != chain.shape:
        raise ReconstructionInputError(
            f"frames are {tuple(frames.shape[1:])}, the calibration inputs are {chain.shape}"
        )
    maps = chain.frame_maps

    def kernel(chunk: np.ndarray, bins: np.ndarray, sums: np.ndarray, hashes: np.ndarray) -> None:
        accumulate_corrected(chunk, bins, *maps, sums, hashes)

    return stream_binned(frames, bin_index, n_bins, chunk_frames, kernel)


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
