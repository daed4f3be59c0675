"""Every device capability the acquisition drives, as one structural Protocol each.

A driver or a simulated device fits a Protocol by having its methods (no inheritance): the sequencer,
the tuning and the rig session are typed against these, so they cannot tell a simulated device from a
real one. ``tests/test_device_protocols.py`` checks that each driver and each simulator-side device
satisfies its Protocol.

| Protocol | capability | implementations |
| --- | --- | --- |
| :class:`MFC` | a mass flow controller or meter | ``instruments.alicat.device.AlicatMFC`` (serial), ``instruments.alicat.modbus.ModbusMFC`` |
| :class:`ForcingOutput` | set a channel of a sine source, all outputs off | every :class:`Forcing`; ``sim.forcing_adapters`` |
| :class:`Forcing` | the whole waveform generator (channels, amplitude limit, phase lock) | ``instruments.tga1244.TGA1244`` |
| :class:`Camera` | a high-speed camera recording into its memory | ``instruments.camera.photron.PhotronCamera``, ``instruments.camera.simulated.SimulatedCamera`` |
| :class:`PressureDaq` | the dynamic-pressure DAQ | ``instruments.daq.nidaqmx_backend.NidaqmxDaq``, ``instruments.daq.simlink_backend.SimLinkDaq`` |
| :class:`DigitalLine` | one digital output line | ``instruments.digital.SimLinkDigitalLine``, the DAQs' ``digital_line`` |
| :class:`FlameSensor` | whether the flame burns (and the igniter) | ``instruments.flame.SimLinkFlameSensor``, ``instruments.flame_daq.DaqFlameSensor``, ``instruments.flame_acoustic.AcousticFlameDetector`` |
| :class:`Solenoid` | the fuel shut-off valve | ``instruments.solenoid.FuelSolenoid`` |

Amplitudes of forcing are always the REAL peak-to-peak voltage at the amplifier input, whatever load
setting the device uses.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:  # the records the methods take and return; imported for the annotations only
    import numpy as np

    from instruments.camera.interface import FrameSink, RecordingInfo
    from instruments.camera.settings import CameraSettings, DeviceLists
    from instruments.daq.base import DaqTiming
    from instruments.mfc import MFCReading


@runtime_checkable
class MFC(Protocol):
    """A mass flow controller (or meter: setpoint methods raise)."""

    name: str
    full_scale_slpm: float | None

    @property
    def firmware(self) -> str:
        """Firmware version as the unit reports it (e.g. ``'10v20'``)."""
        ...

    @property
    def units(self) -> Mapping[str, str]:
        """Unit of each quantity of :class:`MFCReading` (``pressure``, ``mass_flow``, ...)."""
        ...

    def read(self) -> MFCReading:
        """Poll the unit."""
        ...

    def set_flow_slpm(self, flow_slpm: float) -> None:
        """Set the mass-flow setpoint (SLPM), verified against the unit's reply."""
        ...

    def set_gas(self, gas: str | int) -> None:
        """Select the gas by short name (``'C2H4'``) or Alicat index."""
        ...

    def tare(self) -> None:
        """Zero the flow reading (only with no gas flowing)."""
        ...

    def hold(self) -> None:
        """Hold the valve at its present position."""
        ...

    def close_valve(self) -> None:
        """Hold the valve closed."""
        ...

    def cancel_hold(self) -> None:
        """Return to closed-loop control of the setpoint."""
        ...

    def close(self) -> None:
        """Release the link."""
        ...


@runtime_checkable
class ForcingOutput(Protocol):
    """A multi-channel sine source feeding the speaker amplifier."""

    def set_channel(
        self,
        channel: int,
        *,
        freq_hz: float | None = None,
        amplitude_vpp: float | None = None,
        phase_deg: float | None = None,
        output: bool | None = None,
    ) -> None:
        """Change the given settings of one channel (``None`` leaves a setting as it is).

        ``amplitude_vpp`` is the real Vpp at the amplifier input; ``phase_deg`` is relative to the
        phase-locked master channel (positive advances). Limits are checked before anything is sent; a
        refused or rejected setting raises a :class:`foundation.errors.CtcError` subclass.
        """
        ...

    def outputs_off(self) -> None:
        """Turn every output off (best effort on every channel; raises only after trying all)."""
        ...


@runtime_checkable
class Forcing(ForcingOutput, Protocol):
    """The forcing device as the sequencer opens it."""

    channels: tuple[int, ...]
    """Channel numbers the device offers (1-based)."""

    @property
    def amplitude_limit_vpp(self) -> float:
        """Largest real Vpp this device will accept now (the configured or the unverified ceiling)."""
        ...

    def lock_phases(self) -> None:
        """Lock the channels' phases to one master so that ``phase_deg`` is relative to it."""
        ...

    def confirm_outputs_off(self) -> bool:
        """Read every output's state back: True only when the device says all are off."""
        ...


@runtime_checkable
class Camera(Protocol):
    """A high-speed camera that records into its own memory and is read out afterwards."""

    def device_lists(self) -> DeviceLists:
        """What the connected camera offers (rates, resolutions, shutters, trigger modes)."""
        ...

    def configure(self, settings: CameraSettings) -> None:
        """Apply ``settings`` (rate, shutter, resolution, trigger mode, frame count); camera in LIVE."""
        ...

    def arm(self) -> None:
        """Make the camera wait for its trigger (RECREADY)."""
        ...

    def trigger(self) -> None:
        """Software trigger (only when ``settings.trigger_source == "software"``)."""
        ...

    def wait_recorded(self, timeout_s: float) -> RecordingInfo:
        """Block until the recording ends; :class:`CameraTimeoutError` after ``timeout_s``."""
        ...

    def download(self, sink: FrameSink, chunk_frames: int = 256) -> int:
        """Read the recorded frames out in chunks into ``sink``; returns the number of frames."""
        ...

    def stop(self) -> None:
        """End any recording now and return to LIVE (an armed camera stops waiting for its trigger)."""
        ...

    def close(self) -> None:
        """Release the camera (leaves it in LIVE)."""
        ...


@runtime_checkable
class PressureDaq(Protocol):
    """A dynamic-signal DAQ recording the Kulite pressures and the camera's exposure pulses."""

    timing: DaqTiming | None
    """The last accepted configuration (``None`` before :meth:`configure`)."""

    simulated_trigger_time_s: float | None
    """A simulated DAQ: its last start trigger on the simulator's clock (from the first read after it),
    which ties the record to the simulator's own time (``ctc sim truth-q``); ``None`` on hardware."""

    def configure(
        self,
        channels: Sequence[str],
        sample_rate_hz: float,
        *,
        samples_per_channel: int | None = None,
        start_trigger: str | None = None,
        range_v: float = 5.0,
    ) -> DaqTiming:
        """Set up analog input on ``channels`` (e.g. ``"ai0"``); ``samples_per_channel=None``: continuous."""
        ...

    def start(self) -> None:
        """Arm the acquisition (it starts now, or at the start trigger's rising edge)."""
        ...

    def read(self, samples_per_channel: int, timeout_s: float = 10.0) -> np.ndarray:
        """The next samples as float64 volts shaped ``(channels, samples_per_channel)``."""
        ...

    def stop(self) -> None:
        """Stop the acquisition (the configuration stays)."""
        ...

    def pulse(
        self, counter: str, *, high_time_s: float, low_time_s: float = 1e-3, terminal: str | None = None
    ) -> None:
        """Emit one TTL pulse of ``high_time_s`` from ``counter`` (e.g. ``"ctr0"``), on ``terminal``."""
        ...

    def digital_line(self, line: str) -> DigitalLine:
        """A digital output line (full physical name, e.g. ``"Dev1/port0/line0"``)."""
        ...

    def close(self) -> None:
        """Release the device."""
        ...


@runtime_checkable
class DigitalLine(Protocol):
    """One digital output line."""

    name: str

    def write(self, level: bool) -> None:
        """Drive the line high (True) or low (False)."""
        ...

    def close(self) -> None:
        """Release the line (it is left as last written)."""
        ...


@runtime_checkable
class FlameSensor(Protocol):
    """What tells the sequencer whether the flame burns (a UV flame detector; the simulator's state).

    ``ignite()`` sparks the igniter where the rig has one; both return ``None`` when the rig cannot say,
    and then the operator's confirmation is the only evidence.
    """

    def ignite(self) -> bool | None: ...

    def flame_lit(self) -> bool | None: ...


@runtime_checkable
class Solenoid(Protocol):
    """The fuel shut-off valve: open only while the caller keeps it so; closing never depends on the opener."""

    @property
    def is_open(self) -> bool:
        """True while the valve is commanded open."""
        ...

    def open(self) -> None:
        """Open the valve (fuel may flow)."""
        ...

    def close(self) -> None:
        """Close the valve (never raises before the valve is told to close)."""
        ...
