"""``reconstruct``: images + cameras + grid -> emission volume, by MART, SMART, SART or SIRT.

Definitions of the updates are in :mod:`reconstruction.algorithms.mart`, :mod:`reconstruction.algorithms.smart` and
:mod:`reconstruction.algorithms.sart`; first guesses in :mod:`reconstruction.algorithms.first_guess`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

import numpy as np
from tqdm.auto import tqdm

from reconstruction.algorithms.first_guess import carrying_the_images_light, mfg, skip_faint, uniform
from reconstruction.algorithms.mart import mart_sweep
from reconstruction.algorithms.registry import METHOD_NAMES, METHODS
from reconstruction.algorithms.sart import row_sums, sart_sweep, sirt_iteration
from reconstruction.algorithms.smart import smart_iteration
from reconstruction.cameras.base import Camera
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.projectors.matrix_free import Projector

log = logging.getLogger(__name__)

FIRST_GUESSES = ("mfg", "uniform")
ADDITIVE_METHODS = ("sart", "sirt")  # they start from a guess whose projections carry the images' light
MAX_RELAXATION = 2.0


def reconstruct(
    images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    grid: Grid,
    method: str = "mart",
    iterations: int = 5,
    relaxation: float = 1.0,
    first_guess: str = "mfg",
    view_order: Sequence[int] | None = None,
    mask: Sequence[np.ndarray] | None = None,
    progress: bool = True,
    on_iteration: Callable[[int, np.ndarray], None] | None = None,
    skip_below: float = 0.0,
) -> np.ndarray:
    """Reconstruct the emission volume (float32, ``grid.shape``, indexed ``[ix, iy, iz]``).

    - ``images``: one (rows, cols) image per camera, same order as ``cameras``.
    - ``method``: ``mart`` (block MART, view by view), ``smart``, ``sart`` (view by view), ``sirt``.
    - ``iterations`` >= 0 sweeps after the first guess; ``relaxation`` mu in (0, 2].
    - ``first_guess``: ``mfg`` (multiplicative first guess) or ``uniform``; for SART and SIRT the guess
      is scaled so that its projections carry the images' total light (``first_guess`` module).
    - ``view_order``: indices of the views in the order MART/SART process them (default 0..N-1);
      SMART and SIRT use all views at once and ignore it.
    - ``mask``: optional boolean image per camera, True where a pixel counts.
    - ``progress``: show a tqdm progress bar.
    - ``on_iteration(done, volume)``: called after each iteration with the number done and the volume
      (updated in place afterwards: copy it to keep it), e.g. to keep intermediate states of one run.
    - ``skip_below``: first-guess voxels below this fraction of the first guess's maximum start at zero
      (MART and SMART then skip them for good): 0 (default) keeps all; see docs/reconstruction.md for
      its measured effect on speed and Q.
    """
    if method not in METHODS:
        raise ReconstructionError(f"method = {method!r}: must be one of {', '.join(METHOD_NAMES)}")
    if first_guess not in FIRST_GUESSES:
        raise ReconstructionError(f"first_guess = {first_guess!r}: must be one of {', '.join(FIRST_GUESSES)}")
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 0:
        raise ReconstructionError(f"iterations = {iterations!r}: must be an integer >= 0")
    if not (np.isfinite(relaxation) and 0 < relaxation <= MAX_RELAXATION):
        raise ReconstructionError(f"relaxation = {relaxation!r}: must be in (0, {MAX_RELAXATION}]")
    if not (np.isfinite(skip_below) and 0 <= skip_below < 1):
        raise ReconstructionError(f"skip_below = {skip_below!r}: must be in [0, 1)")
    cameras = list(cameras)
    if len(images) != len(cameras):
        raise ReconstructionError(f"got {len(images)} images for {len(cameras)} cameras: one per camera")
    projector = Projector(cameras, grid, mask)
    stack = projector.stack(images)
    order = _view_order(view_order, projector.n_views)
    positive = projector.valid & (stack > 0)
    if not positive.any():
        raise ReconstructionError("images: no pixel is positive (inside the mask); nothing to reconstruct")

    volume = mfg(projector, stack) if first_guess == "mfg" else uniform(projector, stack)
    skipped = skip_faint(volume, skip_below)
    if skipped:
        log.info(
            "reconstruct: %d of %d first-guess voxels below %g of its maximum start at zero",
            skipped,
            volume.size,
            skip_below,
        )
    if method in ADDITIVE_METHODS and first_guess == "mfg":
        volume = carrying_the_images_light(projector, volume, stack)
    if not volume.any():
        raise ReconstructionError(
            "the first guess is zero everywhere: no voxel is seen by positive pixels in every camera "
            "(check that the cameras and the grid describe the same frame)"
        )
    per_view = METHODS[method].view_by_view
    total = iterations * (len(order) if per_view else 1)
    log.info(
        "reconstruct: %s, %d iterations, mu = %g, %d views, grid %s",
        method,
        iterations,
        relaxation,
        projector.n_views,
        grid.shape,
    )
    with tqdm(
        total=total, desc=method.upper(), unit="view" if per_view else "it", disable=not progress
    ) as bar:
        rows = row_sums(projector) if METHODS[method].row_sums else None
        update = _UPDATES[method]
        for done in range(1, iterations + 1):
            update(projector, volume, stack, positive, rows, relaxation, order, bar.update)
            if not per_view:
                bar.update()
            if on_iteration is not None:
                on_iteration(done, volume)
    return volume


def _view_order(view_order: Sequence[int] | None, n_views: int) -> list[int]:
    if view_order is None:
        return list(range(n_views))
    order = [int(v) for v in view_order]
    if not order or any(v < 0 or v >= n_views for v in order):
        raise ReconstructionError(
            f"view_order = {list(view_order)!r}: must be a non-empty list of view indices in 0..{n_views - 1}"
        )
    return order


def _mart(projector, volume, stack, positive, rows, relaxation, order, on_view) -> None:
    mart_sweep(projector, volume, stack, positive, relaxation, order, on_view=on_view)


def _smart(projector, volume, stack, positive, rows, relaxation, order, on_view) -> None:
    smart_iteration(projector, volume, stack, positive, relaxation)


def _sart(projector, volume, stack, positive, rows, relaxation, order, on_view) -> None:
    sart_sweep(projector, volume, stack, projector.valid, rows, relaxation, order, on_view=on_view)


def _sirt(projector, volume, stack, positive, rows, relaxation, order, on_view) -> None:
    sirt_iteration(projector, volume, stack, projector.valid, rows, relaxation)


_UPDATES: dict[str, Callable[..., None]] = {"mart": _mart, "smart": _smart, "sart": _sart, "sirt": _sirt}
"""One iteration of each method of the registry (view-by-view methods report each view to ``on_view``)."""
