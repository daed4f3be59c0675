"""The application of annular-ctc: the ``ctc`` command line, the demo, the self-check, the studies that
combine the simulator with the reconstruction, and the assembly of a rig session from a rig file.

It stands on every other package (``foundation``, ``analysis``, ``instruments``, ``acquisition``,
``reconstruction``, ``sim``); nothing but the tests imports it.
"""

from foundation.version import __version__

__all__ = ["__version__"]
