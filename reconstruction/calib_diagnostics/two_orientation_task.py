"""Run a two-orientation calibration task (see :mod:`reconstruction.calib_diagnostics.manifest`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from reconstruction.calib_diagnostics.inputs import load_images
from reconstruction.calib_diagnostics.manifest import TwoOrientationTask
from reconstruction.calib_diagnostics.two_orientation import (
    LinkFit,
    along_normal,
    calibrate_wide_view,
    link_joint,
    observe_turned,
)
from reconstruction.calibration.plate import PlatePlacement, plate_by_name
from reconstruction.calibration.view import ViewCalibration, fit_camera, observe_plate
from reconstruction.cameras.errors import CalibrationError


@dataclass(frozen=True)
class TaskResult:
    calibrations: dict[float, ViewCalibration]  # by view angle
    links: dict[float, tuple[float, LinkFit]]  # turned yaw -> (link view angle, fit)
    single: dict[float, ViewCalibration | str]  # wide views calibrated on the main orientation alone


def run_task(task: TwoOrientationTask, base: Path) -> TaskResult:
    """Calibrate every view of ``task`` (image paths relative to ``base``) into the global frame."""
    plate = plate_by_name(task.plate)
    main_base = PlatePlacement(tuple(task.main_origin_mm))
    steps = task.traverse_mm
    main_pl = [main_base.shifted(tuple(float(d) * main_base.normal)) for d in steps]

    def images(names):
        return [im.image for im in load_images([base / n for n in names])]

    def main_obs(v):
        return [
            observe_plate(
                im, plate, p, view=f"theta={v.view_angle_deg:+g} main {k}", view_angle_deg=v.view_angle_deg
            )
            for k, (im, p) in enumerate(zip(images(v.main), main_pl, strict=True))
        ]

    def turned_obs(v):
        obs = [
            observe_turned(
                im, plate, v.view_angle_deg, v.turned_yaw_deg, f"theta={v.view_angle_deg:+g} turned {k}"
            )
            for k, im in enumerate(images(v.turned))
        ]
        return along_normal(obs, steps)

    calibrations: dict[float, ViewCalibration] = {}
    links: dict[float, tuple[float, LinkFit]] = {}
    single: dict[float, ViewCalibration | str] = {}
    for v in task.view:
        if v.role == "main":
            obs = main_obs(v)
            calibrations[v.view_angle_deg] = fit_camera(
                obs, _shape(v, base), model=task.model, view=f"theta={v.view_angle_deg:+g}"
            )
        elif v.role == "link":
            nominal = PlatePlacement(tuple(task.main_origin_mm), v.turned_yaw_deg)
            fit, cal = link_joint(
                main_obs(v),
                turned_obs(v),
                _shape(v, base),
                nominal,
                model=task.model,
                view=f"theta={v.view_angle_deg:+g}",
            )
            links[v.turned_yaw_deg] = (v.view_angle_deg, fit)
            calibrations[v.view_angle_deg] = cal
    for v in task.view:
        if v.role != "wide":
            continue
        pose = links[v.turned_yaw_deg][1].pose
        main_images = images(v.main) if v.main else []
        calibrations[v.view_angle_deg] = calibrate_wide_view(
            turned_obs(v),
            _shape(v, base),
            pose,
            plate=plate,
            main_images=main_images,
            main_placements=main_pl if main_images else [],
            model=task.model,
            view=f"theta={v.view_angle_deg:+g}",
        )
        if main_images:
            try:
                obs = [
                    observe_plate(
                        im,
                        plate,
                        p,
                        view=f"theta={v.view_angle_deg:+g} main {k}",
                        view_angle_deg=v.view_angle_deg,
                    )
                    for k, (im, p) in enumerate(zip(main_images, main_pl, strict=True))
                ]
                single[v.view_angle_deg] = fit_camera(
                    obs, _shape(v, base), model=task.model, view=f"theta={v.view_angle_deg:+g}"
                )
            except CalibrationError as exc:
                single[v.view_angle_deg] = str(exc)
    return TaskResult(calibrations, links, single)


def _shape(v, base: Path) -> tuple[int, int]:
    names = v.main or v.turned
    return load_images([base / names[0]])[0].image.shape
