"""SMART, the simultaneous MART: all views at once, so the result does not depend on view order::

    E_j <- E_j * exp(mu * sum_i w_ij ln(I_i / p_i) / sum_i w_ij)

with both sums over the valid pixels of every view (``p`` the projections of the current volume).
"""

from __future__ import annotations

import numpy as np

from reconstruction.algorithms.mart import log_ratio
from reconstruction.projectors import kernels as K
from reconstruction.projectors.matrix_free import Projector


def smart_iteration(
    projector: Projector, volume: np.ndarray, images: np.ndarray, valid: np.ndarray, relaxation: float
) -> None:
    """One SMART update of ``volume`` in place."""
    correction = log_ratio(images, projector.forward_stack(volume), valid)
    projector.gather(volume, correction, K.SMART, relaxation, valid=valid)
