"""Serve the devices an acquisition drives besides the flows: camera, pressure DAQ, function generator.

:mod:`sim.serve` starts the Alicat bus, the relay and the rig-state link; the starters here add, for
config entries whose endpoint is ``sim://...``:

- the simulated camera (``sim/camera_server.py``) on the simulator link (``camera.endpoint`` becomes
  ``tcp://127.0.0.1:PORT``);
- the simulated DAQ (``sim/daq.py``) on the same link (``daq.endpoint`` becomes ``127.0.0.1:PORT``). Its
  counter pulse on ``daq.start_trigger`` also triggers the camera, as the TTL from the DAQ's counter
  output does on the rig (``camera.sync_master = "daq"``); its exposure channel records the camera's
  exposure pulses; its pressure channels carry the acoustic field (below) through the Kulite chain;
- the TGA1244 emulator on a pty (``fgen.resource`` becomes ``ASRL/dev/pts/N::INSTR``).

The acoustic field here is a stand-in until the simulated annulus (``sim/annulus.py``, the forcing
helper's) is merged: each speaker ``s`` at azimuth ``alpha_s`` driven with ``V_s`` (real Vpp) at phase
``phi_s`` adds ``gain_pa_per_vpp * V_s / 2 * cos(theta_k - alpha_s) * cos(2 pi f t + phi_s)`` at the
sensor at ``theta_k``: a first azimuthal mode, standing or spinning depending on the drives. It is
enough for the sequencer's pressure-amplitude interlock and for recording pressure with the frames;
mode analysis and tuning use the real model.

:func:`register_starters` appends these starters to :data:`sim.serve.STARTERS` (idempotent); the
command-line modules that acquire call it at import.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from ctc.kulite import volts_from_pressure
from sim import serve
from sim.camera_server import SimCamera, serve_camera
from sim.daq import SimDaq
from sim.tga1244 import TGA1244Emulator

log = logging.getLogger(__name__)

GAIN_PA_PER_VPP = 400.0
"""Stand-in acoustic response: mode amplitude (Pa) per real Vpp on one speaker pair."""
TTL_HIGH_V = 5.0


class ExposureSignal:
    """The camera's exposure output as a voltage at given times: high during each exposure."""

    def __init__(self, camera: SimCamera) -> None:
        self.camera = camera

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        starts, gate_s = self.camera.exposures()
        out = np.zeros_like(t_s)
        if starts.size == 0 or gate_s <= 0:
            return out
        index = np.searchsorted(starts, t_s, side="right") - 1
        valid = index >= 0
        inside = np.zeros_like(valid)
        inside[valid] = t_s[valid] < starts[index[valid]] + gate_s
        out[inside] = TTL_HIGH_V
        return out


class SpeakerField:
    """Pressure at each sensor from the function generator's outputs (the stand-in described above)."""

    def __init__(self, fgen: TGA1244Emulator, speaker_azimuths_deg: list[float], channels: list[int]) -> None:
        self.fgen = fgen
        self.speakers = list(zip(channels, np.radians(speaker_azimuths_deg), strict=True))

    def pressure_pa(self, theta_deg: float, t_s: np.ndarray) -> np.ndarray:
        outputs = self.fgen.outputs()
        theta = math.radians(theta_deg)
        p = np.zeros_like(t_s)
        for channel, alpha in self.speakers:
            out = outputs[channel]
            if not out.output_on or out.amplitude_vpp <= 0:
                continue
            weight = GAIN_PA_PER_VPP * out.amplitude_vpp / 2.0 * math.cos(theta - alpha)
            p += weight * np.cos(2 * np.pi * out.freq_hz * t_s + math.radians(out.phase_deg))
        return p


class DarkFrameBank:
    """Dark frames (offset + read noise) drawn once per image shape and replayed in a fixed order.

    Rendering fresh noise for every frame holds the simulator's interpreter for long stretches while a
    large recording downloads, which delays the other simulated devices (the relay's heartbeat); a bank
    costs a copy per frame. The flame renderer replaces this source where flames are wanted.
    """

    def __init__(self, size: int = 16, offset_counts: float = 40.0, noise_counts: float = 3.0, seed: int = 0):
        self.size = size
        self.offset_counts = offset_counts
        self.noise_counts = noise_counts
        self.seed = seed
        self.shape: tuple[int, int] | None = None
        self._bank: np.ndarray | None = None
        self._next = 0

    def for_shape(self, shape: tuple[int, int]) -> DarkFrameBank:
        if self.shape != shape:
            rng = np.random.default_rng(self.seed)
            noise = rng.normal(self.offset_counts, self.noise_counts, size=(self.size, *shape))
            self._bank = np.clip(np.rint(noise), 0, 4095).astype(np.uint16)
            self.shape = shape
        return self

    def __call__(self, times_s: np.ndarray) -> np.ndarray:
        assert self._bank is not None
        index = (self._next + np.arange(len(times_s))) % self.size
        self._next = int(index[-1] + 1) if len(index) else self._next
        return self._bank[index]


class BankedCamera(SimCamera):
    """The simulated camera with :class:`DarkFrameBank` frames sized to the configured resolution."""

    def __init__(self, clock, seed: int = 0) -> None:
        self.bank = DarkFrameBank(seed=seed)
        super().__init__(clock, self._frames, seed=seed)
        self._shape: tuple[int, int] = (0, 0)

    def configure(self, settings: dict[str, Any]) -> None:
        super().configure(settings)
        self._shape = (int(settings["rows"]), int(settings["cols"]))

    def _frames(self, times_s: np.ndarray) -> np.ndarray:
        return self.bank.for_shape(self._shape)(times_s)


def start_camera(ctx: serve.ServeContext) -> None:
    """The simulated camera on the simulator link, for ``camera.endpoint = "sim://..."``."""
    if ctx.rig.camera.backend != "sim" or not serve.is_sim_endpoint(ctx.rig.camera.endpoint):
        return
    camera = BankedCamera(ctx.model.clock, seed=ctx.rig.sim.seed if ctx.rig.sim else 0)
    serve_camera(ctx.link, camera)
    ctx.devices["camera"] = camera
    host, port = ctx.link.address
    ctx.set("camera.endpoint", f"tcp://{host}:{port}")


def start_fgen(ctx: serve.ServeContext) -> None:
    """The TGA1244 emulator on a pty, for ``fgen.resource = "sim://..."``."""
    if not serve.is_sim_endpoint(ctx.rig.fgen.resource):
        return
    commands = ctx.rig.fgen.commands
    emulator = TGA1244Emulator(
        high_z_token=commands.high_z_token, freq_mnemonic=commands.freq_mnemonic, readback=commands.readback
    ).start()
    ctx.stack.callback(emulator.close)
    ctx.devices["fgen"] = emulator
    ctx.set("fgen.resource", emulator.resource_name)


def start_daq(ctx: serve.ServeContext) -> None:
    """The simulated DAQ on the simulator link, for ``daq.backend = "sim"`` and a ``sim://`` endpoint."""
    rig = ctx.rig
    if rig.daq.backend != "sim" or not serve.is_sim_endpoint(rig.daq.endpoint):
        return
    camera: SimCamera | None = ctx.devices.get("camera")
    fgen: TGA1244Emulator | None = ctx.devices.get("fgen")
    exposure = ExposureSignal(camera) if camera is not None else None
    field = SpeakerField(fgen, rig.speakers.azimuths_deg, rig.speakers.channels) if fgen else None

    def source(t_s: np.ndarray) -> dict[str, np.ndarray]:
        volts: dict[str, np.ndarray] = {}
        if exposure is not None:
            volts[rig.daq.exposure_channel] = exposure(t_s)
        for sensor in rig.sensors:
            p = field.pressure_pa(sensor.azimuth_deg, t_s) if field is not None else np.zeros_like(t_s)
            volts[sensor.channel] = volts_from_pressure(
                p,
                zero_v=sensor.zero_v,
                amplifier_gain=sensor.amplifier_gain,
                sensitivity_mv_per_pa=sensor.sensitivity_mv_per_pa,
            )
        return volts

    def on_pulse(counter: str, terminal: str | None, high_time_s: float, time_s: float) -> None:
        # the counter output is wired to the camera's trigger input and to the DAQ's start trigger
        if camera is not None and terminal == rig.daq.start_trigger:
            camera.trigger(time_s)

    def on_line(line: str, level: bool, time_s: float) -> None:
        if line == rig.solenoid.line:
            ctx.model.write_heartbeat(level)

    daq = SimDaq(
        ctx.model.clock,
        source,
        filter_delay_samples=rig.daq.filter_delay_samples,
        on_pulse=on_pulse,
        on_line=on_line,
        seed=rig.sim.seed if rig.sim else 0,
    )
    daq.register(ctx.link)
    ctx.devices["daq"] = daq
    host, port = ctx.link.address
    ctx.set("daq.endpoint", f"{host}:{port}")


EXTRA_STARTERS: tuple[Any, ...] = (start_camera, start_fgen, start_daq)
"""In order: the DAQ's source needs the camera and the generator."""


def register_starters() -> None:
    """Add the starters above to :data:`sim.serve.STARTERS` once."""
    for starter in EXTRA_STARTERS:
        if starter not in serve.STARTERS:
            serve.STARTERS.append(starter)
