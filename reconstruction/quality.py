"""Reconstruction quality against a known phantom (thesis 3)."""

from __future__ import annotations

import numpy as np

from reconstruction.errors import ReconstructionError


def quality(reconstructed: np.ndarray, truth: np.ndarray) -> float:
    """``Q = sum(Er Eg) / sqrt(sum(Er^2) sum(Eg^2))``: 1 for a perfect reconstruction (up to scale)."""
    er = np.asarray(reconstructed, dtype=np.float64)
    eg = np.asarray(truth, dtype=np.float64)
    if er.shape != eg.shape:
        raise ReconstructionError(f"quality: reconstructed shape {er.shape} differs from truth {eg.shape}")
    norm = np.sqrt(np.sum(er * er) * np.sum(eg * eg))
    if not np.isfinite(norm) or norm == 0:
        raise ReconstructionError("quality: a volume is all zero (or not finite); Q is undefined")
    return float(np.sum(er * eg) / norm)
