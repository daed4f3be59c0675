"""MART, the multiplicative algebraic reconstruction technique (thesis 2.1.3), in two forms.

Block MART (what :func:`reconstruction.reconstruct` runs): one view at a time, in ``view_order``, every
voxel of the view is updated at once from the view's current projection ``p = A_v E``::

    E_j <- E_j * exp(mu * sum_{i in view} (w_ij / a_j) * ln(I_i / p_i))

``a_j`` is the voxel's projected area, the sum of its weights over the whole footprint
(:mod:`reconstruction.projectors.matrix_free`), so this is a weighted geometric mean of the per-pixel corrections
``(I_i / p_i)^mu``. Each view's update is fused with the next view's forward projection
(:meth:`Projector.mart_step`): one pass over the volume per view. Views are processed one after
the other, so a bad view processed last leaves the strongest imprint (the thesis's order effect).

Pixel MART (:func:`pixel_mart`, the thesis's formula, kept as a slow reference): pixel after pixel,
``E_j <- E_j (I_i / sum_j w_ij E_j)^(mu f_ij)`` with ``f_ij = w_ij / a_j <= 1`` the fraction of the
voxel's light in pixel ``i``. It needs the explicit weights, so only tiny grids.

Pixels that are masked, or whose measured value is ``<= 0`` (noise after background subtraction),
carry no correction: a logarithm of zero would blank the pixel's whole line of sight.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from reconstruction.projectors.matrix_free import Projector


def log_ratio(measured: np.ndarray, projected: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``ln(I / p)`` where the pixel is valid and both are positive, else 0 (float32)."""
    ok = valid.astype(bool) & (projected > 0) & (measured > 0)
    ratio = np.ones_like(projected, dtype=np.float32)
    np.divide(measured, projected, out=ratio, where=ok)
    return np.log(ratio, out=ratio)


def mart_sweep(
    projector: Projector,
    volume: np.ndarray,
    images: np.ndarray,
    valid: np.ndarray,
    relaxation: float,
    view_order: Sequence[int],
    on_view: Callable[[], None] | None = None,
) -> None:
    """One block-MART iteration over ``view_order``, updating ``volume`` in place."""
    order = [int(v) for v in view_order]
    projected = projector.forward_stack(volume, order[:1])[0]
    for k, v in enumerate(order):
        correction = log_ratio(images[v], projected, valid[v])
        projected = projector.mart_step(
            volume, correction, relaxation, v, order[k + 1] if k + 1 < len(order) else None
        )
        if on_view is not None:
            on_view()


def pixel_mart(
    projector: Projector,
    volume: np.ndarray,
    images: np.ndarray,
    valid: np.ndarray,
    relaxation: float,
    view_order: Sequence[int],
    iterations: int = 1,
) -> np.ndarray:
    """The thesis's pixel-by-pixel MART from ``volume`` (not changed); returns the result (float64).

    Slow reference for tests on tiny grids: it builds each view's explicit weight matrix.
    """
    e = np.asarray(volume, dtype=np.float64).ravel().copy()
    matrices = {v: projector.matrix(v, fractions=True) for v in set(view_order)}
    areas = {v: projector.matrix(v) for v in set(view_order)}  # for the projections
    for _ in range(iterations):
        for v in view_order:
            a, full = matrices[v], areas[v]
            rows, cols = projector.shapes[v]
            measured = images[v, :rows, :cols].ravel()
            ok = valid[v, :rows, :cols].ravel().astype(bool)
            for i in np.flatnonzero(ok & (measured > 0)):
                lo, hi = a.indptr[i], a.indptr[i + 1]
                voxels, f = a.indices[lo:hi], a.data[lo:hi].astype(np.float64)
                p = float(full.data[lo:hi].astype(np.float64) @ e[voxels])
                if p > 0:
                    e[voxels] *= (measured[i] / p) ** (relaxation * f)
    return e.reshape(projector.grid.shape)
