"""Every driver and every simulator-side device satisfies the Protocol of its capability.

Each Protocol's members (methods, properties, data attributes) are listed from the Protocol itself;
a class must define every method and property with the Protocol's parameter names (in order;
any more must have defaults), and an instance
built without hardware must also pass ``isinstance`` (``runtime_checkable``), data attributes included.
"""

from __future__ import annotations

import inspect

import pytest

from acquisition.pressure_recorder import DaqPressureRecorder
from acquisition.protocols import PressureRecorder
from foundation.clock import ManualClock
from foundation.config.loader import default_sim_rig
from instruments import protocols
from instruments.alicat.device import AlicatMFC
from instruments.alicat.modbus import AlicatModbusMFC
from instruments.camera.photron import PhotronCamera
from instruments.camera.simulated import SimulatedCamera
from instruments.daq.nidaqmx_backend import NidaqmxDaq, NidaqmxDigitalLine
from instruments.daq.simlink_backend import SimLinkDaq
from instruments.daq.simlink_backend import SimLinkDigitalLine as SimLinkDaqLine
from instruments.digital import SimLinkDigitalLine
from instruments.flame import SimLinkFlameSensor
from instruments.flame_acoustic import AcousticFlameDetector
from instruments.flame_daq import DaqFlameSensor
from instruments.solenoid import FuelSolenoid
from instruments.tga1244 import TGA1244
from sim.forcing_adapters import SimForcingOutput, SimForcingRig, SimPressureRecorder

IMPLEMENTATIONS = [
    (protocols.MFC, AlicatMFC),
    (protocols.MFC, AlicatModbusMFC),
    (protocols.Forcing, TGA1244),
    (protocols.ForcingOutput, TGA1244),
    (protocols.ForcingOutput, SimForcingOutput),
    (protocols.Camera, PhotronCamera),
    (protocols.Camera, SimulatedCamera),
    (protocols.PressureDaq, NidaqmxDaq),
    (protocols.PressureDaq, SimLinkDaq),
    (protocols.DigitalLine, SimLinkDigitalLine),
    (protocols.DigitalLine, SimLinkDaqLine),
    (protocols.DigitalLine, NidaqmxDigitalLine),
    (protocols.FlameSensor, SimLinkFlameSensor),
    (protocols.FlameSensor, DaqFlameSensor),
    (protocols.FlameSensor, AcousticFlameDetector),
    (protocols.Solenoid, FuelSolenoid),
    (PressureRecorder, DaqPressureRecorder),
    (PressureRecorder, SimPressureRecorder),
]


def _members(protocol: type) -> dict[str, object]:
    """Name -> the Protocol's definition (function, property, or ``None`` for a data attribute)."""
    members: dict[str, object] = {}
    for base in reversed(protocol.__mro__):
        if base is object or not getattr(base, "_is_protocol", False) or base.__module__ == "typing":
            continue
        members.update({name: None for name in getattr(base, "__annotations__", {})})
        members.update({n: v for n, v in vars(base).items() if not n.startswith("_") and callable(v) or
                        isinstance(v, property)})  # fmt: skip
    return members


def _parameters(function: object) -> list[str]:
    return [p for p in inspect.signature(function).parameters if p != "self"]


def test_every_protocol_of_the_instruments_layer_is_listed_with_an_implementation():
    defined = {obj for obj in vars(protocols).values()
               if isinstance(obj, type) and obj.__module__ == protocols.__name__}  # fmt: skip
    assert defined <= {protocol for protocol, _ in IMPLEMENTATIONS}
    assert len(defined) == 8


@pytest.mark.parametrize(("protocol", "cls"), IMPLEMENTATIONS, ids=lambda x: x.__name__)
def test_the_class_defines_every_method_with_the_protocols_parameters(protocol, cls):
    members = _members(protocol)
    assert members, f"{protocol.__name__} lists no members"
    for name, definition in members.items():
        if definition is None:
            continue  # a data attribute: set per instance, checked below where one can be built
        found = inspect.getattr_static(cls, name, None)
        assert found is not None, f"{cls.__name__} lacks {protocol.__name__}.{name}"
        if isinstance(definition, property):
            assert isinstance(found, property), f"{cls.__name__}.{name} must be a property"
        else:
            assert callable(found), f"{cls.__name__}.{name} must be a method"
            wanted, offered = _parameters(definition), inspect.signature(getattr(cls, name)).parameters
            assert [p for p in offered if p in wanted] == wanted, f"{cls.__name__}.{name}{tuple(offered)}"
            extra = [p for p in offered.values() if p.name not in wanted and p.name != "self"]
            assert all(p.default is not p.empty or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in extra)


def test_devices_built_without_hardware_pass_isinstance():
    rig = default_sim_rig()
    clock = ManualClock()
    forcing = SimForcingRig.from_rig(rig, clock)
    assert isinstance(forcing.output, protocols.ForcingOutput)
    assert isinstance(forcing.recorder, PressureRecorder)
    assert isinstance(AcousticFlameDetector(clock, noise_threshold_pa=50.0), protocols.FlameSensor)
    line = SimLinkDaqLine(client=None, line="Dev1/port0/line0")  # type: ignore[arg-type]
    assert isinstance(line, protocols.DigitalLine)
    assert isinstance(FuelSolenoid(line, 0.05), protocols.Solenoid)
    assert not isinstance(line, protocols.Solenoid)  # the check can fail: a line is no valve
