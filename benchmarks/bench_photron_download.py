"""Photron download: the driver's pipelined readout against the blocking per-frame one, same run.

Run by hand: ``python benchmarks/bench_photron_download.py [--frames N] [--cols C --rows R]``. Both
read the same recording from the simulated PDCLIB (``sim/pdc_library.py``) over the simulated camera,
whose readout timing model sends one frame at a time in ``latency + bytes / link rate`` of real time,
into a real run file (``RunWriter.append_frames``: the host's work per chunk). The baseline is the
readout the driver used before: ``PDC_GetMemImageData`` per frame, blocking, then the chunk to the
sink. Prints frames per second of each and the ratio (pipelined / blocking), with the readout model's
figures; the timing model's defaults (1 ms per request, 80 MB/s) are assumed, not measured.
"""

from __future__ import annotations

import argparse
import ctypes
import tempfile
import time
from pathlib import Path

import numpy as np

from foundation.clock import ScaledClock
from foundation.config.camera import Camera as CameraConfig
from foundation.runfile import RunWriter
from instruments.camera import pdc
from instruments.camera.photron import PhotronCamera
from instruments.camera.settings import CameraSettings
from sim.camera_server import SimCamera
from sim.pdc_library import ReadoutTiming, SimPdcLibrary


def stored_frames(rows: int, cols: int):
    """What the camera memory holds, without the simulator's rendering cost on the host (a real camera
    has its frames in memory already): one noise frame, repeated."""
    frame = np.random.default_rng(1).integers(30, 60, size=(rows, cols), dtype=np.uint16)
    return lambda times_s: np.repeat(frame[None], len(times_s), axis=0)


def recorded_camera(library: SimPdcLibrary, settings: CameraSettings, clock: ScaledClock) -> PhotronCamera:
    camera = PhotronCamera(library, CameraConfig(), clock=clock)
    camera.connect()
    camera.configure(settings)
    camera.arm()
    camera.trigger()
    camera.wait_recorded(timeout_s=60.0)
    return camera


def blocking_download(camera: PhotronCamera, sink, chunk_frames: int, rows: int, cols: int) -> int:
    """The baseline: blocking ``PDC_GetMemImageData`` per frame into a chunk buffer, then the sink."""
    frames = camera.frames_to_read()
    buffer = np.zeros((chunk_frames, rows, cols), dtype=np.uint16)
    lib = camera._lib
    for start in range(0, len(frames), chunk_frames):
        numbers = frames[start : start + chunk_frames]
        for i, frame_no in enumerate(numbers):
            error = ctypes.c_uint32(0)
            pointer = buffer[i].ctypes.data_as(ctypes.c_void_p)
            if (
                lib.PDC_GetMemImageData(
                    camera.device_no, pdc.CHILD_NO, frame_no, 16, pointer, ctypes.byref(error)
                )
                != 1
            ):
                raise RuntimeError(f"PDC_GetMemImageData failed: {error.value}")
        sink(buffer[: len(numbers)].copy())
    return len(frames)


def timed(label: str, download, folder: Path, settings: CameraSettings) -> float:
    with RunWriter(folder / f"{label}.h5", "dark", view_angle_deg=0.0) as writer:
        writer.create_frames(settings.rows, settings.cols, settings.bit_depth)
        start = time.perf_counter()
        count = download(writer.append_frames)
        elapsed = time.perf_counter() - start
    rate = count / elapsed
    print(f"{label:>10}: {count} frames in {elapsed:.3f} s = {rate:.1f} frames/s")
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--cols", type=int, default=640)
    parser.add_argument("--rows", type=int, default=656)
    parser.add_argument("--chunk-frames", type=int, default=64)
    args = parser.parse_args()
    timing = ReadoutTiming()
    frame_bytes = args.rows * args.cols * 2
    print(
        f"readout model: {timing.latency_s * 1e3:.1f} ms per request + {timing.link_bytes_per_s / 1e6:.0f} MB/s "
        f"-> {timing.frame_s(frame_bytes) * 1e3:.2f} ms per {args.cols}x{args.rows} frame "
        f"(link bound: {1 / timing.frame_s(frame_bytes):.1f} frames/s)"
    )
    settings = CameraSettings(
        frame_rate_hz=5000,
        shutter_s=1 / 10000,
        cols=args.cols,
        rows=args.rows,
        bit_depth=12,
        frame_count=args.frames,
        trigger_mode="manual",
        trigger_source="software",
    )
    clock = ScaledClock(100.0)
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for label in ("blocking", "pipelined"):
            library = SimPdcLibrary(
                SimCamera(clock, frame_source=stored_frames(args.rows, args.cols)), timing
            )
            camera = recorded_camera(library, settings, clock)
            if label == "blocking":
                rates[label] = timed(
                    label,
                    lambda sink, camera=camera: blocking_download(
                        camera, sink, args.chunk_frames, args.rows, args.cols
                    ),
                    folder,
                    settings,
                )
            else:
                rates[label] = timed(
                    label,
                    lambda sink, camera=camera: camera.download(sink, args.chunk_frames),
                    folder,
                    settings,
                )
            camera.close()
    print(f"speed-up pipelined / blocking: {rates['pipelined'] / rates['blocking']:.2f}x")


if __name__ == "__main__":
    main()
