"""First guesses of the iterative reconstructions: MFG and a uniform volume.

MFG (multiplicative first guess, the thesis's 2.1.3): ``E0_j = (prod_c sum_i w_ij I_c,i)^(1/Nc)``, the
geometric mean over the cameras of the back projections. A voxel that some camera sees only through
zero pixels starts (and, under MART/SMART, stays) at zero. Views whose image (or mask) does not cover
a voxel at all are left out of that voxel's mean rather than zeroing it.
"""

from __future__ import annotations

import numpy as np

from reconstruction import projector_kernels as K
from reconstruction.projector import Projector


def mfg(projector: Projector, images: np.ndarray) -> np.ndarray:
    """The MFG volume (float32) of an image stack (views, rows, cols); negative pixels count as 0."""
    clipped = np.clip(images, 0.0, None) * projector.valid
    return projector.gather(projector.grid.zeros(), clipped, K.MFG)


def uniform(projector: Projector, images: np.ndarray) -> np.ndarray:
    """A constant volume whose projections carry, on average, the images' total intensity."""
    ones = np.ones(projector.grid.shape, dtype=np.float32)
    seen = float((projector.forward_stack(ones) * projector.valid).sum())
    total = float((np.clip(images, 0.0, None) * projector.valid).sum())
    return ones * np.float32(total / seen if seen > 0 else 0.0)
