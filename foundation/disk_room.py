"""How many bytes a growing file may still take: the free space of its disk, and the process's file-size
limit (``RLIMIT_FSIZE``), whichever is smaller.

The run writer checks this before every write and stops with :class:`DiskFullError` while a reserve is
left, because HDF5 does not survive a failed write: the file is left unreadable and the library can crash
the process when it lets go of it (a 30 MB campaign folder filled during a download ended in SIGSEGV with
the run ``partial``). Stopping before the disk is full keeps the reserve for closing the run ``aborted``.
"""

from __future__ import annotations

import resource
import shutil
from pathlib import Path

from foundation.errors import RunFileError

RESERVE_BYTES = 2 * 2**20
"""Room kept for closing a run (its last events and status) when the disk fills."""


class DiskFullError(RunFileError):
    """A write would leave less than the reserve on the disk (or under the file-size limit)."""


def room_bytes(path: Path) -> int:
    """Bytes the file at ``path`` may still grow by."""
    room = shutil.disk_usage(path.parent).free
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY:
        room = min(room, soft - path.stat().st_size)
    return room


def ensure_room(path: Path, nbytes: int) -> None:
    """Raise :class:`DiskFullError` unless ``nbytes`` more fit at ``path`` with the reserve left."""
    room = room_bytes(path)
    if room - nbytes < RESERVE_BYTES:
        raise DiskFullError(
            f"disk full: {max(room, 0) / 1e6:.1f} MB left for {path.name} in {path.parent}, {nbytes / 1e6:.1f} MB "
            f"to write (a reserve of {RESERVE_BYTES / 1e6:.0f} MB is kept to close the run)"
        )
