"""A small synthetic forced campaign with a known truth, written in the campaign layout.

For every view angle it writes, with the run-file writer:

- ``calibration.h5``: frames of a dual-plane dot plate rendered by :func:`sim.plate.render_plate`
  through the view's true :class:`~reconstruction.cameras.pinhole.PinholeCamera` (``look_at`` the burner axis);
- ``forced.h5``: frames of the forced flame as it is at each frame's *true* time (gate centre), the pressures
  P1-P3 at 51.2 kS/s delayed by the DAQ filter, and the camera's exposure pulses
  (:func:`sim.exposure_pulses.exposure_voltage`) with the camera clock 50 ppm off the DAQ clock.

The flame is the simulated rig's: a :class:`sim.flame.VFlame` (here a small one, to fit the small
images) driven through :class:`sim.flame.FlameAcoustics` by the mode below, so its heat release
follows the pressure at the flame and its two halves respond in opposite senses to the transverse
velocity (they are out of step, the thesis's figure 5.11). The field is ``B0 + sum_k c_k(t) B_k`` with
five basis fields (:meth:`VFlame.basis`), so a frame is exactly the same sum of the five basis images
rendered once per view by :func:`sim.flame_camera.render_basis` (as the rig's flame camera does), and the truth averaged over any set of frames is
the field of their mean coefficients (:meth:`SyntheticCampaign.truth`).

Camera defects (``camera_defects = True``): the forced frames go through one
:class:`sim.camera_defects.CameraDefects` camera (seeded by ``seed``; its own random stream, so the
light of every frame is the same as without defects), and every view gets a ``dark.h5`` and a
``background.h5`` run, the campaign one ``flat.h5`` stepped through ``flat_gates_s`` with the level of
every frame in ``/camera/flat_level`` (s): what the correction chain needs (docs/preprocessing.md).

The acoustics are the rig's mode (:class:`sim.annulus.FixedMode`: the two waves given directly instead
of through the speakers), two counter-rotating waves with a turning nodal line, in the convention of
docs/conventions.md: ``p_k(t) = Re{(a+ e^{-i Omega t} e^{i theta_k} + a- e^{i Omega t} e^{-i theta_k})
e^{-i omega t}}`` (:func:`sim.annulus.envelopes`). The true phase of sensor k is ``omega t - arg(c_k(t))``
(the analytic phase of ``p_k``), and the flame's is P1's plus ``omega L / c`` (the acoustic delay over
``sensor_to_flame_mm``): the definition the pipeline estimates. So the flame sees P1's mode delayed by
that much.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from foundation.layout import CampaignLayout
from foundation.runfile import RunWriter
from reconstruction.calibration import DualPlanePlate, PlatePlacement
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.grid import Grid
from sim.annulus import FixedMode
from sim.camera_defects import CameraDefects
from sim.exposure_pulses import exposure_voltage
from sim.flame import FlameAcoustics, VFlame, combine
from sim.flame_camera import render_basis
from sim.plate import render_plate

SENSOR_NAMES = ("P1", "P2", "P3")
FLOOR = 0.02
"""Flame values below this fraction of the sheet's peak are zero (also in the truth)."""
SMALL_FLAME = VFlame(
    bluff_body_diameter_mm=5.0, half_angle_deg=17.0, thickness_mm=2.0, length_mm=18.0, base_mm=(0.0, 1.0, 0.0),
    heat_release_gain=0.4, transverse_gain=0.5, saturation_pa=100.0, heat_release_speed_m_s=100.0, cutoff=FLOOR,
)  # fmt: skip
"""A 5 mm bluff body's flame in a 20 mm cube, strongly modulated (saturated well below the mode's
pressure at the flame, so the response is steady as the nodal line turns)."""


@dataclass(frozen=True)
class SyntheticCampaign:
    """Parameters of the synthetic campaign (defaults: small enough for tests)."""

    views_deg: tuple[float, ...] = (-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0)
    image_shape: tuple[int, int] = (128, 128)
    px_per_mm: float = 4.0
    distance_mm: float = 600.0
    aim_y_mm: float = 10.0
    n_frames: int = 480
    frame_rate_hz: float = 10000.0
    gate_s: float = 50e-6
    camera_delay_s: float = 0.006
    drift_ppm: float = 50.0
    freq_hz: float = 955.0
    sample_rate_hz: float = 51200.0
    filter_delay_samples: float = 38.4
    sensor_angles_deg: tuple[float, float, float] = (0.0, 120.0, 240.0)
    a_plus_pa: float = 300.0
    a_minus_pa: float = 150.0
    nodal_drift_rad_s: float = 30.0
    pressure_noise_pa: float = 5.0
    sensor_to_flame_mm: float = 45.0
    speed_of_sound_m_s: float = 347.0
    peak_counts: float = 2000.0
    truth_grid: Grid = field(default_factory=lambda: Grid((-10, 10), (0, 20), (-10, 10), voxels_per_mm=4))
    flame: VFlame = SMALL_FLAME
    calibration_frames: int = 4
    seed: int = 1
    camera_defects: bool = False
    dark_frames: int = 32
    flat_frames_per_level: int = 32
    flat_gates_s: tuple[float, ...] = (5e-5, 1e-4, 2e-4, 3.333e-4, 5e-4, 1e-3)
    flat_counts_per_s: float = 3.3e6
    """Flat-field light, defect-free counts per second of gate (3300 counts at the longest gate)."""

    # -- geometry --------------------------------------------------------------------------------
    def camera(self, theta_deg: float) -> PinholeCamera:
        """The true camera of a view: ``distance_mm`` from the axis, aimed at it, ``px_per_mm`` there."""
        t = np.radians(theta_deg)
        pitch_mm = 0.02
        focal = self.px_per_mm * pitch_mm * self.distance_mm
        return PinholeCamera.look_at(
            (self.distance_mm * np.sin(t), self.aim_y_mm, self.distance_mm * np.cos(t)),
            (0.0, self.aim_y_mm, 0.0),
            focal_length_mm=focal,
            pixel_pitch_mm=pitch_mm,
            image_shape=self.image_shape,
        )

    @property
    def plate(self) -> DualPlanePlate:
        """A small dual-plane plate (7x7 + 6x6 dots, 4 mm pitch) that fills the small images."""
        return DualPlanePlate(
            front_shape=(7, 7), back_shape=(6, 6), pitch_mm=4.0, plane_gap_mm=2.0, dot_diameter_mm=1.0,
            origin_marker_diameter_mm=1.6, name="synthetic-small",
        )  # fmt: skip

    @property
    def placement(self) -> PlatePlacement:
        return PlatePlacement((0.0, self.aim_y_mm, 0.0))

    # -- flame -----------------------------------------------------------------------------------
    def flame_basis(self, grid: Grid) -> np.ndarray:
        """The flame's five basis fields on ``grid``: float32 ``(5, nx, ny, nz)``."""
        return self.flame.basis(grid, self.freq_hz)

    def frame_coefficients(self, t_s: np.ndarray) -> np.ndarray:
        """The flame's coefficients ``(n, 4)`` at times ``t_s`` (the rig's coupling of flame and mode)."""
        t = np.asarray(t_s, dtype=np.float64).reshape(-1)
        p, u, freq = self.flame_acoustics.at(t)
        return self.flame.coefficients(p, u, 2 * np.pi * freq * t)

    def truth(self, grid: Grid, frame_times_s: np.ndarray) -> np.ndarray:
        """The flame averaged over frames at ``frame_times_s`` (the mean flame for none), on ``grid`` (float32)."""
        basis = self.flame_basis(grid)
        t = np.asarray(frame_times_s, dtype=np.float64).reshape(-1)
        if t.size == 0:
            return basis[0]
        return combine(basis, self.frame_coefficients(t).mean(axis=0))

    # -- acoustics -------------------------------------------------------------------------------
    @property
    def mode(self) -> FixedMode:
        """The forced mode the sensors see."""
        return FixedMode(self.freq_hz, self.a_plus_pa, self.a_minus_pa, self.nodal_drift_rad_s)

    @property
    def flame_acoustics(self) -> FlameAcoustics:
        """The mode at the flame: P1's, delayed by the acoustic delay."""
        delay = np.exp(-1j * np.radians(self.acoustic_delay_deg))
        delayed = replace(self.mode, a_plus_pa=self.a_plus_pa * delay, a_minus_pa=self.a_minus_pa * delay)
        return FlameAcoustics(delayed, self.sensor_angles_deg[0])

    def pressure_pa(self, t_s: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """The sensors' pressures (samples, sensors) at times ``t_s``, with white noise if ``rng``."""
        p = self.mode.pressures_pa(t_s, self.sensor_angles_deg)
        if rng is not None:
            p = p + self.pressure_noise_pa * rng.standard_normal(p.shape)
        return p

    @property
    def acoustic_delay_deg(self) -> float:
        return 360.0 * self.freq_hz * self.sensor_to_flame_mm * 1e-3 / self.speed_of_sound_m_s

    def true_flame_phase_deg(self, t_s: np.ndarray) -> np.ndarray:
        """The flame's phase at times ``t_s``: P1's analytic phase plus the acoustic delay, in [0, 360)."""
        return np.degrees(self.flame_acoustics.phase_rad(t_s))

    # -- timing ----------------------------------------------------------------------------------
    def exposure_starts_s(self, view_index: int) -> np.ndarray:
        """True exposure starts on the DAQ clock: the camera's clock runs ``drift_ppm`` slow."""
        period = (1.0 / self.frame_rate_hz) * (1.0 + self.drift_ppm * 1e-6)
        latency = self.camera_delay_s + 3e-6 * view_index  # a few us of trigger latency per run
        return latency + period * np.arange(self.n_frames)

    def true_frame_times_s(self, view_index: int) -> np.ndarray:
        """Gate centres on the DAQ clock."""
        return self.exposure_starts_s(view_index) + self.gate_s / 2

    # -- writing ---------------------------------------------------------------------------------
    def write(self, root: str | Path) -> CampaignLayout:
        """Write every view's calibration and forced runs under ``root`` and a matching ``process.toml``."""
        layout = CampaignLayout(Path(root))
        rng = np.random.default_rng(self.seed)
        grid = self.truth_grid
        cameras = [self.camera(theta) for theta in self.views_deg]
        basis = self.flame_basis(grid)
        rendered = np.stack(
            [render_basis(basis, grid, camera, depth_blur=False) for camera in cameras]
        )  # [view][field]
        brightest = (
            rendered[:, 0]
            + np.hypot(rendered[:, 1], rendered[:, 2])
            + np.hypot(rendered[:, 3], rendered[:, 4])
        )
        gain = self.peak_counts / float(brightest.max())
        defects = CameraDefects(self.image_shape, seed=self.seed) if self.camera_defects else None
        if defects is not None:
            self._write_flat(layout, defects)
        for index, theta in enumerate(self.views_deg):
            self._write_calibration(layout, theta, cameras[index], rng)
            self._write_forced(layout, index, theta, gain * rendered[index], rng, defects)
            if defects is not None:
                for kind, stack in (("dark", defects.dark_stack), ("background", defects.background_stack)):
                    self._write_frames(layout.run_path(theta, kind), kind, theta, stack(self.dark_frames))
        (layout.root / "process.toml").write_text(self.process_toml(), encoding="utf-8")
        return layout

    def _write_calibration(self, layout: CampaignLayout, theta: float, camera, rng) -> None:
        path = layout.run_path(theta, "calibration")
        with RunWriter(path, "calibration", view_angle_deg=theta, overwrite=True) as run:
            rows, cols = self.image_shape
            run.create_frames(rows, cols, 12, frame_rate_hz=50.0, shutter_s=1e-3, trigger_time_s=0.0)
            for _ in range(self.calibration_frames):
                image = render_plate(camera, self.plate, self.placement, blur_sigma_px=0.7, noise_std=2.0,
                                     rng=rng, dot_level=2000.0, plate_level=200.0)  # fmt: skip
                run.append_frames(np.clip(np.rint(image), 0, 4095).astype(np.uint16))

    def _write_frames(
        self, path: Path, kind: str, theta: float | None, frames: np.ndarray, **datasets
    ) -> None:
        with RunWriter(path, kind, view_angle_deg=theta, overwrite=True) as run:
            run.create_frames(
                *self.image_shape, 12, frame_rate_hz=100.0, shutter_s=self.gate_s, trigger_time_s=0.0
            )
            run.append_frames(frames)
            for name, (data, units) in datasets.items():
                run.write_dataset(f"camera/{name}", data, units)

    def _write_flat(self, layout: CampaignLayout, defects: CameraDefects) -> None:
        """The campaign's flat run: uniform light with shot noise at each gate width."""
        rng = np.random.default_rng(self.seed + 2)
        n = self.flat_frames_per_level
        stacks, levels = [], []
        for gate_s in self.flat_gates_s:
            light = rng.poisson(self.flat_counts_per_s * gate_s, size=(n, *self.image_shape))
            stacks.append(defects.apply(light, glow=False))
            levels += [gate_s] * n
        self._write_frames(layout.run_path(None, "flat"), "flat", None, np.concatenate(stacks),
                           flat_level=(np.asarray(levels), "s"))  # fmt: skip

    def _write_forced(
        self, layout: CampaignLayout, index: int, theta: float, images, rng, defects=None
    ) -> None:
        fs = self.sample_rate_hz
        starts = self.exposure_starts_s(index)
        centres = self.true_frame_times_s(index)
        n_samples = int(np.ceil((starts[-1] + 0.008) * fs))
        # sample k shows the input at (k - filter delay) / fs
        signal_t = (np.arange(n_samples) - self.filter_delay_samples) / fs
        pressure = self.pressure_pa(signal_t, rng).astype(np.float32)
        exposure = exposure_voltage(starts, self.gate_s, sample_rate_hz=fs, n_samples=n_samples,
                                    filter_delay_samples=self.filter_delay_samples).astype(np.float32)  # fmt: skip
        coefficients = self.frame_coefficients(centres)
        rows, cols = self.image_shape
        path = layout.run_path(theta, "forced")
        with RunWriter(path, "forced", view_angle_deg=theta, overwrite=True) as run:
            run.create_frames(rows, cols, 12, frame_rate_hz=self.frame_rate_hz, shutter_s=self.gate_s,
                              trigger_time_s=0.0)  # fmt: skip
            nominal = self.camera_delay_s + np.arange(self.n_frames) / self.frame_rate_hz + self.gate_s / 2
            for start in range(0, self.n_frames, 64):
                mean = images[0][None] + np.tensordot(coefficients[start : start + 64], images[1:], axes=1)
                frames = np.clip(rng.poisson(np.clip(mean, 0, None)), 0, 4095).astype(np.uint16)
                run.append_frames(
                    frames if defects is None else defects.apply(frames), nominal[start : start + 64]
                )
            run.write_dataset("daq/pressure_pa", pressure, "Pa")
            run.write_dataset("daq/exposure_v", exposure, "V")
            run.set_attrs("daq", sample_rate_hz=fs, filter_delay_samples=self.filter_delay_samples,
                          sensor_names=list(SENSOR_NAMES), sensor_angles_deg=np.asarray(self.sensor_angles_deg))  # fmt: skip
            run.set_attrs("forcing", freq_hz=self.freq_hz)

    def process_toml(self) -> str:
        """A processing config for this campaign (coarse grid, its plate, a pinhole model)."""
        plate = self.plate
        g = self.truth_grid
        return f"""# processing config for the synthetic campaign (ctc process --config)
[phase]
bins = 12
reference_sensor = "P1"
sensor_to_flame_mm = {self.sensor_to_flame_mm}
speed_of_sound_m_s = {self.speed_of_sound_m_s}

[grid]
x_mm = [{g.x_mm[0]}, {g.x_mm[1]}]
y_mm = [{g.y_mm[0]}, {g.y_mm[1]}]
z_mm = [{g.z_mm[0]}, {g.z_mm[1]}]
voxels_per_mm = {g.voxels_per_mm / 2}

[reconstruction]
method = "mart"
iterations = 5
smooth_sigma_voxels = 0.0

[calibration]
model = "pinhole"
placement_origin_mm = [0.0, {self.aim_y_mm}, 0.0]
residual_limit_px = 0.3

[calibration.plate_spec]
front_shape = [{plate.front_shape[0]}, {plate.front_shape[1]}]
back_shape = [{plate.back_shape[0]}, {plate.back_shape[1]}]
pitch_mm = {plate.pitch_mm}
plane_gap_mm = {plate.plane_gap_mm}
dot_diameter_mm = {plate.dot_diameter_mm}
origin_marker_diameter_mm = {plate.origin_marker_diameter_mm}
name = "{plate.name}"

[averaging]
chunk_frames = 64
"""
