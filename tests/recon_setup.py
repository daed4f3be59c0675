"""Shared, cached set-ups for the reconstruction tests (rendered once per test session)."""

from __future__ import annotations

from functools import cache

import numpy as np

from reconstruction import Grid, PinholeCamera, reference_phantom
from sim.render import render


def phantom_camera(
    theta_deg: float, distance_mm: float = 1000.0, image_shape: tuple[int, int] = (400, 400)
) -> PinholeCamera:
    """One of the thesis's phantom-study cameras at ``theta_deg``: f = 30 mm, 2.5 um pixels, centred."""
    rows, cols = image_shape
    t = np.radians(theta_deg)
    return PinholeCamera.look_at(
        (distance_mm * np.sin(t), 0.0, distance_mm * np.cos(t)),
        (0.0, 0.0, 0.0),
        focal_length_mm=30.0,
        pixel_pitch_mm=0.0025,
        image_shape=image_shape,
        principal_point_px=(cols / 2, rows / 2),
    )


def arc_cameras(
    n_views: int = 13,
    arc_deg: float = 120.0,
    distance_mm: float = 1000.0,
    image_shape: tuple[int, int] = (400, 400),
) -> list[PinholeCamera]:
    """The thesis's phantom-study cameras: ``n_views`` evenly over ``arc_deg``."""
    return [
        phantom_camera(theta, distance_mm, image_shape)
        for theta in np.linspace(-arc_deg / 2, arc_deg / 2, n_views)
    ]


THESIS_GRID = Grid(x_mm=(-6, 6), y_mm=(-7, 7), z_mm=(-6, 6), voxels_per_mm=8)


@cache
def thesis_setup():
    """(grid, truth, cameras, images): the reference phantom seen by 13 views over 120 degrees."""
    truth = reference_phantom(THESIS_GRID)
    cams = arc_cameras()
    images = render(truth, THESIS_GRID, cams)
    return THESIS_GRID, truth, cams, images


SMALL_GRID = Grid(x_mm=(-3, 3), y_mm=(-3.5, 3.5), z_mm=(-3, 3), voxels_per_mm=8)


@cache
def small_setup():
    """The thesis set-up at half scale (phantom and domain halved, same cameras): 48 x 56 x 48 voxels."""
    from reconstruction import ConicalSheetPhantom

    truth = ConicalSheetPhantom().scaled(0.5).sample(SMALL_GRID)
    cams = arc_cameras()
    return SMALL_GRID, truth, cams, render(truth, SMALL_GRID, cams)


@cache
def clean_quality(setup_name: str, **options) -> float:
    """Q of a reconstruction of a named set-up's clean images (memoised: tests share the results)."""
    from reconstruction import quality, reconstruct

    grid, truth, cams, images = {"thesis": thesis_setup, "small": small_setup}[setup_name]()
    if "view_order" in options:
        options["view_order"] = list(options["view_order"])
    return quality(reconstruct(images, cams, grid, progress=False, **options), truth)
