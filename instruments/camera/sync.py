"""The TTL sync plan between camera and DAQ, and the camera/intensifier attributes recorded with a run.

Phase averaging needs every frame's time on the pressure clock, so camera and DAQ start on one edge
and the DAQ records the camera's exposure pulse (which also gates the intensifier). Who makes that
edge is ``camera.sync_master`` in the rig config:

``daq`` (default)
    The DAQ's counter output makes one TTL pulse. It is wired to the camera's trigger input
    (``camera.trigger_in_port``) and is the DAQ's own start trigger (``daq.start_trigger``). The
    camera is armed first (RECREADY), then the DAQ task is started waiting for its trigger, then the
    counter fires: both start on the same edge.

``camera``
    The camera is triggered in software (``PDC_TriggerIn``); its trigger output
    (``camera.start_out_port``, mode TRIGGER_POSI) is wired to the DAQ's start trigger. The DAQ is armed
    first, then the camera, then the software trigger.

Either way the trigger edge is t = 0 of the DAQ clock (the first sample after the start trigger) and
the camera's exposure output (``camera.exposure_out_port``, EXPOSE_POSI) is wired both to the
intensifier's gate input and to ``daq.exposure_channel``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from foundation.config.rig import RigConfig
from instruments.camera.settings import CameraSettings


@dataclass(frozen=True)
class SyncPlan:
    """Who triggers whom, and the wiring that the run file records."""

    master: str
    camera_trigger_source: str
    """``external`` (the DAQ's pulse) or ``software`` (the camera is master)."""
    daq_start_trigger: str
    camera_trigger_in_port: int
    camera_trigger_edge: str
    camera_exposure_out_port: int
    daq_exposure_channel: str
    camera_start_out_port: int | None
    """The camera's output that starts the DAQ (only when the camera is master)."""
    steps: tuple[str, ...]
    """The order in which the acquisition arms and fires the devices."""

    def as_attrs(self) -> dict[str, object]:
        attrs = {f"sync_{k}": v for k, v in asdict(self).items() if k != "steps" and v is not None}
        attrs["sync_steps"] = "; ".join(self.steps)
        return attrs


def sync_plan(rig: RigConfig) -> SyncPlan:
    """The sync plan for ``rig`` (``camera.sync_master``)."""
    cam, daq = rig.camera, rig.daq
    if cam.sync_master == "daq":
        steps = (
            "arm the camera (external trigger, RECREADY)",
            f"start the DAQ task waiting for its start trigger {daq.start_trigger}",
            f"fire the DAQ counter pulse: camera trigger input {cam.trigger_in_port} and {daq.start_trigger}",
        )
        source, start_port = "external", None
    else:
        steps = (
            f"start the DAQ task waiting for its start trigger {daq.start_trigger}",
            "arm the camera (software trigger, RECREADY)",
            f"trigger the camera in software; its output {cam.start_out_port} starts the DAQ",
        )
        source, start_port = "software", cam.start_out_port
    return SyncPlan(
        master=cam.sync_master,
        camera_trigger_source=source,
        daq_start_trigger=daq.start_trigger,
        camera_trigger_in_port=cam.trigger_in_port,
        camera_trigger_edge=cam.trigger_edge,
        camera_exposure_out_port=cam.exposure_out_port,
        daq_exposure_channel=daq.exposure_channel,
        camera_start_out_port=start_port,
        steps=steps,
    )


def camera_run_attrs(settings: CameraSettings, rig: RigConfig) -> dict[str, object]:
    """Attributes of ``/camera`` in a run: recording settings, intensifier, sync plan, trigger time.

    ``trigger_time_s = 0.0``: the trigger edge is the DAQ's first sample (see the module docstring);
    :func:`analysis.frame_times.frame_times` uses it when no exposure pulses were recorded.
    """
    intensifier = rig.intensifier
    gate_s = (
        settings.shutter_s
        if intensifier.gate_source == "camera_exposure"
        else intensifier.gate_width_us * 1e-6
    )
    attrs: dict[str, object] = {
        **settings.as_attrs(),
        "camera_model": rig.camera.model,
        "pixel_pitch_um": rig.camera.pixel_pitch_um,
        "trigger_time_s": 0.0,
        "intensifier_model": intensifier.model,
        "intensifier_gate_source": intensifier.gate_source,
        "intensifier_gain_percent": intensifier.gain,
        "intensifier_gate_width_s": gate_s,
        "intensifier_gate_delay_s": intensifier.gate_delay_us * 1e-6,
        "intensifier_phosphor": intensifier.phosphor,
    }
    attrs.update(sync_plan(rig).as_attrs())
    return attrs
