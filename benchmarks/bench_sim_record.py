"""Record a simulated forced view through the camera and DAQ interfaces into a run file; print MB/s.

Default: 20000 frames at 10 kHz, 640x400 px, 12-bit (about 10 GB uncompressed) of the simulated V-flame
(``[sim] frame_source = "flame"``: ``sim.flame_camera.FlameFrames``, the 3D flame rendered once through
the quartz enclosure at the view angle, then one pass per frame) forced by a spinning mode at 955 Hz,
in the served simulated rig: the DAQ's counter pulse triggers the camera, the DAQ records the
pressures and the camera's exposure pulses, the frames are read out over simlink in chunks and
streamed into ``/camera/frames``. Then ``frame_times`` of the run file is compared with the
simulator's exposure centres on the DAQ's clock (must agree within one DAQ sample). Checks the free
disk space first and refuses with the numbers. Not run by the tests.

    python benchmarks/bench_sim_record.py --out /tmp/bench --frames 20000 [--view-angle-deg 30] [--noise] [--keep]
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

from analysis.frame_times import frame_times
from foundation.config import default_sim_rig
from foundation.runfile import RunWriter
from foundation.simlink import SimLinkClient
from instruments.camera import CameraSettings, check_capabilities, open_camera
from instruments.camera.sync import camera_run_attrs
from instruments.daq import open_daq
from instruments.kulite import KuliteChain
from sim.serve import serving


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "ctc-bench-record")
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--rate-hz", type=float, default=10000.0)
    parser.add_argument("--view-angle-deg", type=float, default=30.0)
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
    rig.sim.frame_source = "flame"
    settings = CameraSettings(args.rate_hz, 5e-5, cols, rows, 12, args.frames)
    check_capabilities(settings, rig.camera.capabilities)
    path = args.out / "forced.h5"
    with serving(rig) as services:
        live, model = services.rig, services.model
        source = model.frame_source
        source.flame_lit = lambda: True  # a lit flame without running the burner's start-up
        source.lit_at = None  # so is its record of when the flame burned
        if not args.noise:
            source.noise = None
        for channel, phase in ((1, 0.0), (2, 90.0), (3, 180.0), (4, 270.0)):  # a spinning mode
            model.acoustics.set_drive(channel, 1.0, phase, 955.0, True)
        link = SimLinkClient(*services.link.address)
        link.call("camera.set_view_angle", {"angle_deg": args.view_angle_deg})
        start = time.perf_counter()
        source.basis_images(args.view_angle_deg, (rows, cols), 955.0)
        render_s = time.perf_counter() - start
        camera = open_camera(live.camera, clock=model.clock)
        daq = open_daq(live.daq)
        try:
            camera.configure(settings)
            camera.arm()
            channels = [live.daq.exposure_channel, *KuliteChain(live.sensors).channels]
            n = int((settings.duration_s + 0.01) * live.daq.sample_rate_hz)
            timing = daq.configure(
                channels, live.daq.sample_rate_hz, samples_per_channel=n, start_trigger=live.daq.start_trigger
            )
            daq.start()
            daq.pulse("ctr0", high_time_s=1e-4, terminal=live.daq.start_trigger)
            volts = daq.read(n, timeout_s=60.0)
            camera.wait_recorded(timeout_s=60.0)
            start = time.perf_counter()
            with RunWriter(path, "forced", view_angle_deg=args.view_angle_deg, overwrite=True) as run:
                run.write_dataset("daq/exposure_v", volts[0], "V")
                run.write_dataset("daq/pressure_v", volts[1:], "V")
                run.set_attrs("daq", **timing.as_attrs())
                run.create_frames(rows, cols, 12)
                run.set_attrs("camera", **camera_run_attrs(settings, live))
                frames = camera.download(run.append_frames, chunk_frames=args.chunk_frames)
            seconds = time.perf_counter() - start
        finally:
            camera.close()
            daq.close()
            link.close()
        trigger_s = services.devices["daq"].status()["trigger_time_s"]
        truth = services.devices["camera"].frame_centre_times_s() - trigger_s
    times, flags = frame_times(path)
    error_samples = float(np.max(np.abs(times - truth)) * timing.sample_rate_hz)
    size = path.stat().st_size
    print(json.dumps({
        "frames": frames, "image_shape": [rows, cols], "view_angle_deg": args.view_angle_deg,
        "noise": args.noise, "file_bytes": size, "render_s": round(render_s, 2),
        "seconds": round(seconds, 2), "mb_per_s": round(size / 1e6 / seconds, 1),
        "frames_per_s": round(frames / seconds, 1), "flagged_frames": int(np.count_nonzero(flags)),
        "max_frame_time_error_samples": round(error_samples, 4),
        "frame_times_within_one_sample": error_samples < 1.0,
    }))  # fmt: skip
    if not args.keep:
        path.unlink()
    return 0 if error_samples < 1.0 else 1


if __name__ == "__main__":
    sys.exit(main())
