"""Calibration accuracy and time on rendered plates: the thesis phantom set-up and the campaign camera.

Prints, per view angle, the dots identified, the fit residual and the accuracy that matters (RMS
reprojection error against the true camera on a grid filling the reconstruction volume) for the
polynomial model from one plate position, from a three-position traverse, and for the pinhole and the
thesis's two-plane models from the one position.

    python benchmarks/bench_calibration.py
"""

from __future__ import annotations

import time

import numpy as np

from reconstruction.calibration import (
    PLATES,
    PlatePlacement,
    calibrate_view,
    fit_camera,
    reprojection_error,
    volume_points,
)
from reconstruction.cameras.pinhole import PinholeCamera
from sim.plate import defocus_sigma, render_plate, uneven_illumination

SETUPS = {
    # name: (distance mm, focal length mm, pixel pitch mm, image shape, aim Y, plate, volume, traverse dz)
    "phantom (thesis 2.1)": (
        1000.0,
        30.0,
        0.0025,
        (400, 400),
        0.0,
        "phantom-fine",
        ((-6, 6), (-7, 7), (-6, 6)),
        5.0,
    ),
    "campaign (600 mm, 7 px/mm)": (
        600.0,
        84.0,
        0.02,
        (400, 640),
        25.0,
        "design-dual-plane",
        ((-20, 20), (0, 50), (-20, 20)),
        15.0,
    ),
}


def main() -> None:
    for name, (dist, f_mm, pitch, shape, aim_y, plate_name, box, dz) in SETUPS.items():
        plate = PLATES[plate_name]
        volume = volume_points(*box, 9)
        print(f"\n{name}: plate {plate_name}, volume {box} mm")
        print("theta  dots(f/b)  fit_px  poly_1pos_px  poly_3pos_px  pinhole_px  two_plane_px  calib_s")
        for theta in (-60, -30, 0, 30, 60, 70):
            t = np.radians(theta)
            pos = (dist * np.sin(t), aim_y, dist * np.cos(t))
            truth = PinholeCamera.look_at(
                pos,
                (0.0, aim_y, 0.0),
                focal_length_mm=f_mm,
                pixel_pitch_mm=pitch,
                image_shape=shape,
                principal_point_px=None,
            )
            blur = defocus_sigma(truth.centre_mm, dist, 0.1, 0.7)
            light = uneven_illumination(shape, gradient=0.6, vignetting=0.3)
            placements = [PlatePlacement((0.0, aim_y, z)) for z in (-dz, 0.0, dz)]
            images = [
                render_plate(
                    truth,
                    plate,
                    p,
                    blur_sigma_px=blur,
                    illumination=light,
                    noise_std=2.0,
                    rng=np.random.default_rng(k),
                )
                for k, p in enumerate(placements)
            ]
            try:
                start = time.perf_counter()
                one = calibrate_view(
                    images[1], plate, placements=placements[1], view=f"{theta:+d}", view_angle_deg=theta
                )
                elapsed = time.perf_counter() - start
                three = calibrate_view(
                    images, plate, placements=placements, view=f"{theta:+d}", view_angle_deg=theta
                )
                pin = fit_camera(one.observations, shape, model="pinhole")
                two = fit_camera(one.observations, shape, model="two_plane")
            except Exception as exc:  # noqa: BLE001 - a benchmark reports, it does not stop
                print(f"{theta:+4d}   failed: {exc}")
                continue
            counts = one.observations[0].count_by_plane()
            acc = [reprojection_error(c.camera, truth, volume).rms_px for c in (one, three, pin, two)]
            print(
                f"{theta:+4d}   {counts['front']:3d}/{counts['back']:3d}   {one.report.rms_px:.3f}   "
                f"{acc[0]:10.3f}    {acc[1]:10.3f}   {acc[2]:9.3f}   {acc[3]:12.3f}   {elapsed:6.2f}"
            )


if __name__ == "__main__":
    main()
