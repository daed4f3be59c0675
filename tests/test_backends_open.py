"""Every backend value the rig schema allows opens, each against its simulated or mocked transport.

The values are read from the schema itself, so a value added to a ``Literal`` without a way to open it
fails here. Simulated transports are the served simulated rig (what ``ctc sim serve`` runs); the vendor
SDKs that cannot run here are doubles: nidaqmx autospecced from the real package, PDCLIB the mocked
library of ``test_camera_photron``.
"""

from __future__ import annotations

from typing import get_args
from unittest.mock import create_autospec

import nidaqmx
import pytest
from test_camera_photron import FakePdc

from foundation.clock import ManualClock, ScaledClock
from foundation.config import load_rig_text
from foundation.config.camera import Camera
from foundation.config.flow import MFCUnit, Solenoid
from foundation.config.loader import default_sim_rig_path
from foundation.config.pressure import Daq
from instruments.alicat.factory import open_mfc
from instruments.camera import open_camera
from instruments.daq import open_daq
from instruments.digital import open_solenoid_line
from instruments.protocols import DigitalLine
from sim.serve import running_sim_rig

SCHEMA_VALUES = [
    (f"{table}.{key}", value)
    for table, model, key in (
        ("solenoid", Solenoid, "backend"),
        ("daq", Daq, "backend"),
        ("camera", Camera, "backend"),
        ("mfc", MFCUnit, "transport"),
    )
    for value in get_args(model.model_fields[key].annotation)
]

MIXED_TRANSPORTS = {
    'transport = "serial"\nport = "sim://alicat"\nunit_id = "B"': (
        'transport = "modbus_tcp"\nhost = "sim://modbus"\ndevice_id = 2\nunit_id = "B"'
    ),
    'transport = "serial"\nport = "sim://alicat"\nunit_id = "C"': (
        'transport = "modbus_rtu"\nport = "sim://alicat-rtu"\ndevice_id = 5\nunit_id = "C"'
    ),
}
"""The default rig with air2 on Modbus TCP and fuel on Modbus RTU (air1 stays on the serial bus)."""


@pytest.fixture(scope="module")
def live():
    text = default_sim_rig_path().read_text()
    for serial, modbus in MIXED_TRANSPORTS.items():
        assert serial in text
        text = text.replace(serial, modbus)
    with running_sim_rig(load_rig_text(text), ScaledClock(20.0)) as (rig, _):
        yield rig


@pytest.fixture
def ni_task(mocker):
    """``nidaqmx.Task`` replaced by an autospec of the real class (channel collections autospecced)."""
    from nidaqmx.task.collections import DOChannelCollection

    task = create_autospec(nidaqmx.Task, instance=True, spec_set=True)
    task.do_channels = create_autospec(DOChannelCollection, instance=True, spec_set=True)
    mocker.patch.object(nidaqmx, "Task", autospec=True, return_value=task)
    return task


def _open_solenoid_sim(live, **_):
    line = open_solenoid_line(live)
    assert isinstance(line, DigitalLine) and line.name == live.solenoid.line
    line.close()


def _open_solenoid_nidaqmx(live, request, **_):
    task = request.getfixturevalue("ni_task")
    rig = live.model_copy(deep=True)
    rig.solenoid.backend = "nidaqmx"
    line = open_solenoid_line(rig)
    assert isinstance(line, DigitalLine)
    task.do_channels.add_do_chan.assert_called_once_with(rig.solenoid.line)
    line.close()


def _open_daq_sim(live, **_):
    daq = open_daq(live.daq)
    assert daq.identity()["simulated"] is True
    daq.close()


def _open_daq_nidaqmx(live, request, **_):
    request.getfixturevalue("ni_task")
    daq = open_daq(live.daq.model_copy(update={"backend": "nidaqmx"}))
    assert type(daq).__name__ == "NidaqmxDaq" and daq.device == live.daq.device
    daq.close()


def _open_camera_sim(live, **_):
    camera = open_camera(live.camera, clock=ManualClock())
    assert camera.status() == "LIVE"
    camera.disconnect()


def _open_camera_photron(live, mocker, **_):
    fake = FakePdc(mocker)
    mocker.patch("instruments.camera.photron.load_pdc_library", return_value=fake.lib)
    camera = open_camera(live.camera.model_copy(update={"backend": "photron"}), clock=ManualClock())
    assert camera.identity()["device_code"] == 0x07 and camera.device_no == 7
    camera.close()


def _open_mfc(transport):
    def opener(live, **_):
        (name,) = [name for name, unit in live.mfc.items() if unit.transport == transport]
        mfc = open_mfc(name, live.mfc[name])
        try:
            assert mfc.read().gas == live.mfc[name].gas
        finally:
            mfc.close()

    return opener


OPENERS = {
    ("solenoid.backend", "sim"): _open_solenoid_sim,
    ("solenoid.backend", "nidaqmx"): _open_solenoid_nidaqmx,
    ("daq.backend", "sim"): _open_daq_sim,
    ("daq.backend", "nidaqmx"): _open_daq_nidaqmx,
    ("camera.backend", "sim"): _open_camera_sim,
    ("camera.backend", "photron"): _open_camera_photron,
    ("mfc.transport", "serial"): _open_mfc("serial"),
    ("mfc.transport", "modbus_tcp"): _open_mfc("modbus_tcp"),
    ("mfc.transport", "modbus_rtu"): _open_mfc("modbus_rtu"),
}


@pytest.mark.parametrize(("field", "value"), SCHEMA_VALUES)
def test_every_backend_value_the_schema_allows_opens(field, value, live, mocker, request):
    assert (field, value) in OPENERS, f"{field} = {value!r} is allowed by the schema but nothing opens it"
    OPENERS[(field, value)](live=live, mocker=mocker, request=request)
