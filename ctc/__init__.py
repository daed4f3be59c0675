"""Core of annular-ctc: rig configuration, clock, run files, campaign layout and the ``ctc`` CLI.

The four product layers live in sibling packages: ``instruments`` (drivers), ``sim`` (the simulated
rig), ``acquisition`` (procedures, sequencer, tuning) and ``reconstruction`` (tomography).
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("annular-ctc")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0+source"

__all__ = ["__version__"]
