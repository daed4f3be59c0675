"""``ctc rig check --live``: open every device of a rig read-only and say what it is.

Each device is opened the way an acquisition opens it, but nothing is set: no setpoint, no gas, no
output, no load or amplitude unit, no camera setting or status change, no recording, and the fuel
solenoid's heartbeat line is opened and released without being written. Per device it prints (one
JSON object) what the driver learnt: identity as the device answered, firmware, and what was verified.
Devices that did not answer are named on one ``ctc: error:`` line and the exit code is 1.

What "opening" costs per device (all reads): Alicat serial: a poll, ``VE``, ``??D*``, ``??M*``;
Alicat Modbus: the gas register; TGA1244: ``*IDN?`` and the ``ZLOAD?``/``AMPUNIT?``/``OUTPUT?``
read-backs where the rig file says the unit has them; Photron: detect, open, device code, version,
``PDC_IsFunction``/``PDC_GetMaxBitDepth``, status, then ``PDC_CloseDevice`` alone; NI DAQ: the
device's product type and serial number (no task); the simulated camera and DAQ: their link.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from typing import Any

from ctc.cli.common import print_json, resolve_rig, rig_source
from ctc.live_endpoints import live_rig, rig_clock
from foundation.config import RigConfig
from instruments.alicat.factory import open_mfc
from instruments.camera import open_camera
from instruments.daq import open_daq
from instruments.digital import open_solenoid_line
from instruments.tga1244 import TGA1244

log = logging.getLogger(__name__)

MFC_TIMEOUT_S = 0.5
"""Wire timeout of each MFC query, real seconds."""


def _mfc(name: str) -> Callable[[RigConfig], dict[str, Any]]:
    def check(rig: RigConfig) -> dict[str, Any]:
        mfc = open_mfc(name, rig.mfc[name], timeout_s=MFC_TIMEOUT_S)
        try:
            return mfc.identity()
        finally:
            mfc.close()

    return check


def _fgen(rig: RigConfig) -> dict[str, Any]:
    device = TGA1244.open(rig.fgen, configure=False)
    try:
        found = device.inspect()
    finally:
        device.close()
    readbacks = [reply for key in ("zload", "ampunit", "output") for reply in found.get(key, [])]
    if found["idn"] is None and all(reply is None for reply in readbacks):
        raise ConnectionError(f"no reply to *IDN? or any read-back on {rig.fgen.resource}")
    found["verified"] = {
        "idn_answered": found["idn"] is not None,
        "readbacks_answered": bool(readbacks) and all(reply is not None for reply in readbacks),
    }
    return found


def _camera(rig: RigConfig) -> dict[str, Any]:
    camera = open_camera(rig.camera, clock=rig_clock(rig))
    try:
        if hasattr(camera, "max_bit_depth"):
            camera.max_bit_depth()  # read-only: PDC_IsFunction, PDC_GetMaxBitDepth; fills the flag
        found = dict(camera.identity())
        found["status"] = camera.status()
        return found
    finally:
        camera.disconnect()


def _daq(rig: RigConfig) -> dict[str, Any]:
    daq = open_daq(rig.daq)
    try:
        return daq.identity()
    finally:
        daq.close()


def _solenoid(rig: RigConfig) -> dict[str, Any]:
    line = open_solenoid_line(rig)
    try:
        return {"backend": rig.solenoid.backend, "line": line.name, "written": False}
    finally:
        line.close()


def live_checks(rig: RigConfig) -> dict[str, Callable[[RigConfig], dict[str, Any]]]:
    """The read-only check of each device of ``rig``, by role."""
    checks = {f"mfc.{name}": _mfc(name) for name in rig.mfc}
    checks.update(solenoid=_solenoid, camera=_camera, daq=_daq, fgen=_fgen)
    return checks


def check_live(rig: RigConfig) -> tuple[dict[str, Any], dict[str, str]]:
    """``(answers, failures)``: per device what it answered, and why each silent one failed."""
    answers: dict[str, Any] = {}
    failures: dict[str, str] = {}
    for role, check in live_checks(rig).items():
        try:
            answers[role] = check(rig)
        except Exception as exc:  # a device that does not answer is the finding, not a crash
            failures[role] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            log.info("rig check --live: %s did not answer: %s", role, failures[role])
    return answers, failures


def run_live_check(args: argparse.Namespace) -> int:
    """Open every device read-only; print what answered; exit 1 naming any device that did not."""
    rig = resolve_rig(args)
    with live_rig(rig) as live:
        answers, failures = check_live(live)
    print_json(
        {
            "rig": rig.name,
            "source": str(rig_source(args)),
            "devices": {role: {"answered": True, **found} for role, found in answers.items()}
            | {role: {"answered": False, "error": why} for role, why in failures.items()},
        }
    )
    if failures:
        named = "; ".join(f"{role} ({why})" for role, why in failures.items())
        print(f"ctc: error: did not answer: {named}", file=sys.stderr)
        return 1
    return 0
