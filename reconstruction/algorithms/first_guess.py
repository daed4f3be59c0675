"""First guesses of the iterative reconstructions: MFG and a uniform volume, and their scale.

MFG (multiplicative first guess, the thesis's 2.1.3): ``E0_j = (prod_c sum_i f_ij I_c,i)^(1/Nc)``, the
geometric mean over the cameras of the mean image value over the voxel's footprint (``f_ij = w_ij /
a_j``, the fractions of its light, sum to 1). A voxel that some camera sees only through
zero pixels starts (and, under MART/SMART, stays) at zero. Views whose image (or mask) does not cover
a voxel at all are left out of that voxel's mean rather than zeroing it.
"""

from __future__ import annotations

import numpy as np

from reconstruction.projectors import kernels as K
from reconstruction.projectors.matrix_free import Projector


def mfg(projector: Projector, images: np.ndarray) -> np.ndarray:
    """The MFG volume (float32) of an image stack (views, rows, cols); negative pixels count as 0."""
    clipped = np.clip(images, 0.0, None) * projector.valid
    return projector.gather(projector.grid.zeros(), clipped, K.MFG)


def uniform(projector: Projector, images: np.ndarray) -> np.ndarray:
    """A constant volume whose projections carry, on average, the images' total intensity."""
    return carrying_the_images_light(projector, np.ones(projector.grid.shape, dtype=np.float32), images)


def carrying_the_images_light(projector: Projector, volume: np.ndarray, images: np.ndarray) -> np.ndarray:
    """``volume`` scaled so that its projections' total (valid pixels) equals the images' (float32)."""
    seen = float((projector.forward_stack(volume) * projector.valid).sum(dtype=np.float64))
    total = float((np.clip(images, 0.0, None) * projector.valid).sum(dtype=np.float64))
    return (volume * np.float32(total / seen if seen > 0 else 0.0)).astype(np.float32)


def skip_faint(volume: np.ndarray, relative: float) -> int:
    """Zero, in place, the voxels of ``volume`` below ``relative`` times its maximum; returns how many.

    The explicit rule by which a dense first guess (images positive everywhere after the
    pre-processing's floor) leaves empty space out of the multiplicative methods, which skip zero voxels.
    """
    if relative <= 0:
        return 0
    faint = volume < np.float32(relative * float(volume.max()))
    volume[faint] = 0.0
    return int(np.count_nonzero(faint))
