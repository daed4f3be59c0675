"""Record a simulated forced view through the camera interface into a run file and print MB/s.

Default: 20000 frames at 10 kHz, 640x400 px, 12-bit (about 10 GB uncompressed), the frames interpolated
from 48 precomputed phase images (a stand-in flame until the flame renderer is plugged in as the frame
source), read out over simlink in chunks and streamed into ``/camera/frames``. Checks the free disk
space first and refuses with the numbers. Not run by the tests.

    python benchmarks/bench_sim_record.py --out /tmp/bench --frames 20000 [--noise] [--keep]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ctc.clock import ManualClock
from ctc.config import default_sim_rig
from ctc.runfile import RunWriter
from instruments.camera import CameraSettings, check_capabilities, open_camera
from instruments.camera.sync import camera_run_attrs
from sim.camera_server import start_sim_camera
from sim.frame_sources import IntensifierNoise, PhaseImageSource


def stand_in_flame(rows: int, cols: int, n_phases: int = 48) -> np.ndarray:
    """Two lobes of a V-flame whose brightness swings +-30 % over the cycle (expected counts)."""
    v, u = np.mgrid[0:rows, 0:cols].astype(np.float32)
    lobes = np.zeros((rows, cols), np.float32)
    for side in (-1, 1):
        centre = cols / 2 + side * (0.12 * cols + 0.25 * (rows - v))
        lobes += np.exp(-((u - centre) ** 2) / (2 * (0.02 * cols) ** 2)) * (v > 0.1 * rows)
    phases = 2 * np.pi * np.arange(n_phases) / n_phases
    return 2000 * lobes[None] * (1 + 0.3 * np.cos(phases))[:, None, None].astype(np.float32)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "ctc-bench-record")
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--rate-hz", type=float, default=10000.0)
    parser.add_argument("--chunk-frames", type=int, default=256)
    parser.add_argument("--noise", action="store_true", help="apply intensifier shot/read noise (slower)")
    parser.add_argument("--keep", action="store_true", help="keep the run file")
    args = parser.parse_args(argv)

    rows, cols = 400, 640
    need_bytes = int(args.frames * rows * cols * 2 * 1.02)
    args.out.mkdir(parents=True, exist_ok=True)
    free = shutil.disk_usage(args.out).free
    if free < need_bytes:
        needed = f"the recording needs {need_bytes / 1e9:.1f} GB"
        print(f"refusing: {args.out} has {free / 1e9:.1f} GB free, {needed}", file=sys.stderr)
        return 2

    rig = default_sim_rig()
    settings = CameraSettings(args.rate_hz, 5e-5, cols, rows, 12, args.frames, trigger_source="software")
    check_capabilities(settings, rig.camera.capabilities)
    clock = ManualClock()
    source = PhaseImageSource(
        stand_in_flame(rows, cols), freq_hz=955.0, noise=IntensifierNoise() if args.noise else None
    )
    server, _, endpoint = start_sim_camera(clock, source)
    path = args.out / "forced.h5"
    try:
        camera = open_camera(rig.camera, clock=clock, endpoint=endpoint)
        camera.configure(settings)
        camera.arm()
        camera.trigger()
        camera.wait_recorded(timeout_s=settings.duration_s + 1.0)
        start = time.perf_counter()
        with RunWriter(path, "forced", view_angle_deg=0.0, overwrite=True) as run:
            run.create_frames(rows, cols, 12)
            run.set_attrs("camera", **camera_run_attrs(settings, rig))
            frames = camera.download(run.append_frames, chunk_frames=args.chunk_frames)
        seconds = time.perf_counter() - start
        camera.close()
    finally:
        server.close()
    size = path.stat().st_size
    print(json.dumps({
        "frames": frames, "image_shape": [rows, cols], "noise": args.noise, "file_bytes": size,
        "seconds": round(seconds, 2), "mb_per_s": round(size / 1e6 / seconds, 1),
        "frames_per_s": round(frames / seconds, 1),
    }))  # fmt: skip
    if not args.keep:
        path.unlink()
    return 0


if __name__ == "__main__":
    sys.exit(main())
