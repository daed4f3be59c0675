"""A small synthetic forced campaign with a known truth, written in the campaign layout.

For every view angle it writes, with the run-file writer:

- ``calibration.h5``: frames of a dual-plane dot plate rendered by :func:`sim.plate.render_plate`
  through the view's true :class:`~reconstruction.cameras.pinhole.PinholeCamera` (``look_at`` the burner axis);
- ``forced.h5``: frames of a phase-dependent flame sampled at each frame's *true* phase, the pressures
  P1-P3 at 51.2 kS/s delayed by the DAQ filter, and the camera's exposure pulses
  (:func:`sim.exposure_pulses.exposure_voltage`) with the camera clock 50 ppm off the DAQ clock.

The flame. ``V(phi) = V0 (1 + m cos(phi - k x))``: a conical sheet (``ConicalSheetPhantom``) whose heat
release oscillates by ``m`` over the forcing cycle with a phase that varies across X (so the left and
right halves are out of step, the thesis's figure 5.11). It varies continuously with phase and is linear
in ``(1, cos phi, sin phi)``, so a frame is exactly ``R0 + cos(phi) Rc + sin(phi) Rs`` with the three
components rendered once per view by :func:`sim.render.render`, and the truth averaged over any set of
frames is ``V0 + mean(cos) Vc + mean(sin) Vs`` (:meth:`SyntheticCampaign.truth`).

Camera defects (``camera_defects = True``): the forced frames go through one
:class:`sim.camera_defects.CameraDefects` camera (seeded by ``seed``; its own random stream, so the
light of every frame is the same as without defects), and every view gets a ``dark.h5`` and a
``background.h5`` run, the campaign one ``flat.h5`` stepped through ``flat_gates_s`` with the level of
every frame in ``/camera/flat_level`` (s): what the correction chain needs (docs/preprocessing.md).

The acoustics. Two counter-rotating waves with a turning nodal line, in the convention of docs/conventions.md:
``p_k(t) = Re{(a+ e^{-i Omega t} e^{i theta_k} + a- e^{i Omega t} e^{-i theta_k}) e^{-i omega t}}``. The
true phase of sensor k is ``omega t - arg(c_k(t))`` (the analytic phase of ``p_k``), and the flame's is
P1's plus ``omega L / c`` (the acoustic delay over ``sensor_to_flame_mm``): the definition the pipeline
estimates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from foundation.layout import CampaignLayout
from foundation.runfile import RunWriter
from reconstruction.calibration import DualPlanePlate, PlatePlacement
from reconstruction.cameras.pinhole import PinholeCamera
from reconstruction.grid import Grid
from reconstruction.phantoms import ConicalSheetPhantom
from sim.camera_defects import CameraDefects
from sim.exposure_pulses import exposure_voltage
from sim.plate import render_plate
from sim.render import render

SENSOR_NAMES = ("P1", "P2", "P3")
FLOOR = 0.02
"""Flame values below this fraction of the sheet's peak are zero (also in the truth)."""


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
    modulation: float = 0.5
    phase_gradient_deg_per_mm: float = 9.0
    peak_counts: float = 2000.0
    truth_grid: Grid = field(default_factory=lambda: Grid((-10, 10), (0, 20), (-10, 10), voxels_per_mm=4))
    flame: ConicalSheetPhantom = field(
        default_factory=lambda: ConicalSheetPhantom(
            base_radius_mm=2.5, half_angle_deg=17.0, thickness_mm=2.0, length_mm=18.0,
            base_mm=(0.0, 1.0, 0.0), axis_clear_mm=0.8, threshold=0.0,
        )
    )  # fmt: skip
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
    def flame_components(self, grid: Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(V0, Vc, Vs)`` on ``grid``: ``V(phi) = V0 + cos(phi) Vc + sin(phi) Vs``."""
        x, y, z = grid.centres_mm()
        v0 = self.flame.evaluate(np.stack([x.ravel(), y.ravel(), z.ravel()], 1)).reshape(grid.shape)
        v0[v0 < FLOOR * v0.max()] = 0.0  # the sheet's far Gaussian tails: nothing to render
        k = np.radians(self.phase_gradient_deg_per_mm) * x
        m = self.modulation
        return (v0.astype(np.float32), (m * v0 * np.cos(k)).astype(np.float32),
                (m * v0 * np.sin(k)).astype(np.float32))  # fmt: skip

    def truth(self, grid: Grid, phases_deg: np.ndarray) -> np.ndarray:
        """The flame averaged over frames at ``phases_deg``, sampled on ``grid`` (float32)."""
        v0, vc, vs = self.flame_components(grid)
        ph = np.radians(np.asarray(phases_deg, dtype=np.float64))
        if ph.size == 0:
            return v0
        return v0 + np.float32(np.cos(ph).mean()) * vc + np.float32(np.sin(ph).mean()) * vs

    # -- acoustics -------------------------------------------------------------------------------
    def sensor_phasors(self, t_s: np.ndarray) -> np.ndarray:
        """``c_k(t)`` (samples, sensors), Pa."""
        t = np.asarray(t_s, dtype=np.float64)[:, None]
        theta = np.radians(np.asarray(self.sensor_angles_deg))[None, :]
        turn = self.nodal_drift_rad_s * t
        return self.a_plus_pa * np.exp(1j * (theta - turn)) + self.a_minus_pa * np.exp(-1j * (theta - turn))

    def pressure_pa(self, t_s: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """The sensors' pressures (samples, sensors) at times ``t_s``, with white noise if ``rng``."""
        t = np.asarray(t_s, dtype=np.float64)
        p = np.real(self.sensor_phasors(t) * np.exp(-2j * np.pi * self.freq_hz * t)[:, None])
        if rng is not None:
            p = p + self.pressure_noise_pa * rng.standard_normal(p.shape)
        return p

    @property
    def acoustic_delay_deg(self) -> float:
        return 360.0 * self.freq_hz * self.sensor_to_flame_mm * 1e-3 / self.speed_of_sound_m_s

    def true_flame_phase_deg(self, t_s: np.ndarray) -> np.ndarray:
        """The flame's phase at times ``t_s``: P1's analytic phase plus the acoustic delay, in [0, 360)."""
        t = np.asarray(t_s, dtype=np.float64)
        sensor = 2 * np.pi * self.freq_hz * t - np.angle(self.sensor_phasors(t)[:, 0])
        return np.mod(np.degrees(sensor) + self.acoustic_delay_deg, 360.0)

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
        components = self.flame_components(grid)
        cameras = [self.camera(theta) for theta in self.views_deg]
        rendered = [render(v, grid, cameras) for v in components]  # [component][view]
        gain = self.peak_counts / max(float((r0 + np.hypot(rc, rs)).max())
                                      for r0, rc, rs in zip(*rendered, strict=True))  # fmt: skip
        defects = CameraDefects(self.image_shape, seed=self.seed) if self.camera_defects else None
        if defects is not None:
            self._write_flat(layout, defects)
        for index, theta in enumerate(self.views_deg):
            self._write_calibration(layout, theta, cameras[index], rng)
            images = [gain * rendered[c][index] for c in range(3)]
            self._write_forced(layout, index, theta, images, rng, defects)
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

    def _write_frames(self, path: Path, kind: str, theta: float | None, frames: np.ndarray, **datasets) -> None:
        with RunWriter(path, kind, view_angle_deg=theta, overwrite=True) as run:
            run.create_frames(*self.image_shape, 12, frame_rate_hz=100.0, shutter_s=self.gate_s, trigger_time_s=0.0)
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

    def _write_forced(self, layout: CampaignLayout, index: int, theta: float, images, rng, defects=None) -> None:
        fs = self.sample_rate_hz
        starts = self.exposure_starts_s(index)
        centres = self.true_frame_times_s(index)
        n_samples = int(np.ceil((starts[-1] + 0.008) * fs))
        # sample k shows the input at (k - filter delay) / fs
        signal_t = (np.arange(n_samples) - self.filter_delay_samples) / fs
        pressure = self.pressure_pa(signal_t, rng).astype(np.float32)
        exposure = exposure_voltage(starts, self.gate_s, sample_rate_hz=fs, n_samples=n_samples,
                                    filter_delay_samples=self.filter_delay_samples).astype(np.float32)  # fmt: skip
        phase = np.radians(self.true_flame_phase_deg(centres))
        rows, cols = self.image_shape
        path = layout.run_path(theta, "forced")
        with RunWriter(path, "forced", view_angle_deg=theta, overwrite=True) as run:
            run.create_frames(rows, cols, 12, frame_rate_hz=self.frame_rate_hz, shutter_s=self.gate_s,
                              trigger_time_s=0.0)  # fmt: skip
            nominal = self.camera_delay_s + np.arange(self.n_frames) / self.frame_rate_hz + self.gate_s / 2
            for start in range(0, self.n_frames, 64):
                ph = phase[start : start + 64]
                mean = (images[0][None] + np.cos(ph)[:, None, None] * images[1][None]
                        + np.sin(ph)[:, None, None] * images[2][None])  # fmt: skip
                frames = np.clip(rng.poisson(np.clip(mean, 0, None)), 0, 4095).astype(np.uint16)
                run.append_frames(frames if defects is None else defects.apply(frames), nominal[start : start + 64])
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
