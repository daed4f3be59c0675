"""Checksums of every dataset in a run file: written when the run is closed, verified before it is used.

A run file at its final name says it is complete, but bytes overwritten in place, a dataset deleted or
replaced (frames turned into a string) leave that attribute alone. So when the writer closes a run it
walks every dataset in the file (whatever group wrote it) and stores, in the root attribute
``dataset_checksums``, a JSON object ``{"/camera/frames": "blake2b-128 hex of dtype, shape and bytes",
...}``. :func:`verify_checksums` recomputes them and names every dataset that is missing, added or
changed. Datasets are hashed in slabs along their first axis, so no more than :data:`SLAB_BYTES` is held
in memory at a time.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py
import numpy as np

CHECKSUMS_ATTR = "dataset_checksums"
SLAB_BYTES = 16 * 2**20


def dataset_checksum(dset: h5py.Dataset) -> str:
    """blake2b (128 bit) hex digest of a dataset's dtype, shape and contents."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(f"{dset.dtype.str if dset.dtype.kind != 'O' else 'str'}{dset.shape}".encode())
    if dset.shape is None or dset.size == 0:
        return digest.hexdigest()
    if dset.ndim == 0 or dset.dtype.kind == "O":
        digest.update(json.dumps(np.asarray(dset[()]).tolist(), default=_text).encode())
        return digest.hexdigest()
    row_bytes = max(1, dset.dtype.itemsize * int(np.prod(dset.shape[1:], dtype=np.int64)))
    step = max(1, SLAB_BYTES // row_bytes)
    for start in range(0, dset.shape[0], step):
        digest.update(np.ascontiguousarray(dset[start : start + step]).tobytes())
    return digest.hexdigest()


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def file_checksums(f: h5py.File) -> dict[str, str]:
    """Checksum of every dataset in the open file, by absolute path."""
    sums: dict[str, str] = {}

    def visit(name: str, obj: object) -> None:
        if isinstance(obj, h5py.Dataset):
            sums["/" + name] = dataset_checksum(obj)

    f.visititems(visit)
    return dict(sorted(sums.items()))


def write_checksums(f: h5py.File) -> None:
    """Store :func:`file_checksums` in the root attribute ``dataset_checksums`` (call last, at close)."""
    f.attrs[CHECKSUMS_ATTR] = json.dumps(file_checksums(f))


def verify_checksums(path: str | Path) -> list[str]:
    """Problems found in the run file at ``path`` (empty: every dataset is as written at close)."""
    try:
        with h5py.File(path, "r") as f:
            return checksum_problems(f)
    except (OSError, RuntimeError) as exc:  # h5py raises these for a damaged file
        return [f"cannot be read: {exc}"]


def stored_checksums(f: h5py.File) -> dict[str, str] | None:
    """The checksums stored at close in the open file (``None`` when none were)."""
    stored = f.attrs.get(CHECKSUMS_ATTR, None)
    return None if stored is None else dict(json.loads(stored))


def checksum_problems(f: h5py.File) -> list[str]:
    """Problems found in the open run file (empty: every dataset is as written at close)."""
    try:
        expected = stored_checksums(f)
        if expected is None:
            return ["no dataset checksums recorded at close"]
        found = file_checksums(f)
    except (
        OSError,
        RuntimeError,
        ValueError,
        KeyError,
        TypeError,
    ) as exc:  # h5py raises these for damaged data
        return [f"cannot be read: {exc}"]
    problems = [f"{name}: missing" for name in expected if name not in found]
    problems += [f"{name}: not in the file when it was closed" for name in found if name not in expected]
    problems += [
        f"{name}: contents changed since the run was closed"
        for name, digest in expected.items()
        if name in found and found[name] != digest
    ]
    return problems
