"""One HDF5 file per recorded run: the writer, the reader and the crash-safety rules.

The schema is described in ``docs/run-file.md``. The rules that keep data safe:

- A run is written under ``NAME.h5.partial`` with root attribute ``status = "partial"``, flushed after
  every appended chunk. Only when the writer completes does it set ``status = "complete"``, flush,
  close, ``fsync`` and rename the file to ``NAME.h5``. So a file at its final name is always complete.
- An exception (or Ctrl-C) inside the writer's ``with`` block marks the file ``aborted`` and leaves it
  at the ``.partial`` name. A SIGKILL leaves it ``partial``. Either way earlier runs are untouched.
- A resumed run is rewritten from the start: an existing ``.partial`` file is deleted, never appended to
  (an ``invalid`` one is set aside, :func:`set_aside`).
- A complete run is never overwritten unless ``overwrite=True``.
- A run whose data fails the validity checks is closed as ``invalid`` (:meth:`RunWriter.invalid`): its
  reasons in ``invalid_reasons``, kept at the ``.partial`` name.
- At close (complete or invalid) every dataset's checksum is stored (:mod:`foundation.checksums`).
- Every write first checks the disk (:mod:`foundation.disk_room`): when it would leave less than a reserve, it
  raises ``DiskFullError`` before HDF5 fails, so the run can still be closed ``aborted``.
- The reader reports a file that is not complete (by name, by attribute or because HDF5 cannot open
  it) as such, and retries an SWMR-written file with ``swmr=True``.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from foundation.checksums import write_checksums
from foundation.disk_room import ensure_room
from foundation.errors import RunFileError
from foundation.version import __version__

log = logging.getLogger(__name__)

FORMAT_VERSION = "1.0"
RUN_KINDS = (
    "calibration",
    "calibration_repeat",
    "unforced",
    "forced",
    "dark",
    "background",
    "flat",
    "tuning",
)
STATUSES = ("complete", "partial", "aborted", "invalid")
PARTIAL_SUFFIX = ".partial"
GROUPS = ("camera", "daq", "forcing", "mfc", "events")


def utc_now() -> str:
    """Current UTC time as ISO 8601 with a ``Z``."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def partial_path(path: str | Path) -> Path:
    """Where the run at ``path`` lives while it is being written."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


class RunExistsError(RunFileError):
    """A complete run already exists at the target path."""


def _locked(method: Callable) -> Callable:
    """Run a writer method under the writer's lock (an emergency stop may close the run from its thread)."""

    @functools.wraps(method)
    def wrapper(self: RunWriter, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return method(self, *args, **kwargs)

    return wrapper


class RunWriter:
    """Write one run file crash-safely. Use as a context manager.

    Parameters
    ----------
    path:
        Final path of the run (``.../forced.h5``); data goes to ``path + ".partial"`` until complete.
    kind:
        One of :data:`RUN_KINDS`.
    view_angle_deg:
        Camera view angle of the run (``None`` for runs without a view, e.g. tuning).
    rig_toml, run_toml:
        The rig configuration and this run's configuration as TOML text, stored verbatim.
    overwrite:
        Replace a complete run at ``path`` (default: refuse).
    swmr:
        Switch the file to HDF5 single-writer/multiple-reader mode at :meth:`begin_streaming`, so
        readers can follow a live recording; after that no new datasets can be created.
    """

    def __init__(
        self,
        path: str | Path,
        kind: str,
        *,
        view_angle_deg: float | None = None,
        rig_toml: str = "",
        run_toml: str = "",
        overwrite: bool = False,
        swmr: bool = False,
    ) -> None:
        if kind not in RUN_KINDS:
            raise RunFileError(f"run kind {kind!r} is not one of {', '.join(RUN_KINDS)}")
        self.path = Path(path)
        self.partial = partial_path(self.path)
        self.kind = kind
        self._swmr = swmr
        if self.path.exists() and not overwrite:
            raise RunExistsError(
                f"{self.path} is a complete run; refusing to overwrite it (--overwrite replaces it)"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._closed_as = ""
        if self.partial.exists():
            if inspect_run(self.partial).status == "invalid":
                set_aside(self.partial, "invalid")  # its data is evidence: kept, never deleted
            else:
                log.info("rewriting partial run %s from the start", self.partial)
                self.partial.unlink()
        self._file: h5py.File | None = h5py.File(self.partial, "w", libver=("latest" if swmr else "earliest"))
        root = self._file.attrs
        root["format_version"] = FORMAT_VERSION
        root["kind"] = kind
        root["status"] = "partial"
        root["start_utc"] = utc_now()
        root["end_utc"] = ""
        root["view_angle_deg"] = np.nan if view_angle_deg is None else float(view_angle_deg)
        root["rig_toml"] = rig_toml
        root["run_toml"] = run_toml
        root["package_version"] = __version__
        root["abort_reason"] = ""
        root["invalid_reasons"] = "[]"
        for name in GROUPS:
            self._file.create_group(name)
        events = self._file["events"]
        events.create_dataset("utc", shape=(0,), maxshape=(None,), dtype=h5py.string_dtype(), chunks=(256,))
        events.create_dataset("level", shape=(0,), maxshape=(None,), dtype=h5py.string_dtype(), chunks=(256,))
        events.create_dataset(
            "message", shape=(0,), maxshape=(None,), dtype=h5py.string_dtype(), chunks=(256,)
        )
        self._file.flush()
        self.log_event(f"run started: kind={kind}")

    # -- context manager -------------------------------------------------------------------------
    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: Any) -> None:
        if self._file is None:
            return
        if exc_type is None:
            self.complete()
        else:
            self.abort(f"{exc_type.__name__}: {exc}" if str(exc) else exc_type.__name__)

    @property
    def file(self) -> h5py.File:
        """The open HDF5 file (for groups and attributes not covered by the helpers).

        Hold :meth:`locked` around reads of it that another thread's emergency stop could interrupt.
        """
        if self._file is None:
            raise RunFileError(f"{self.partial} is already closed{self._closed_as}")
        return self._file

    @contextmanager
    def locked(self) -> Iterator[h5py.File]:
        """The open file, with the writer's lock held (no emergency stop closes it meanwhile)."""
        with self._lock:
            yield self.file

    # -- writing ---------------------------------------------------------------------------------
    @_locked
    def write_dataset(self, name: str, data: Any, units: str, **attrs: Any) -> h5py.Dataset:
        """Write a whole dataset at ``name`` (e.g. ``"daq/pressure_pa"``) with its ``units``."""
        ensure_room(self.partial, _nbytes(data))
        dset = self.file.create_dataset(name, data=data)
        dset.attrs["units"] = units
        for key, value in attrs.items():
            dset.attrs[key] = value
        self.file.flush()
        return dset

    @_locked
    def create_growing(
        self, name: str, row_shape: tuple[int, ...], dtype: Any, units: str, chunk_rows: int = 1, **attrs: Any
    ) -> h5py.Dataset:
        """Create an extendable dataset of rows shaped ``row_shape`` (e.g. frames, time series)."""
        dset = self.file.create_dataset(
            name,
            shape=(0, *row_shape),
            maxshape=(None, *row_shape),
            dtype=dtype,
            chunks=(max(1, chunk_rows), *row_shape),
        )
        dset.attrs["units"] = units
        for key, value in attrs.items():
            dset.attrs[key] = value
        return dset

    @_locked
    def create_frames(self, rows: int, cols: int, bit_depth: int, **settings: Any) -> h5py.Dataset:
        """Create ``/camera/frames`` (N, rows, cols) uint16 and ``/camera/frame_time_s``."""
        if bit_depth not in (8, 12, 16):
            raise RunFileError(f"bit_depth = {bit_depth}: must be 8, 12 or 16")
        frames = self.create_growing("camera/frames", (rows, cols), np.uint16, "counts", bit_depth=bit_depth)
        self.create_growing("camera/frame_time_s", (), np.float64, "s", chunk_rows=4096)
        for key, value in settings.items():
            self.file["camera"].attrs[key] = value
        self.file.flush()
        return frames

    @_locked
    def append(self, name: str, rows: Any) -> None:
        """Append ``rows`` to the extendable dataset ``name`` and flush."""
        dset = self.file[name]
        rows = np.asarray(rows, dtype=dset.dtype)
        if rows.shape[1:] != dset.shape[1:]:
            raise RunFileError(f"{name}: rows shaped {rows.shape[1:]} do not match {dset.shape[1:]}")
        ensure_room(self.partial, rows.nbytes)
        start = dset.shape[0]
        dset.resize(start + rows.shape[0], axis=0)
        dset[start:] = rows
        self.file.flush()

    @_locked
    def append_frames(self, frames: Any, frame_time_s: Any | None = None) -> None:
        """Append a chunk of frames (n, rows, cols) and, optionally, their times in seconds."""
        frames = np.asarray(frames)
        if frames.ndim == 2:
            frames = frames[np.newaxis]
        bit_depth = int(self.file["camera/frames"].attrs["bit_depth"])
        if frames.size and int(frames.max()) >= 2**bit_depth:
            raise RunFileError(f"frame values exceed the {bit_depth}-bit range")
        self.append("camera/frames", frames)
        if frame_time_s is not None:
            self.append("camera/frame_time_s", np.atleast_1d(frame_time_s))

    @_locked
    def set_attrs(self, group: str, **attrs: Any) -> None:
        """Set attributes on ``group`` (``"/"`` for the root)."""
        target = self.file[group].attrs
        for key, value in attrs.items():
            target[key] = value
        self.file.flush()

    @_locked
    def log_event(self, message: str, level: str = "info") -> None:
        """Append a line to ``/events`` (UTC time, level, message)."""
        events = self.file["events"]
        n = events["message"].shape[0]
        for key, value in (("utc", utc_now()), ("level", level), ("message", message)):
            events[key].resize(n + 1, axis=0)
            events[key][n] = value
        self.file.flush()

    @_locked
    def begin_streaming(self) -> None:
        """Enter SWMR mode (when requested): from now on only appends to existing datasets."""
        if self._swmr:
            self.file.swmr_mode = True

    # -- ending ----------------------------------------------------------------------------------
    @_locked
    def complete(self) -> Path:
        """Mark the run complete and move it to its final name; returns the final path."""
        self._finish("complete", "")
        _fsync_file(self.partial)
        os.replace(self.partial, self.path)
        _fsync_dir(self.path.parent)
        log.info("run complete: %s", self.path)
        return self.path

    @_locked
    def abort(self, reason: str) -> Path:
        """Mark the run aborted (it stays at the ``.partial`` name); returns its path."""
        self._finish("aborted", reason)
        log.warning("run aborted: %s (%s)", self.partial, reason)
        return self.partial

    @_locked
    def invalid(self, reasons: list[str]) -> Path:
        """Close the run as ``invalid`` (its data failed the validity checks; ``reasons`` say how). It
        stays at the ``.partial`` name, with its checksums, for inspection; returns its path."""
        self._finish("invalid", "; ".join(reasons), reasons)
        log.warning("run invalid: %s (%s)", self.partial, "; ".join(reasons))
        return self.partial

    def _finish(self, status: str, reason: str, invalid_reasons: list[str] | None = None) -> None:
        file = self.file
        if file.swmr_mode:  # attributes cannot change in SWMR mode: reopen normally
            file.close()
            file = h5py.File(self.partial, "r+", libver="latest")
        self._file = file
        if status == "aborted":
            self.log_event(f"run aborted: {reason}", level="error")
        elif status == "invalid":
            self.log_event(f"run invalid: {reason}", level="error")
            file.attrs["invalid_reasons"] = json.dumps(invalid_reasons or [])
        else:
            self.log_event("run complete")
        file.attrs["status"] = status
        file.attrs["abort_reason"] = reason if status == "aborted" else ""
        file.attrs["end_utc"] = utc_now()
        if status != "aborted":
            write_checksums(file)
        file.flush()
        file.close()
        self._file = None
        self._closed_as = f" (closed as {status}{': ' + reason if reason else ''})"


def _nbytes(data: Any) -> int:
    """Bytes ``data`` takes as an array (an estimate for text)."""
    try:
        return int(np.asarray(data).nbytes)
    except (TypeError, ValueError):
        return len(str(data))


def set_aside(path: str | Path, why: str) -> Path:
    """Move the run file at ``path`` out of the way (``forced.h5`` -> ``forced.WHY-<UTC>.h5``), never
    deleting it, so that the run can be recorded again; returns the new path."""
    path = Path(path)
    stem = path.name.removesuffix(PARTIAL_SUFFIX).removesuffix(".h5")
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%fZ")
    target = path.with_name(f"{stem}.{why}-{stamp}.h5")
    os.replace(path, target)
    log.warning("%s set aside as %s (%s)", path, target.name, why)
    return target


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# -- reading -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RunInfo:
    """What a reader can say about a run file without trusting it."""

    path: Path
    status: str
    """``complete``, ``partial`` or ``aborted``; ``partial`` also for an unreadable file."""
    readable: bool
    kind: str = ""
    error: str = ""
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def complete(self) -> bool:
        return self.status == "complete"


def open_tolerant(path: Path) -> h5py.File:
    """Open ``path`` read-only, retrying as an SWMR file when a normal open fails."""
    try:
        return h5py.File(path, "r")
    except (OSError, RuntimeError):
        return h5py.File(path, "r", libver="latest", swmr=True)


def inspect_run(path: str | Path) -> RunInfo:
    """Describe the run file at ``path`` (final or ``.partial`` name); never raises for a bad file."""
    path = Path(path)
    if not path.exists():
        raise RunFileError(f"no run file at {path}")
    named_partial = path.name.endswith(PARTIAL_SUFFIX)
    try:
        with open_tolerant(path) as f:
            attrs = {k: plain(v) for k, v in f.attrs.items()}
    except (OSError, RuntimeError) as exc:  # h5py raises either for a damaged file
        return RunInfo(path, "partial", readable=False, error=f"HDF5 cannot open it: {exc}")
    status = str(attrs.get("status", "partial"))
    if status not in STATUSES:
        status = "partial"
    if named_partial and status == "complete":
        status = "partial"  # crashed between marking and renaming: not trusted as complete
    if not named_partial and status != "complete":
        return RunInfo(path, status, True, str(attrs.get("kind", "")), "not marked complete", attrs)
    return RunInfo(path, status, True, str(attrs.get("kind", "")), "", attrs)


@contextmanager
def open_run(path: str | Path, *, allow_partial: bool = False) -> Iterator[h5py.File]:
    """Open a run file for reading. A run that is not complete is refused unless ``allow_partial``."""
    info = inspect_run(path)
    if not info.complete and not allow_partial:
        raise RunFileError(f"{info.path} is {info.status}" + (f" ({info.error})" if info.error else ""))
    if not info.readable:
        raise RunFileError(f"{info.path} cannot be read: {info.error}")
    with open_tolerant(Path(path)) as f:
        yield f


def plain(value: Any) -> Any:
    """An HDF5 attribute value as plain Python (bytes decoded, NumPy scalars unwrapped)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
