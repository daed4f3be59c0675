"""Tomographic reconstruction of chemiluminescence: cameras, calibration, projectors, algorithms.

Reads arrays and run files; never imports ``instruments`` or ``acquisition``.
"""

from reconstruction.camera import Camera, RationalMap
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom, reference_phantom
from reconstruction.pinhole import PinholeCamera
from reconstruction.postprocess import scale_to_max, smooth
from reconstruction.projector import Projector
from reconstruction.quality import quality
from reconstruction.reconstruct import METHODS, reconstruct

# Camera models and calibration from issue 5's calibration part (merged by the lead):
# from reconstruction.polynomial import PolynomialCamera
# from reconstruction.calibration import ...

__all__ = [
    "METHODS",
    "Camera",
    "ConicalSheetPhantom",
    "Grid",
    "PinholeCamera",
    "Projector",
    "RationalMap",
    "ReconstructionError",
    "quality",
    "reconstruct",
    "reference_phantom",
    "scale_to_max",
    "smooth",
    # "PolynomialCamera", and the calibration functions: added at merge
]
