"""Camera sections: ``camera`` (backend, capability table, hinge, optics) and ``intensifier``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, PositiveFloat, PositiveInt, model_validator

from foundation.config.base import Section


class Capabilities(Section):
    """What the camera can record; plans are checked against this before any device is touched."""

    frame_rates_hz: list[PositiveFloat] = Field(
        default_factory=lambda: [50, 60, 100, 125, 250, 500, 1000, 2000, 3000, 5000, 5400, 10000, 20000]
    )
    resolutions: list[tuple[PositiveInt, PositiveInt]] = Field(
        default_factory=lambda: [(1024, 1024), (640, 656), (640, 400), (512, 512), (256, 256)],
        description="(cols, rows) the camera offers",
    )
    bit_depths: list[Literal[8, 12, 16]] = Field(default_factory=lambda: [8, 12])
    max_frames: PositiveInt = Field(21000, description="frames the camera memory holds at 640x656")
    trigger_modes: list[Literal["start", "center", "end", "manual"]] = Field(
        default_factory=lambda: ["start", "center", "end", "manual"],
        description="PDC trigger modes the recording plans may use",
    )
    min_shutter_s: PositiveFloat = Field(1.0e-6, description="shortest exposure the camera offers, s")


class Hinge(Section):
    """The hinged stand centred under the flame."""

    min_angle_deg: float = Field(-70.0, ge=-90.0, le=90.0)
    max_angle_deg: float = Field(70.0, ge=-90.0, le=90.0)
    distance_mm: PositiveFloat = Field(600.0, description="camera to burner axis")
    height_mm: float = Field(25.0, description="Y of the optical axis at the burner axis")

    @model_validator(mode="after")
    def _order(self) -> Hinge:
        if self.min_angle_deg >= self.max_angle_deg:
            raise ValueError("min_angle_deg must be below max_angle_deg")
        return self


class Lens(Section):
    """The UV lens."""

    focal_length_mm: PositiveFloat = 100.0
    f_number: PositiveFloat = 2.8
    filter_nm: tuple[PositiveFloat, PositiveFloat] = (305.0, 315.0)


class Camera(Section):
    """The high-speed camera."""

    backend: Literal["sim", "photron"] = "sim"
    ip: str = Field("192.168.0.10", description="Photron camera IP (GigE)")
    model: str = "Photron FASTCAM SA1.1"
    pixel_pitch_um: PositiveFloat = 20.0
    sensor_cols: PositiveInt = 1024
    sensor_rows: PositiveInt = 1024
    capabilities: Capabilities = Field(default_factory=Capabilities)
    hinge: Hinge = Field(default_factory=Hinge)
    lens: Lens = Field(default_factory=Lens)
    sync_master: Literal["daq", "camera"] = Field(
        "daq", description="who starts the recording: the DAQ's counter output or the camera's output"
    )
    endpoint: str = Field(
        "sim://camera", description="simulated camera: 'sim://camera' (in-process) or 'tcp://127.0.0.1:PORT'"
    )
    sdk_library: str = Field("PDCLIB.dll", description="Photron PDC SDK library (Windows only)")
    trigger_in_port: int = Field(1, ge=1, le=4, description="camera external input port wired to the trigger")
    trigger_edge: Literal["rising", "falling"] = "rising"
    exposure_out_port: int = Field(
        1, ge=1, le=4, description="camera external output port giving the exposure pulse (intensifier + DAQ)"
    )
    start_out_port: int = Field(
        2, ge=1, le=4, description="output port that starts the DAQ when sync_master = 'camera'"
    )
    connect_timeout_s: PositiveFloat = Field(10.0, description="wire timeout of detect/open, real seconds")
    readout_chunk_frames: PositiveInt = Field(256, description="frames per chunk when downloading")


class Intensifier(Section):
    """The LaVision IRO two-stage intensifier, gated from the camera's exposure output."""

    model: str = "LaVision IRO"
    gate_source: Literal["camera_exposure", "external"] = "camera_exposure"
    gain: float = Field(70.0, ge=0.0, le=100.0, description="gain setting, percent")
    gate_width_us: PositiveFloat = Field(
        50.0, description="gate width, us; with gate_source = 'camera_exposure' it follows the shutter"
    )
    gate_delay_us: float = Field(0.0, ge=0.0, description="gate delay after the exposure edge, us")
    phosphor: str = Field("P46", description="output phosphor (decay sets the frame-to-frame lag)")
