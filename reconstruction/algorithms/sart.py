"""SART (Andersen & Kak 1984) and SIRT: additive updates normalised by row and column sums.

With ``R_i = sum_j w_ij`` (row sum: the projection of a volume of ones) and ``C_j = sum_i w_ij`` over
the valid pixels considered::

    E_j <- max(0, E_j + mu * sum_i w_ij (I_i - p_i) / R_i / C_j)

SART applies it view by view in ``view_order`` (``i`` over one view's pixels, ``p`` recomputed per
view); SIRT applies it once per iteration with ``i`` over all views. Negative pixels are used as 0 (an
additive update handles zero measurements; they are real information here).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from reconstruction.projectors import kernels as K
from reconstruction.projectors.matrix_free import Projector


def row_sums(projector: Projector) -> np.ndarray:
    """``R_i`` of every pixel of every view (views, rows, cols) float32."""
    return projector.forward_stack(np.ones(projector.grid.shape, dtype=np.float32))


def normalised_residual(
    measured: np.ndarray, projected: np.ndarray, rows: np.ndarray, valid: np.ndarray
) -> np.ndarray:
    """``(I - p) / R`` on valid pixels with ``R > 0``, else 0 (float32)."""
    ok = valid.astype(bool) & (rows > 0)
    out = np.zeros_like(projected, dtype=np.float32)
    np.divide(np.clip(measured, 0.0, None) - projected, rows, out=out, where=ok)
    return out


def sart_sweep(
    projector: Projector,
    volume: np.ndarray,
    images: np.ndarray,
    valid: np.ndarray,
    rows: np.ndarray,
    relaxation: float,
    view_order: Sequence[int],
    on_view: Callable[[], None] | None = None,
) -> None:
    """One SART iteration over ``view_order``, updating ``volume`` in place."""
    for v in view_order:
        s = slice(v, v + 1)
        residual = normalised_residual(images[s], projector.forward_stack(volume, [v]), rows[s], valid[s])
        projector.gather(volume, residual, K.ADDITIVE, relaxation, views=[v], valid=valid[s])
        if on_view is not None:
            on_view()


def sirt_iteration(
    projector: Projector,
    volume: np.ndarray,
    images: np.ndarray,
    valid: np.ndarray,
    rows: np.ndarray,
    relaxation: float,
) -> None:
    """One SIRT update of ``volume`` in place."""
    residual = normalised_residual(images, projector.forward_stack(volume), rows, valid)
    projector.gather(volume, residual, K.ADDITIVE, relaxation, valid=valid)
