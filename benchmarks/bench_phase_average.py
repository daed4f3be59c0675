"""Phase-averaging throughput against the raw h5py read rate, on the same files in the same run.

Writes two synthetic forced view files (default 2 x 2 GiB of 640x400 12-bit frames in the run-file
format), reads them once to warm the page cache, then measures:

- raw: h5py reading every frame in chunks (nothing else);
- ours: frame phases from the reference pressure + streaming mean and 12 bin means + checksum.

Prints both rates, their ratio (target >= 0.5) and the peak memory of a run over half and all of the
frames (it must not grow with the frame count).

    python benchmarks/bench_phase_average.py [--gib-per-view 2] [--dir /tmp/ctc-bench]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from analysis.phase import frame_phases  # noqa: E402
from benchmarks.memory import peak_memory_mb  # noqa: E402
from foundation.runfile import RunWriter  # noqa: E402
from reconstruction.averaging import stream_bin_means  # noqa: E402

ROWS, COLS = 400, 640
FRAME_RATE_HZ, FS, F = 10000.0, 51200.0, 955.0
CHUNK = 256


def write_view(path: Path, n_frames: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 3000, size=(CHUNK, ROWS, COLS), dtype=np.uint16)
    duration = n_frames / FRAME_RATE_HZ + 0.01
    t = np.arange(int(duration * FS)) / FS
    with RunWriter(path, "forced", view_angle_deg=float(seed), overwrite=True) as run:
        run.create_frames(ROWS, COLS, 12)
        for start in range(0, n_frames, CHUNK):
            n = min(CHUNK, n_frames - start)
            run.append_frames(base[:n], (start + np.arange(n)) / FRAME_RATE_HZ + 0.005)
        p = 400 * np.cos(2 * np.pi * F * t) + 20 * rng.standard_normal(t.size)
        run.write_dataset("daq/pressure_pa", p[:, None].astype(np.float32), "Pa")
        run.set_attrs("daq", sample_rate_hz=FS)


def raw_read(paths: list[Path], limit: int | None = None) -> int:
    total = 0
    for path in paths:
        with h5py.File(path, "r") as f:
            frames = f["camera/frames"]
            n = frames.shape[0] if limit is None else min(limit, frames.shape[0])
            for start in range(0, n, CHUNK):
                total += frames[start : min(n, start + CHUNK)].nbytes
    return total


def phase_average(paths: list[Path], limit: int | None = None) -> int:
    total = 0
    for path in paths:
        with h5py.File(path, "r") as f:
            frames = f["camera/frames"]
            n = frames.shape[0] if limit is None else min(limit, frames.shape[0])
            times = f["camera/frame_time_s"][:n]
            phases = frame_phases(times, f["daq/pressure_pa"][:, 0], FS, F, n_bins=12)
            view = frames if limit is None else _Prefix(frames, n)  # a prefix, still streamed from disk
            stream_bin_means(view, phases.bin_index, n_bins=12, chunk_frames=CHUNK)
            total += n * ROWS * COLS * 2
    return total


class _Prefix:
    """The first ``n`` frames of a dataset, sliced lazily."""

    def __init__(self, dset: h5py.Dataset, n: int) -> None:
        self._dset, self.shape, self.ndim = dset, (n, *dset.shape[1:]), 3

    def __getitem__(self, item: slice) -> np.ndarray:
        start, stop, _ = item.indices(self.shape[0])
        return self._dset[start:stop]


def peak_memory_mib(paths: list[Path], limit: int) -> float:
    root = str(Path(__file__).resolve().parents[1])
    files = [str(p) for p in paths]
    code = (
        f"import sys; sys.path.insert(0, {root!r});"
        "from pathlib import Path; from benchmarks.bench_phase_average import phase_average;"
        f"phase_average([Path(p) for p in {files!r}], {limit});"
        "from benchmarks.memory import peak_memory_mb; print(peak_memory_mb())"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def write_views(directory: Path, gib_per_view: float) -> tuple[list[Path], int]:
    """Write the two synthetic forced views (``gib_per_view`` each) into ``directory``; refuse (exit) when
    the disk has too little room. Returns their paths and the frames per view."""
    n_frames = int(gib_per_view * 2**30 / (ROWS * COLS * 2))
    need = 2 * n_frames * ROWS * COLS * 2 * 1.05
    directory.mkdir(parents=True, exist_ok=True)
    free = shutil.disk_usage(directory).free
    if free < need:
        sys.exit(f"refusing: needs {need / 2**30:.1f} GiB free in {directory}, has {free / 2**30:.1f} GiB")
    paths = [directory / "view_a" / "forced.h5", directory / "view_b" / "forced.h5"]
    t0 = time.perf_counter()
    for seed, path in enumerate(paths):
        write_view(path, n_frames, seed)
    print(
        f"wrote 2 views x {n_frames} frames ({need / 1.05 / 2**30:.2f} GiB) in {time.perf_counter() - t0:.1f} s"
    )
    return paths, n_frames


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--gib-per-view", type=float, default=2.0)
    parser.add_argument("--dir", type=Path, default=Path("/tmp/ctc-bench-phase"))
    parser.add_argument("--keep", action="store_true", help="keep the files")
    args = parser.parse_args()
    paths, n_frames = write_views(args.dir, args.gib_per_view)
    raw_read(paths)  # warm-up: page cache
    stream_bin_means(np.zeros((2, 4, 4), np.uint16))  # warm-up: load the compiled kernel
    t0 = time.perf_counter()
    nbytes = raw_read(paths)
    raw_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    ours_bytes = phase_average(paths)
    ours_s = time.perf_counter() - t0
    raw_rate, ours_rate = nbytes / raw_s / 1e6, ours_bytes / ours_s / 1e6
    print(f"raw h5py read:  {raw_rate:8.0f} MB/s ({raw_s:.2f} s)")
    print(f"phase average:  {ours_rate:8.0f} MB/s ({ours_s:.2f} s)")
    print(f"ratio (phase average / raw read) = {ours_rate / raw_rate:.2f}  (target >= 0.5)")
    half, full = peak_memory_mib(paths, n_frames // 2), peak_memory_mib(paths, n_frames)
    print(
        f"peak memory: {half:.0f} MiB over half the frames, {full:.0f} MiB over all (ratio {full / half:.2f})"
    )
    print(f"own process peak: {peak_memory_mb():.0f} MiB")
    if not args.keep:
        shutil.rmtree(args.dir)


if __name__ == "__main__":
    main()
