"""``ctc calib ...``: calibration diagnostics and simulated inputs for them.

    ctc calib simulate repeatability|refraction|blur|two-orientation --out DIR
    ctc calib repeatability IMAGES_OR_RUNS... --out DIR [--plate NAME] [--view-angle-deg THETA]
    ctc calib refraction --with A.npy B.npy --without A0.npy B0.npy --view-angle-deg 0 30 --out DIR
    ctc calib blur IMAGES_OR_RUNS... --out DIR
    ctc calib two-orientation TASK.toml --out DIR

Each analysis writes CSV tables, PNG figures and a short markdown summary into ``--out`` and prints a
one-object JSON summary. The CLI layer is the only place that knows the simulator: with a task or input
made by ``ctc calib simulate``, the true cameras are rebuilt and the accuracy against them is reported.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ctc.cli.arguments import (
    bounded,
    existing_file,
    finite_float,
    non_negative_float,
    non_negative_int,
    output_dir,
)
from ctc.cli.common import print_json
from foundation.errors import ConfigError

PLATE_HELP = "plate spec name (default design-dual-plane)"
OUT_HELP = "output folder: CSV tables, PNG figures and a markdown summary"
SMALL_SENSOR = {"pixel_pitch_mm": 0.04, "image_shape": (200, 320)}


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "calib", help="calibration diagnostics: repeatability, refraction, blur, two-orientation calibration"
    )
    sub = parser.add_subparsers(dest="calib_command", metavar="ANALYSIS", required=True)

    p = sub.add_parser("repeatability", help="plate repositioning precision from N placements")
    p.add_argument("inputs", nargs="+", type=existing_file, metavar="IMAGE_OR_RUN")
    p.add_argument("--plate", default="design-dual-plane", help=PLATE_HELP)
    p.add_argument(
        "--origin-mm", type=finite_float, nargs=3, default=(0.0, 25.0, 0.0), help="plate origin, global mm"
    )
    p.add_argument(
        "--view-angle-deg",
        type=finite_float,
        default=None,
        help="camera view angle, deg (default: the run file's)",
    )
    p.add_argument("--out", type=output_dir, required=True, help=OUT_HELP)
    p.set_defaults(func=run_repeatability)

    p = sub.add_parser("refraction", help="dot displacement by the enclosure and polynomial orders 2-5")
    p.add_argument(
        "--with",
        dest="with_glass",
        nargs="+",
        type=existing_file,
        required=True,
        metavar="IMAGE",
        help="plate images (or calibration runs) through the enclosure, one per view",
    )
    p.add_argument(
        "--without",
        dest="without_glass",
        nargs="+",
        type=existing_file,
        required=True,
        metavar="IMAGE",
        help="the same plate placements without the enclosure, one per view, same order",
    )
    p.add_argument(
        "--view-angle-deg",
        type=finite_float,
        nargs="+",
        required=True,
        help="the camera view angle of each view, deg, same order",
    )
    p.add_argument("--plate", default="design-dual-plane", help=PLATE_HELP)
    p.add_argument(
        "--origin-mm", type=finite_float, nargs=3, default=(0.0, 25.0, 0.0), help="plate origin, global mm"
    )
    p.add_argument("--out", type=output_dir, required=True, help=OUT_HELP)
    p.set_defaults(func=run_refraction)

    p = sub.add_parser("blur", help="blur of every dot (edge-spread sigma) and which views will fail")
    p.add_argument("inputs", nargs="+", type=existing_file, metavar="IMAGE_OR_RUN")
    p.add_argument("--dark-dots", action="store_true", help="dark dots on a bright plate")
    p.add_argument(
        "--traverse-mm",
        type=finite_float,
        nargs="+",
        default=None,
        help="the images are a traverse: the plate's offset (mm, along the view) in each; fits the "
        "depth of field",
    )
    p.add_argument("--out", type=output_dir, required=True, help=OUT_HELP)
    p.set_defaults(func=run_blur)

    p = sub.add_parser("two-orientation", help="wide views calibrated on a turned plate, one global frame")
    p.add_argument("task", type=existing_file, metavar="TASK.toml")
    p.add_argument("--out", type=output_dir, required=True, help=OUT_HELP)
    p.set_defaults(func=run_two_orientation)

    p = sub.add_parser("simulate", help="simulated inputs (with their truth) for the analyses")
    p.add_argument("what", choices=("repeatability", "refraction", "blur", "two-orientation"))
    p.add_argument(
        "--out", type=output_dir, required=True, help="output folder for the images and their truth"
    )
    p.add_argument(
        "--images", type=bounded(int, 2), default=20, help="repeatability: number of placements (>= 2)"
    )
    p.add_argument(
        "--sigma-mm", type=non_negative_float, default=0.05, help="repeatability: placement jitter (mm)"
    )
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed (default 0)")
    p.set_defaults(func=run_simulate)


# ------------------------------------------------------------------------------------------ analyses
def _truth(path: Path) -> dict | None:
    f = path.parent / "truth.json"
    return json.loads(f.read_text()) if f.exists() else None


def run_repeatability(args: argparse.Namespace) -> int:
    from reconstruction.calib_diagnostics.inputs import load_images
    from reconstruction.calib_diagnostics.repeatability import repeatability
    from reconstruction.calib_diagnostics.report import repeatability_outputs
    from reconstruction.calibration import PlatePlacement, observe_plate, plate_by_name

    plate = plate_by_name(args.plate)
    images = load_images(args.inputs)
    obs = [
        observe_plate(
            im.image,
            plate,
            PlatePlacement(tuple(args.origin_mm)),
            view=im.name,
            view_angle_deg=im.view_angle_deg if args.view_angle_deg is None else args.view_angle_deg,
        )
        for im in images
    ]
    result = repeatability(obs)
    files = repeatability_outputs(result, args.out)
    summary = result.summary()
    truth = _truth(args.inputs[0])
    if truth:
        summary["true_sigma_x_mm"], summary["true_sigma_y_mm"] = truth["sigma_x_mm"], truth["sigma_y_mm"]
    print_json({**summary, "files": [str(f) for f in files]})
    return 0


def run_refraction(args: argparse.Namespace) -> int:
    from reconstruction.calib_diagnostics.inputs import load_images
    from reconstruction.calib_diagnostics.refraction import displacement_map, order_residuals
    from reconstruction.calib_diagnostics.report import refraction_outputs
    from reconstruction.calibration import PlatePlacement, observe_plate, plate_by_name

    n = len(args.view_angle_deg)
    if len(args.with_glass) != n or len(args.without_glass) != n:
        raise ConfigError(
            f"--with ({len(args.with_glass)}), --without ({len(args.without_glass)}) and "
            f"--view-angle-deg ({n}) must list one entry per view"
        )
    plate = plate_by_name(args.plate)
    placement = PlatePlacement(tuple(args.origin_mm))
    with_im, without_im = load_images(args.with_glass), load_images(args.without_glass)
    truth = _truth(args.with_glass[0])
    maps, residuals = [], []
    for a, w, wo in zip(args.view_angle_deg, with_im, without_im, strict=True):
        ow = observe_plate(w.image, plate, placement, view=w.name, view_angle_deg=a)
        owo = observe_plate(wo.image, plate, placement, view=wo.name, view_angle_deg=a)
        maps.append(displacement_map(ow, owo, a))
        for obs, enclosure in ((ow, True), (owo, False)):
            true_cam = _sim_camera(truth, a, enclosure) if truth else None
            residuals += order_residuals([obs], w.image.shape, a, enclosure, truth=true_cam)
    files = refraction_outputs(maps, residuals, args.out, with_im[0].image.shape)
    print_json(
        {
            "views": [
                {
                    "view_angle_deg": m.view_angle_deg,
                    "dots": len(m.without_px),
                    "displacement_rms_px": m.rms_px,
                }
                for m in maps
            ],
            "files": [str(f) for f in files],
        }
    )
    return 0


def run_blur(args: argparse.Namespace) -> int:
    from reconstruction.calib_diagnostics.inputs import load_images
    from reconstruction.calib_diagnostics.report import blur_outputs
    from reconstruction.calib_diagnostics.sharpness import sharpness_map

    images = load_images(args.inputs)
    maps = [sharpness_map(im.image, dots_bright=not args.dark_dots, name=im.name) for im in images]
    files = blur_outputs(maps, args.out, images[0].image.shape)
    result = {"images": [m.summary() for m in maps]}
    if args.traverse_mm is not None:
        from reconstruction.calib_diagnostics.depth_of_field import fit_depth_of_field
        from reconstruction.calib_diagnostics.report import dof_outputs

        if len(args.traverse_mm) != len(images):
            raise ConfigError(f"--traverse-mm has {len(args.traverse_mm)} offsets for {len(images)} images")
        dof = fit_depth_of_field(
            [im.image for im in images], args.traverse_mm, dots_bright=not args.dark_dots
        )
        files += dof_outputs(dof, args.out)
        result["depth_of_field"] = {
            "sigma0_px": dof.sigma0_px,
            "k_px_per_mm": dof.k_px_per_mm,
            "focus_mm": dof.focus_mm,
        }
    print_json({**result, "files": [str(f) for f in files]})
    return 0


def run_two_orientation(args: argparse.Namespace) -> int:
    from reconstruction.calib_diagnostics.accuracy import volume_accuracy
    from reconstruction.calib_diagnostics.manifest import load_task
    from reconstruction.calib_diagnostics.report import two_orientation_figure, write_csv, write_summary
    from reconstruction.calib_diagnostics.two_orientation_task import run_task
    from reconstruction.calibration import plate_by_name

    task = load_task(args.task)
    result = run_task(task, args.task.parent)
    sim = task.simulation
    args.out.mkdir(parents=True, exist_ok=True)
    rows, lines = [], []
    for angle in sorted(result.calibrations):
        cal = result.calibrations[angle]
        acc = volume_accuracy(cal.camera, _sim_camera(sim, angle, True)).rms_px if sim else float("nan")
        single = result.single.get(angle)
        if isinstance(single, str):
            single_acc, note = float("nan"), "single orientation refused: " + single
        elif single is not None:
            single_acc = (
                volume_accuracy(single.camera, _sim_camera(sim, angle, True)).rms_px if sim else float("nan")
            )
            note = ""
        else:
            single_acc, note = float("nan"), ""
        rows.append((angle, cal.model, len(cal.world_mm), cal.report.rms_px, acc, single_acc, note))
        (args.out / f"camera_theta{angle:+03.0f}.json").write_text(json.dumps(cal.camera.to_dict(), indent=1))
    files = [write_csv(args.out / "two_orientation.csv", ["view_angle_deg", "model", "dots", "fit_rms_px",
                       "volume_rms_px", "single_orientation_volume_rms_px", "note"], rows)]  # fmt: skip
    files.append(two_orientation_figure([r[0] for r in rows], [r[3] for r in rows], [r[4] for r in rows],
                                        [r[5] for r in rows], args.out))  # fmt: skip
    links = []
    plate = plate_by_name(task.plate)
    for yaw, (angle, fit) in sorted(result.links.items()):
        err = None
        if sim:
            from reconstruction.calibration import PlatePlacement

            t = sim["turned_true"][f"{yaw:g}"]
            err = fit.dot_error_mm(plate, PlatePlacement(tuple(t["origin_mm"]), t["yaw_deg"]))
        links.append(
            {
                "turned_yaw_deg": yaw,
                "link_view_deg": angle,
                "link_rms_px": fit.rms_px,
                "pose_yaw_deg": fit.pose.yaw_deg,
                "pose_origin_mm": fit.pose.origin_mm.tolist(),
                "pose_dot_error_mm": err,
            }
        )
        lines.append(
            f"- turned plate (nominal yaw {yaw:+g} deg) linked through theta = {angle:+g}: residual "
            f"{fit.rms_px:.3f} px over {fit.n_dots} dots, yaw {fit.pose.yaw_deg:+.3f} deg"
            + (f", dot position error against the truth {err:.4f} mm" if err is not None else "")
        )
    lines += [
        "",
        "| theta | model | dots | fit RMS px | volume RMS px | single orientation px |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {r[0]:+g} | {r[1]} | {r[2]} | {r[3]:.4f} | {r[4]:.4f} | {r[5]:.4f} {r[6][:60]} |" for r in rows
    ]
    files.append(write_summary(args.out / "two_orientation.md", "Two-orientation calibration", lines))
    files += sorted(args.out.glob("camera_theta*.json"))
    print_json(
        {
            "views": [
                {
                    "view_angle_deg": r[0],
                    "model": r[1],
                    "fit_rms_px": r[3],
                    "volume_rms_px": r[4],
                    "single_orientation_volume_rms_px": r[5],
                }
                for r in rows
            ],
            "links": links,
            "out": str(args.out),
            "files": [str(f) for f in files],
        }
    )
    return 0


def _sim_camera(sim: dict, angle: float, enclosure: bool):
    from sim.calib_scenes import rig_camera

    return rig_camera(
        angle,
        enclosure=enclosure,
        pixel_pitch_mm=sim["pixel_pitch_mm"],
        image_shape=tuple(sim["image_shape"]),
    )


# ------------------------------------------------------------------------------------------ simulate
def run_simulate(args: argparse.Namespace) -> int:
    from reconstruction.calibration import PLATES, PlatePlacement
    from sim.calib_scenes import render_view, repositioning_set, rig_camera, traverse_placements

    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    plate = PLATES["design-dual-plane"]
    main = PlatePlacement((0.0, 25.0, 0.0))
    sim = {"pixel_pitch_mm": SMALL_SENSOR["pixel_pitch_mm"], "image_shape": list(SMALL_SENSOR["image_shape"])}
    written: list[str] = []

    def save(name: str, image: np.ndarray) -> None:
        np.save(out / name, image.astype(np.float32))
        written.append(str(out / name))

    if args.what == "repeatability":
        cam = rig_camera(0.0, enclosure=False, **SMALL_SENSOR)
        rs = repositioning_set(
            cam, plate, args.images, nominal=main, sigma_mm=args.sigma_mm, noise_std=6.0, seed=args.seed
        )
        for k, im in enumerate(rs.images):
            save(f"placement_{k:02d}.npy", im)
        off = rs.offsets_mm()
        truth = {
            **sim,
            "sigma_x_mm": float(off[:, 0].std(ddof=1)),
            "sigma_y_mm": float(off[:, 1].std(ddof=1)),
            "offsets_mm": off.tolist(),
        }
    elif args.what == "blur":
        offsets = [-30.0, -20.0, -10.0, 0.0, 10.0]  # +20 would put the plate's middle outside the glass
        cam = rig_camera(0.0, **SMALL_SENSOR)
        for d, p in zip(offsets, traverse_placements(main, offsets), strict=True):
            save(
                f"traverse_{d:+03.0f}mm.npy", render_view(cam, plate, p, rng=np.random.default_rng(args.seed))
            )
        truth = {**sim, "traverse_mm": offsets}
    elif args.what == "refraction":
        angles = (0.0, 30.0, 70.0)
        for a in angles:
            for enclosure in (True, False):
                cam = rig_camera(a, enclosure=enclosure, **SMALL_SENSOR)
                tag = "with" if enclosure else "without"
                save(
                    f"theta{a:+03.0f}_{tag}.npy",
                    render_view(cam, plate, main, rng=np.random.default_rng(args.seed)),
                )
        truth = {**sim, "view_angle_deg": list(angles)}
    else:
        steps = [-10.0, 0.0, 10.0]
        mp = traverse_placements(main, steps)
        views, turned_true = [], {}
        for sign in (1.0, -1.0):
            yaw = 40.0 * sign
            true_turned = PlatePlacement((0.6 * sign, 25.4, -0.5), yaw + 0.7 * sign)  # the turn is not exact
            turned_true[f"{yaw:g}"] = {
                "origin_mm": list(true_turned.origin_mm),
                "yaw_deg": true_turned.yaw_deg,
            }
            tp = traverse_placements(true_turned, steps)
            for angle, role in ((20.0 * sign, "link"), (70.0 * sign, "wide"), (30.0 * sign, "main")):
                cam = rig_camera(angle, **SMALL_SENSOR)
                entry = {"view_angle_deg": angle, "role": role}
                entry["main"] = [f"theta{angle:+03.0f}_main_{k}.npy" for k in range(len(steps))]
                for name, p in zip(entry["main"], mp, strict=True):
                    save(name, render_view(cam, plate, p))
                if role != "main":
                    entry["turned_yaw_deg"] = yaw
                    entry["turned"] = [f"theta{angle:+03.0f}_turned_{k}.npy" for k in range(len(steps))]
                    for name, p in zip(entry["turned"], tp, strict=True):
                        save(name, render_view(cam, plate, p))
                views.append(entry)
        truth = {**sim, "turned_true": turned_true}
        (out / "task.toml").write_text(_task_toml(steps, views, truth))
        written.append(str(out / "task.toml"))
    (out / "truth.json").write_text(json.dumps(truth, indent=1))
    print_json({"what": args.what, "out": str(out), "files": len(written)})
    return 0


def _task_toml(steps, views, truth) -> str:
    def value(v):
        return json.dumps(v)

    lines = [
        'plate = "design-dual-plane"',
        "main_origin_mm = [0.0, 25.0, 0.0]",
        f"traverse_mm = {value(steps)}",
        'model = "rational"',
        "",
    ]
    for v in views:
        lines.append("[[view]]")
        lines += [f"{k} = {value(x)}" for k, x in v.items()]
        lines.append("")
    lines.append("[simulation]")
    lines.append(f"pixel_pitch_mm = {truth['pixel_pitch_mm']}")
    lines.append(f"image_shape = {value(truth['image_shape'])}")
    for yaw, t in truth["turned_true"].items():
        lines.append(
            f'turned_true."{yaw}" = {{ origin_mm = {value(t["origin_mm"])}, yaw_deg = {t["yaw_deg"]} }}'
        )
    return "\n".join(lines) + "\n"
