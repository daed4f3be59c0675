"""The installed version of annular-ctc, written into every run file and results file."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("annular-ctc")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.1.0+source"
