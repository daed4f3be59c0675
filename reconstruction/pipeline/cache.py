"""The pipeline's cache of finished pieces (per-view averages, per-bin volumes) in the output folder.

Each piece is one small HDF5 file named by its key, a hash of everything it depends on (the input
file's identity or the input checksums, and the configuration sections that shape it), so a piece is
reused only when it would come out the same; a changed config or input makes a new key. Files are
written under a temporary name and renamed when complete, so a killed run never leaves a half piece
that would be taken as finished.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import h5py


def make_key(*parts: object) -> str:
    """A 16-hex-digit key of JSON-able parts."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


def file_identity(path: Path) -> dict:
    """What identifies an input run file without reading its frames: path, size, modification time."""
    stat = path.stat()
    return {"path": str(path.resolve()), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def cached(path: Path | None) -> h5py.File | None:
    """The finished piece at ``path`` opened for reading, or None."""
    if path is None or not path.exists():
        return None
    try:
        f = h5py.File(path, "r")
    except OSError:
        return None
    if f.attrs.get("complete", False):
        return f
    f.close()
    return None


@contextmanager
def writing(path: Path) -> Iterator[h5py.File]:
    """Write a piece under a temporary name; on success mark it complete and rename it to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with h5py.File(tmp, "w") as f:
        yield f
        f.attrs["complete"] = True
    os.replace(tmp, path)
