"""The instrument snapshot: every device by role, what it answered, a failing driver recorded not fatal."""

from __future__ import annotations

import h5py

import ctc
from acquisition.devices import Logged, RigDevices
from acquisition.instrument_snapshot import SNAPSHOT_ATTR, read_snapshot, take_snapshot, write_snapshot
from foundation.runfile import RunWriter


class Identified:
    def identity(self):
        return {"idn": "THURLBY THANDAR,TGA1244,0,1.10", "verified": {"load_and_amplitude_unit": True}}


class Silent:
    """A driver without identity()."""


class Broken:
    def identity(self):
        raise OSError("port gone")


class Line:
    name = "Dev1/port0/line0"


class Solenoid:
    line = Line()


def test_snapshot_of_every_device_by_role(tmp_path):
    devices = RigDevices(
        mfcs={"air1": Logged(Identified(), "mfc.air1"), "fuel": Broken()},
        solenoid=Solenoid(),
        camera=Silent(),
        forcing=Identified(),
    )
    snapshot = take_snapshot(devices)
    found = snapshot["devices"]
    assert snapshot["package_version"] == ctc.__version__
    assert found["mfc.air1"]["identity"]["idn"].startswith("THURLBY")  # through the Logged proxy
    assert found["mfc.air1"]["driver"].endswith("Identified")
    assert found["mfc.fuel"] == {
        "driver": f"{__name__}.Broken",
        "identity": None,
        "error": "OSError: port gone",
    }
    assert found["camera"]["identity"] is None and "daq" not in found
    assert found["solenoid"]["identity"] == {"line": "Dev1/port0/line0"}

    path = tmp_path / "run.h5"
    with RunWriter(path, "dark", view_angle_deg=0.0) as writer:
        written = write_snapshot(writer, devices)
    with h5py.File(path) as f:
        assert SNAPSHOT_ATTR in f.attrs
        assert read_snapshot(f.attrs)["devices"] == written["devices"]
