"""Tomographic reconstruction of chemiluminescence: cameras, calibration, projectors, algorithms.

Reads arrays and run files; never imports ``instruments`` or ``acquisition``.
"""

from reconstruction.camera import Camera, RationalMap
from reconstruction.pinhole import PinholeCamera

__all__ = ["Camera", "PinholeCamera", "RationalMap"]
