"""The instrument snapshot of a run: which devices made it, as they identified themselves.

Each device's driver answers ``identity()`` from what it learnt when it was opened (no new I/O): the
identity as the device answered it (``*IDN?``, Alicat ``VE`` and ``??M*``, Photron device code and
version, DAQ product and serial number), the driver's verification flags, and the settings in force.
:func:`take_snapshot` collects them for every device of a :class:`RigDevices` with the package version;
:func:`write_snapshot` stores it as JSON in the run file's root attribute ``instruments_json`` when the
run opens, so even an aborted run says which devices recorded it (``docs/run-file.md``).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from typing import Any

from acquisition.devices import RigDevices
from foundation.runfile import RunWriter, utc_now
from foundation.version import __version__

log = logging.getLogger(__name__)

SNAPSHOT_ATTR = "instruments_json"
"""Root attribute of a run file holding the snapshot (JSON text)."""


def device_identity(device: Any) -> dict[str, Any]:
    """``device.identity()`` with the driver's class name; a driver without it says so."""
    target = getattr(device, "target", device)  # a Logged proxy: the device itself
    entry: dict[str, Any] = {"driver": f"{type(target).__module__}.{type(target).__qualname__}"}
    identity = getattr(target, "identity", None)
    if identity is None:
        entry["identity"] = None
        return entry
    try:
        entry["identity"] = identity()
    except Exception as exc:  # a snapshot never stops a run: it records what went wrong
        log.warning("instrument snapshot: %s.identity() failed: %s", entry["driver"], exc)
        entry["identity"] = None
        entry["error"] = f"{type(exc).__name__}: {exc}"
    return entry


def take_snapshot(devices: RigDevices | Mapping[str, Any]) -> dict[str, Any]:
    """Every device by its role, with the package version and the time taken.

    ``devices`` is a whole :class:`RigDevices` (roles ``mfc.<name>``, ``camera``, ``daq``, ``fgen``,
    ``solenoid``) or, for a run made with only some devices (``ctc tune``), a mapping role -> device.
    """
    if isinstance(devices, RigDevices):
        found = _rig_devices(devices)
    else:
        found = {role: device_identity(device) for role, device in devices.items()}
    return {"package_version": __version__, "taken_utc": utc_now(), "devices": found}


def _rig_devices(devices: RigDevices) -> dict[str, Any]:
    found: dict[str, Any] = {f"mfc.{name}": device_identity(mfc) for name, mfc in devices.mfcs.items()}
    for role, device in (("camera", devices.camera), ("daq", devices.daq), ("fgen", devices.forcing)):
        if device is not None:
            found[role] = device_identity(device)
    line = getattr(devices.solenoid, "line", None)
    found["solenoid"] = {
        "driver": type(getattr(line, "target", line)).__qualname__,
        "identity": {"line": getattr(line, "name", None)},
    }
    return found


def write_snapshot(writer: RunWriter, devices: RigDevices | Mapping[str, Any]) -> dict[str, Any]:
    """Store the snapshot of ``devices`` in ``writer``'s run file; returns it."""
    snapshot = take_snapshot(devices)
    writer.set_attrs("/", **{SNAPSHOT_ATTR: json.dumps(snapshot, default=str, sort_keys=True)})
    return snapshot


def read_snapshot(attrs: Any) -> dict[str, Any] | None:
    """The snapshot from a run file's root attributes (None for files written before it existed)."""
    text = attrs.get(SNAPSHOT_ATTR)
    if text is None:
        return None
    return json.loads(text.decode() if isinstance(text, bytes) else str(text))
