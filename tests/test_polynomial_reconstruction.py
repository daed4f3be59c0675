"""Polynomial cameras fitted from rendered plate images reconstruct as well as the true pinholes."""

from __future__ import annotations

import numpy as np
from recon_setup import clean_quality, thesis_setup

from reconstruction import PLATES, PolynomialCamera, calibrate_view, quality, reconstruct
from sim.plate import render_plate, uneven_illumination


def test_polynomial_cameras_from_rendered_plates_give_q_within_002_of_pinhole():
    grid, truth, pinholes, images = thesis_setup()
    plate = PLATES["phantom-fine"]
    cameras = []
    for k, pinhole in enumerate(pinholes):
        image = render_plate(
            pinhole,
            plate,
            None,
            blur_sigma_px=0.8,
            noise_std=2.0,
            illumination=uneven_illumination(pinhole.image_shape, gradient=0.6, vignetting=0.3),
            rng=np.random.default_rng(k),
        )
        calibration = calibrate_view(image, plate, view=f"view {k}")
        assert isinstance(calibration.camera, PolynomialCamera)
        cameras.append(calibration.camera)
    q_polynomial = quality(reconstruct(images, cameras, grid, progress=False), truth)
    q_pinhole = clean_quality("thesis")
    assert q_pinhole >= 0.95
    assert abs(q_polynomial - q_pinhole) <= 0.02, (q_polynomial, q_pinhole)
