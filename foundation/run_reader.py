"""The typed reader of run files: what :class:`~foundation.runfile.RunWriter` wrote, as typed records.

:class:`RunReader` opens one run file (refusing one that is not complete unless ``allow_partial``) and
hands out its parts as frozen dataclasses with units in their field names: :class:`RunMetadata` (the
root attributes), :class:`RunState` (complete / partial / aborted / invalid), :class:`RunFrames` (the
frames as the lazy HDF5 dataset, read in chunks, never all at once), :class:`RunPressure` (the
sensors' pressures and the DAQ's timing), :class:`RunTimestamps` (the camera's frame times and the
exposure pulses) and :class:`RunChecksums`. A dataset or attribute that is missing, mis-shaped or in
other units raises :class:`~foundation.errors.RunFileError` naming the file and what is wrong. The
schema is ``docs/run-file.md``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from foundation.checksums import checksum_problems, stored_checksums
from foundation.errors import RunFileError
from foundation.runfile import RunInfo, inspect_run, open_tolerant, plain

FRAMES = "camera/frames"
FRAME_TIMES = "camera/frame_time_s"
PRESSURE = "daq/pressure_pa"
EXPOSURE = "daq/exposure_v"
CHUNK_FRAMES = 16
"""Frames read at a time by :meth:`RunFrames.chunks` and :func:`mean_frame` unless told otherwise."""


@dataclass(frozen=True)
class RunState:
    """Whether the run can be trusted: its status and, for a file HDF5 cannot open, why."""

    status: str
    """``complete``, ``partial``, ``aborted`` or ``invalid``."""
    readable: bool
    error: str = ""

    @property
    def complete(self) -> bool:
        return self.status == "complete"


@dataclass(frozen=True)
class RunMetadata:
    """The root attributes of a run."""

    path: Path
    kind: str
    status: str
    format_version: str
    start_utc: str
    end_utc: str
    view_angle_deg: float | None
    """``None`` for a run without a view (stored as NaN)."""
    package_version: str
    rig_toml: str
    run_toml: str
    abort_reason: str
    invalid_reasons: tuple[str, ...]
    instruments_json: str
    """The instrument snapshot as JSON text ("" in files written before it existed)."""


@dataclass(frozen=True)
class RunFrames:
    """The camera frames of a run, left on disk: ``data`` is the lazy (n, rows, cols) dataset."""

    data: h5py.Dataset
    bit_depth: int
    settings: dict[str, Any] = field(default_factory=dict)
    """The ``/camera`` attributes (frame rate, shutter, gain, gate...)."""

    @property
    def count(self) -> int:
        return int(self.data.shape[0])

    @property
    def image_shape(self) -> tuple[int, int]:
        return int(self.data.shape[1]), int(self.data.shape[2])

    def chunks(self, chunk_frames: int = CHUNK_FRAMES) -> Iterator[tuple[int, np.ndarray]]:
        """``(first index, frames)`` in chunks of at most ``chunk_frames`` frames."""
        step = max(1, int(chunk_frames))
        for start in range(0, self.count, step):
            yield start, self.data[start : start + step]

    def mean_counts(self, chunk_frames: int = CHUNK_FRAMES) -> np.ndarray:
        """Mean (rows, cols) float64 of all frames, read in chunks."""
        return mean_frame(self.data, chunk_frames)


def mean_frame(frames: h5py.Dataset, chunk_frames: int = CHUNK_FRAMES) -> np.ndarray:
    """Mean (rows, cols) float64 of a frames dataset (n, rows, cols), read ``chunk_frames`` at a time."""
    total = np.zeros(frames.shape[1:], dtype=np.float64)
    step = max(1, int(chunk_frames))
    for start in range(0, frames.shape[0], step):
        total += frames[start : start + step].astype(np.float64).sum(axis=0)
    return total / max(1, frames.shape[0])


@dataclass(frozen=True)
class RunPressure:
    """The sensors' pressures as the DAQ recorded them, with its timing."""

    pressure_pa: np.ndarray
    """(samples, sensors) float64, Pa."""
    sensor_names: tuple[str, ...]
    sensor_angles_deg: np.ndarray
    sample_rate_hz: float
    filter_delay_samples: float
    """The DAQ's filter delay: sample ``k`` shows the input at ``(k - filter_delay_samples) / rate``."""

    @property
    def t0_s(self) -> float:
        """Time of the input the first sample shows (s, DAQ clock)."""
        return -self.filter_delay_samples / self.sample_rate_hz

    @property
    def duration_s(self) -> float:
        return (self.pressure_pa.shape[0] - 1) / self.sample_rate_hz

    def sensor(self, name: str) -> np.ndarray:
        """The pressure (samples,) Pa of the sensor ``name``."""
        return self.pressure_pa[:, self.sensor_names.index(name)]


@dataclass(frozen=True)
class RunTimestamps:
    """When the frames were taken, as recorded."""

    frame_time_s: np.ndarray
    """(n,) the camera's frame times (trigger + index / rate: the camera clock), s."""
    exposure_v: np.ndarray | None
    """(samples,) the exposure pulses on the DAQ (``None`` when the run has none), V."""


@dataclass(frozen=True)
class RunChecksums:
    """The checksums stored at close and what recomputing them finds."""

    stored: dict[str, str]
    """Dataset path -> digest, as written at close (empty when none were stored)."""
    problems: tuple[str, ...]
    """Missing, added or changed datasets (empty: every dataset is as written)."""

    @property
    def ok(self) -> bool:
        return bool(self.stored) and not self.problems


class RunReader:
    """Read one run file. Use as a context manager; the records stay valid while it is open.

    A run that is not complete is refused (:class:`RunFileError` naming the file and its state) unless
    ``allow_partial``; ``kinds`` refuses a run of another kind.
    """

    def __init__(
        self, path: str | Path, *, allow_partial: bool = False, kinds: tuple[str, ...] | None = None
    ) -> None:
        self.path = Path(path)
        self.info: RunInfo = inspect_run(self.path)
        if not self.info.complete and not allow_partial:
            detail = f" ({self.info.error})" if self.info.error else ""
            raise RunFileError(f"{self.path} is {self.info.status}{detail}: only a complete run can be read")
        if not self.info.readable:
            raise RunFileError(f"{self.path} cannot be read: {self.info.error}")
        if kinds is not None and self.info.kind not in kinds:
            raise RunFileError(
                f"{self.path} is a {self.info.kind!r} run; a {' or '.join(kinds)} run is needed"
            )
        try:
            self.file: h5py.File = open_tolerant(self.path)
        except (OSError, RuntimeError) as exc:
            raise RunFileError(f"{self.path} cannot be read: HDF5 cannot open it: {exc}") from None

    def __enter__(self) -> RunReader:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        self.file.close()

    # -- records ---------------------------------------------------------------------------------
    @property
    def kind(self) -> str:
        return self.info.kind

    def state(self) -> RunState:
        return RunState(self.info.status, self.info.readable, self.info.error)

    def metadata(self) -> RunMetadata:
        a = self.info.attrs
        angle = float(a.get("view_angle_deg", math.nan))
        try:
            reasons = tuple(str(r) for r in json.loads(str(a.get("invalid_reasons", "[]"))))
        except ValueError:
            raise self.error("the root attribute invalid_reasons is not a JSON list") from None
        return RunMetadata(
            path=self.path,
            kind=str(a.get("kind", "")),
            status=self.info.status,
            format_version=str(a.get("format_version", "")),
            start_utc=str(a.get("start_utc", "")),
            end_utc=str(a.get("end_utc", "")),
            view_angle_deg=None if math.isnan(angle) else angle,
            package_version=str(a.get("package_version", "")),
            rig_toml=str(a.get("rig_toml", "")),
            run_toml=str(a.get("run_toml", "")),
            abort_reason=str(a.get("abort_reason", "")),
            invalid_reasons=reasons,
            instruments_json=str(a.get("instruments_json", "")),
        )

    def frames(self, *, required: bool = True) -> RunFrames:
        """The frames (lazy); an empty or missing ``/camera/frames`` is an error unless not ``required``."""
        data = self.dataset(FRAMES, units="counts", ndim=3)
        if required and data.shape[0] == 0:
            raise self.error(f"/{FRAMES} holds no frames")
        settings = {k: plain(v) for k, v in self.file["camera"].attrs.items()}
        return RunFrames(data, int(data.attrs.get("bit_depth", 16)), settings)

    def pressure(self) -> RunPressure:
        """The sensors' pressures, with the ``/daq`` attributes that time them."""
        data = self.dataset(PRESSURE, units="Pa", ndim=2)
        names = tuple(str(plain(n)) for n in np.atleast_1d(self.attr("daq", "sensor_names")))
        angles = np.asarray(self.attr("daq", "sensor_angles_deg"), dtype=np.float64).reshape(-1)
        if data.shape[1] != len(names) or angles.size != len(names):
            raise self.error(
                f"/{PRESSURE} shaped {data.shape} for the sensors {list(names)} at {angles.tolist()} deg"
            )
        rate = float(self.attr("daq", "sample_rate_hz"))
        if not rate > 0:
            raise self.error(f"/daq sample_rate_hz = {rate}: must be > 0")
        return RunPressure(
            pressure_pa=np.asarray(data[...], dtype=np.float64),
            sensor_names=names,
            sensor_angles_deg=angles,
            sample_rate_hz=rate,
            filter_delay_samples=float(self.attr("daq", "filter_delay_samples")),
        )

    def timestamps(self) -> RunTimestamps:
        times = self.dataset(FRAME_TIMES, units="s", ndim=1)
        exposure = self.dataset(EXPOSURE, units="V", ndim=1) if EXPOSURE in self.file else None
        return RunTimestamps(
            np.asarray(times[...], dtype=np.float64),
            None if exposure is None else np.asarray(exposure[...], dtype=np.float64),
        )

    def checksums(self) -> RunChecksums:
        """The stored checksums, verified against the file's datasets now."""
        try:
            stored = stored_checksums(self.file) or {}
        except ValueError:
            stored = {}
        return RunChecksums(stored, tuple(checksum_problems(self.file)))

    # -- checked access --------------------------------------------------------------------------
    def error(self, what: str) -> RunFileError:
        """A :class:`RunFileError` naming this file."""
        return RunFileError(f"{self.path}: {what}")

    def has(self, name: str) -> bool:
        return name in self.file

    def dataset(self, name: str, *, units: str | None = None, ndim: int | None = None) -> h5py.Dataset:
        """The dataset ``name`` (lazy), refused if missing, not a dataset, of other ``units`` or ``ndim``."""
        obj = self.file.get(name)
        if not isinstance(obj, h5py.Dataset):
            raise self.error(f"no /{name} dataset" if obj is None else f"/{name} is not a dataset")
        if units is not None:
            found = plain(obj.attrs.get("units", None))
            if found != units:
                raise self.error(f"/{name} has units = {found!r}, expected {units!r}")
        if ndim is not None and obj.ndim != ndim:
            raise self.error(f"/{name} has {obj.ndim} dimensions {obj.shape}, expected {ndim}")
        return obj

    def group_attrs(self, group: str) -> dict[str, Any]:
        """The attributes of ``group`` as plain values (empty when the group is absent)."""
        obj = self.file.get(group)
        return {} if obj is None else {k: plain(v) for k, v in obj.attrs.items()}

    def attr(self, group: str, name: str) -> Any:
        """The attribute ``name`` of ``group``, refused when missing."""
        obj = self.file.get(group)
        if obj is None or name not in obj.attrs:
            raise self.error(f"/{group} has no {name} attribute")
        return obj.attrs[name]
