"""Do the rescued +-70 degree views help the reconstruction? Q of 15 views against 13.

The flame (the reference phantom scaled to the campaign volume) is rendered at 310 nm through the
refracted cameras of all 15 hinge positions (-70..+70 in 10 degree steps). The 13 inner views are
reconstructed with cameras (``--model``: rational by default, or polynomial; order 3) fitted to the exact
550 nm projection of a grid over the volume, i.e. calibrations as good as a traverse makes them; the two
wide views with their two-orientation calibrations (same model) from rendered plate images
(``calibrate_wide``). MART, 5 iterations, on a reduced grid (1 voxel/mm), Q against the phantom.

    python benchmarks/bench_calib_rescue.py [--model polynomial]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from reconstruction.calib_diagnostics.accuracy import RECONSTRUCTION_VOLUME_MM, volume_accuracy
from reconstruction.calib_diagnostics.two_orientation import (
    along_normal,
    calibrate_wide_view,
    link_joint,
    observe_turned,
)
from reconstruction.calibration import PLATES, PlatePlacement, calibrate_view, observe_plate, volume_points
from reconstruction.cameras.errors import CalibrationError
from reconstruction.cameras.polynomial import PolynomialCamera
from reconstruction.cameras.rational import RationalCamera
from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom
from reconstruction.quality import quality
from reconstruction.reconstruct import reconstruct
from sim.calib_scenes import render_view, rig_camera, traverse_placements
from sim.render import render

PLATE = PLATES["design-dual-plane"]
SMALL = {"pixel_pitch_mm": 0.04, "image_shape": (200, 320)}
STEPS = (-10.0, 0.0, 10.0)
MAIN = PlatePlacement((0.0, 25.0, 0.0))


def calibrate_wide(
    sign: float, turned_yaw_deg: float = 40.0, link_deg: float = 20.0, model: str = "rational"
):
    """Two-orientation calibration of the view at ``70 * sign`` and, for comparison, its single one."""
    yaw, link, wide = turned_yaw_deg * sign, link_deg * sign, 70.0 * sign
    true_turned = PlatePlacement((0.6 * sign, 25.4, -0.5), yaw + 0.7 * sign)
    main, turned = traverse_placements(MAIN, STEPS), traverse_placements(true_turned, STEPS)
    cl, cw = rig_camera(link, **SMALL), rig_camera(wide, **SMALL)
    m_link = [observe_plate(render_view(cl, PLATE, p), PLATE, p, view_angle_deg=link) for p in main]
    t_link = along_normal(
        [observe_turned(render_view(cl, PLATE, p), PLATE, link, yaw, "link") for p in turned], STEPS
    )
    fit, _ = link_joint(m_link, t_link, cl.image_shape, PlatePlacement(MAIN.origin_mm, yaw), model=model)
    wide_main = [render_view(cw, PLATE, p) for p in main]
    t_wide = along_normal(
        [observe_turned(render_view(cw, PLATE, p), PLATE, wide, yaw, "wide") for p in turned], STEPS
    )
    two = calibrate_wide_view(
        t_wide,
        cw.image_shape,
        fit.pose,
        plate=PLATE,
        main_images=wide_main,
        main_placements=main,
        model=model,
    )
    try:
        single = calibrate_view(wide_main, PLATE, placements=main, view_angle_deg=wide, model=model).camera
    except CalibrationError:
        single = None
    return two.camera, single


def reference_calibration(angle: float, model: str = "rational") -> PolynomialCamera | RationalCamera:
    """A camera (``model``, order 3, numerators quadratic in Z) fitted to the exact 550 nm projection of a
    grid over the volume: the best that model can do there."""
    cam = rig_camera(angle, **SMALL)
    pts = volume_points(*RECONSTRUCTION_VOLUME_MM, 9)
    pts = pts[cam.enclosure.radius_of(pts) < cam.enclosure.inner_radius_mm - 2.0]
    uv = cam.project(pts)
    ok = np.all(np.isfinite(uv), axis=1)
    fit = {"polynomial": PolynomialCamera.fit, "rational": RationalCamera.fit}[model]
    return fit(pts[ok], uv[ok], cam.image_shape, 3, z_order=2)


def run(voxels_per_mm: float = 1.0, iterations: int = 5, model: str = "rational") -> dict:
    t0 = time.time()
    angles = [float(a) for a in range(-70, 71, 10)]
    grid = Grid((-20.0, 20.0), (0.0, 50.0), (-20.0, 20.0), voxels_per_mm)
    truth = ConicalSheetPhantom().scaled(3.0, base_mm=(0.0, 5.0, 0.0)).sample(grid)
    flame_cams = [
        rig_camera(a, wavelength_nm=310.0, **SMALL).tabulated((-21.0, -1.0, -21.0), (21.0, 51.0, 21.0), 2.0)
        for a in angles
    ]
    images = render(truth, grid, flame_cams, sigma_px=0.7)
    cams = {a: reference_calibration(a, model) for a in angles[1:-1]}
    wide = {s: calibrate_wide(s, model=model) for s in (-1.0, 1.0)}
    out = {"wide_accuracy_px": {}, "wide_single_accuracy_px": {}}
    for s, (two, single) in wide.items():
        a = 70.0 * s
        out["wide_accuracy_px"][a] = volume_accuracy(two, rig_camera(a, **SMALL)).rms_px
        out["wide_single_accuracy_px"][a] = (
            None if single is None else volume_accuracy(single, rig_camera(a, **SMALL)).rms_px
        )
    inner = list(range(1, 14))
    rec13 = reconstruct(
        [images[i] for i in inner],
        [cams[angles[i]] for i in inner],
        grid,
        iterations=iterations,
        progress=False,
    )
    cams15 = [wide[-1.0][0]] + [cams[angles[i]] for i in inner] + [wide[1.0][0]]
    rec15 = reconstruct(images, cams15, grid, iterations=iterations, progress=False)
    out.update(q13=quality(rec13, truth), q15=quality(rec15, truth), seconds=time.time() - t0)
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=("rational", "polynomial"), default="rational")
    print(run(model=parser.parse_args().model))
