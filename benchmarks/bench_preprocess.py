"""Phase averaging with the full pre-processing chain against the raw h5py read rate.

Same files, same run and warm cache as ``bench_phase_average.py`` (its file writer and readers are
imported, not copied): two synthetic forced views of 640x400 12-bit frames. Measured, in this order:

- raw: h5py reading every frame in chunks (nothing else);
- plain: frame phases + streaming mean and 12 bin means + checksum (``bench_phase_average``);
- chain: the same with the full correction chain: dark + per-pixel linearity fused into the streaming
  kernel for every frame, then flat, background, hot-pixel repair, clip and crop on the 12 bin means.

The chain's calibration inputs come from ``sim.camera_defects`` (maps of a 400x640 camera, a
response fitted to its flat stacks). Prints the rates, the ratio chain / raw (target >= 0.5) and the
load average (the machine is shared); the three are interleaved ``--repeats`` times and the best rate
of each counts. The CPU time of the process (all threads) is printed too: on a loaded machine it is a
steadier measure of each part's cost than the wall clock.

    python benchmarks/bench_preprocess.py [--gib-per-view 2] [--repeats 3] [--dir /tmp/ctc-bench-preprocess]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

import h5py
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from analysis.phase import frame_phases  # noqa: E402
from benchmarks.bench_phase_average import (  # noqa: E402
    CHUNK,
    COLS,
    FS,
    ROWS,
    F,
    phase_average,
    raw_read,
    write_views,
)
from reconstruction.averaging import stream_bin_means  # noqa: E402
from reconstruction.preprocess import (  # noqa: E402
    CorrectionChain,
    CorrectionInputs,
    PreprocessConfig,
    corrected_bin_images,
    fit_response,
)
from sim.camera_defects import CameraDefects  # noqa: E402

LEVELS = np.array([300.0, 800.0, 1400.0, 2000.0, 2700.0, 3400.0])


def chain_for_benchmark() -> CorrectionChain:
    """A full chain (every step on, crop to 640x380) with inputs from a simulated 400x640 camera."""
    cam = CameraDefects((ROWS, COLS), seed=0)
    dark = cam.dark_stack(4).mean(axis=0)
    raw_flats = np.stack([s.mean(axis=0) for s in cam.flat_stacks(LEVELS, 2)])
    response = fit_response(raw_flats - dark, LEVELS / LEVELS.max(), valid=raw_flats < 0.97 * 4095)
    inputs = CorrectionInputs(dark=dark, background=cam.background_stack(4).mean(axis=0), response=response)
    config = PreprocessConfig(crop={"rows": [10, 390], "cols": [0, 640]})
    return CorrectionChain(config, inputs)


def chain_phase_average(paths: list[Path], chain: CorrectionChain) -> int:
    """Like ``bench_phase_average.phase_average`` with the chain; returns the raw bytes read."""
    total = 0
    for path in paths:
        with h5py.File(path, "r") as f:
            frames = f["camera/frames"]
            phases = frame_phases(f["camera/frame_time_s"][()], f["daq/pressure_pa"][:, 0], FS, F, n_bins=12)
            corrected_bin_images(frames, chain, phases.bin_index, n_bins=12, chunk_frames=CHUNK)
            total += frames.shape[0] * ROWS * COLS * 2
    return total


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--gib-per-view", type=float, default=2.0)
    parser.add_argument("--dir", type=Path, default=Path("/tmp/ctc-bench-preprocess"))
    parser.add_argument("--repeats", type=int, default=3, help="interleaved repeats; the best rate counts")
    parser.add_argument("--keep", action="store_true", help="keep the files")
    args = parser.parse_args()
    paths, _ = write_views(args.dir, args.gib_per_view)
    chain = chain_for_benchmark()
    print(
        f"chain: frame steps {chain.frame_steps}, image steps {chain.image_steps}, "
        f"{int(chain.bad_pixels.sum())} bad pixels"
    )
    raw_read(paths)  # warm-up: page cache
    stream_bin_means(np.zeros((2, 4, 4), np.uint16))  # warm-up: load the compiled kernels
    corrected_bin_images(np.zeros((2, ROWS, COLS), np.uint16), chain)
    load_before = os.getloadavg()
    runs = {
        "raw h5py read": lambda: raw_read(paths),
        "phase average": lambda: phase_average(paths),
        "phase average + chain": lambda: chain_phase_average(paths, chain),
    }
    best: dict[str, float] = {}
    best_cpu: dict[str, float] = {}
    for repeat in range(args.repeats):  # interleaved, so a burst of load hits all three alike
        for name, run in runs.items():
            t0, c0 = time.perf_counter(), time.process_time()
            nbytes = run()
            seconds, cpu_s = time.perf_counter() - t0, time.process_time() - c0
            rate, cpu_rate = nbytes / seconds / 1e6, nbytes / cpu_s / 1e6
            best[name] = max(best.get(name, 0.0), rate)
            best_cpu[name] = max(best_cpu.get(name, 0.0), cpu_rate)
            print(
                f"  repeat {repeat + 1}: {name:22s} {rate:8.0f} MB/s ({seconds:.2f} s wall, {cpu_s:.2f} s CPU)"
            )
    print(f"best of {args.repeats} (wall clock; per CPU-second of this process, all threads):")
    for name, rate in best.items():
        print(f"{name:22s} {rate:8.0f} MB/s   {best_cpu[name]:8.0f} MB/CPU-s")
    cpu_ratio = best_cpu["phase average + chain"] / best_cpu["raw h5py read"]
    print(f"CPU-cost ratio (raw read CPU / chain CPU per byte) = {cpu_ratio:.2f}")
    timings = best
    raw = timings["raw h5py read"]
    print(
        f"ratio (phase average + chain / raw read) = {timings['phase average + chain'] / raw:.2f}  (target >= 0.5)"
    )
    print(f"ratio (phase average / raw read)         = {timings['phase average'] / raw:.2f}")
    after = os.getloadavg()
    print(
        f"load average (1, 5, 15 min): before {' '.join(f'{x:.2f}' for x in load_before)}, "
        f"after {' '.join(f'{x:.2f}' for x in after)}; {os.cpu_count()} cores"
    )
    if not args.keep:
        shutil.rmtree(args.dir)


if __name__ == "__main__":
    main()
