"""An Alicat mass flow controller (or meter) over the ASCII serial protocol."""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping

from foundation.gases import ALICAT_GAS_BY_INDEX
from instruments.alicat.checks import check_setpoint, check_tare, gas_number
from instruments.alicat.errors import (
    AlicatError,
    AlicatGarbledError,
    AlicatRefusedError,
    AlicatRejectedError,
    AlicatTimeoutError,
    AlicatUnsupportedError,
)
from instruments.alicat.frame import (
    DataFrame,
    controller_from_frame,
    controller_from_model,
    format_value,
    layout_has_setpoint,
    model_number,
    parse_data_frame,
    parse_firmware,
    parse_gas_reply,
    parse_layout,
    parse_setpoint_reply,
)
from instruments.alicat.protocol import AlicatProtocol
from instruments.mfc import FLOW_UNIT_TO_SLPM, MFCReading

log = logging.getLogger(__name__)

DEFAULT_UNITS = {
    "pressure": "PSIA",
    "temperature": "C",
    "volumetric_flow": "LPM",
    "mass_flow": "SLPM",
    "setpoint": "SLPM",
    "totalizer": "SL",
}
"""Units assumed when the unit cannot report its data-frame layout (``??D*`` missing on old firmware)."""

MODERN_SETPOINT = (9, 0)
"""``LS`` exists from firmware 9v00 (and on every V10)."""

MODERN_GAS = (10, 5)
"""``GS`` exists from firmware 10v05."""

LEGACY_LIMIT = (8, 0)
"""Firmware V1-V7 reads any ``L...`` command as 'lock display': never send one below 8v00."""


class AlicatMFC:
    """One Alicat unit on a bus: poll, setpoint, gas, tare, valve hold, firmware and units.

    ``firmware="auto"`` reads ``VE`` on connect; if the unit does not answer it, the driver assumes old
    firmware (legacy ``S``/``G`` commands, no ``L...`` commands), which is safe on every generation.
    ``units`` come from ``??D*`` where the firmware has it, else from ``units`` given here (the rig
    config) or :data:`DEFAULT_UNITS`.

    Controller or meter: the driver tells them apart itself (:meth:`_detect_kind`), from the model
    number of ``??M*`` (``MC-...`` controller, ``M-...`` meter), else from the ``??D*`` layout (a
    setpoint row or not), else from the count of numbers in the data frame where it is unambiguous.
    ``controller=None`` takes what was found; ``True``/``False`` (the rig config, ``--meter``) is an
    override, refused when what the unit says contradicts it.
    """

    def __init__(
        self,
        protocol: AlicatProtocol,
        unit_id: str = "A",
        *,
        name: str | None = None,
        controller: bool | None = None,
        firmware: str = "auto",
        full_scale_slpm: float | None = None,
        units: Mapping[str, str] | None = None,
        release: Callable[[], None] | None = None,
    ) -> None:
        if not (len(unit_id) == 1 and "A" <= unit_id <= "Z"):
            raise AlicatRefusedError(f"unit ID {unit_id!r}: allowed A-Z")
        self.protocol = protocol
        self.unit_id = unit_id
        self.name = name or unit_id
        self.full_scale_slpm = full_scale_slpm
        self._units = dict(DEFAULT_UNITS, **(units or {}))
        self._decimals = 2
        self._release = release
        self._version = (0, 0)  # until known, only commands that are safe on every firmware
        self.ve_reply: str | None = None
        """The ``VE`` reply as the unit sent it (None when it did not answer or was not asked)."""
        self.manufacturer_info: list[str] = []
        """The ``??M*`` lines as the unit sent them (empty when it did not answer)."""
        self.verified: dict[str, object] = {}
        """What the unit itself confirmed: ``kind_from`` (model, layout, frame or the caller)."""
        first_frame = self._query("")[0]  # fails early if the unit is not there
        self._version = self._detect_firmware(firmware)
        layout = self._read_layout() if self._version >= LEGACY_LIMIT else None
        self.controller = self._detect_kind(controller, first_frame, layout)
        self._frame_from(first_frame, "")  # learns the setpoint precision

    # --- identity ---------------------------------------------------------------------------------
    def _detect_firmware(self, firmware: str) -> tuple[int, int]:
        if firmware != "auto":
            try:
                return parse_firmware(firmware)
            except ValueError:
                raise AlicatRefusedError(
                    f"firmware = {firmware!r}: use 'auto' or a version like '10v20'"
                ) from None
        try:
            reply = self._query("VE")[0]
            self.ve_reply = reply
            return parse_firmware(reply)
        except (AlicatRejectedError, AlicatTimeoutError, ValueError) as exc:
            log.warning("unit %s: firmware unknown (%s); using legacy commands only", self.unit_id, exc)
            return (0, 0)

    def _read_layout(self) -> list[str] | None:
        try:
            lines = self._query("??D*", multiline=True)
        except (AlicatRejectedError, AlicatTimeoutError) as exc:
            log.info("unit %s: no data-frame layout (%s); units from the config", self.unit_id, exc)
            return None
        self._units.update(parse_layout(lines))
        return lines

    def _detect_kind(self, given: bool | None, frame: str, layout: list[str] | None) -> bool:
        """Controller (True) or meter (False): the model number, else the layout, else the frame."""
        try:
            self.manufacturer_info = self._query("??M*", multiline=True)
        except (AlicatRejectedError, AlicatTimeoutError) as exc:
            log.info("unit %s: no manufacturer info (%s)", self.unit_id, exc)
        model = model_number(self.manufacturer_info)
        found: bool | None = None
        source = "nothing the unit said"
        for answer, said_by in (
            (controller_from_model(model) if model is not None else None, f"model {model}"),
            (layout_has_setpoint(layout) if layout is not None else None, "??D* layout"),
            (controller_from_frame(frame, self.unit_id), "frame fields"),
        ):
            if answer is not None:
                found, source = answer, said_by
                break
        if given is not None:
            if found is not None and found != given:
                said, unit_is = ("controller", "meter") if given else ("meter", "controller")
                raise AlicatRefusedError(
                    f"configured as a {said} but the unit is a {unit_is} ({source}): fix mfc.controller "
                    "(or --meter)",
                    self.unit_id,
                )
            self.verified["kind_from"] = source if found == given else "caller"
            return given
        if found is None:
            raise AlicatRefusedError(
                f"cannot tell a meter from a controller: no ??M* model, no ??D* layout, and the frame "
                f"{frame!r} fits both; give controller = true|false (or --meter)",
                self.unit_id,
            )
        self.verified["kind_from"] = source
        log.info("unit %s is a %s (%s)", self.unit_id, "controller" if found else "meter", source)
        return found

    def identity(self) -> dict[str, object]:
        """The unit as it answered: ``VE``, ``??M*``, firmware, model, kind and what confirmed it."""
        return {
            "unit_id": self.unit_id,
            "ve": self.ve_reply,
            "firmware": self.firmware,
            "manufacturer_info": list(self.manufacturer_info),
            "model": model_number(self.manufacturer_info),
            "controller": self.controller,
            "units": self.units,
            "verified": dict(self.verified),
        }

    @property
    def firmware(self) -> str:
        """Firmware version, ``'<major>v<minor>'`` (``'unknown'`` when ``VE`` was not answered)."""
        major, minor = self._version
        return f"{major}v{minor:02d}" if self._version != (0, 0) else "unknown"

    @property
    def units(self) -> Mapping[str, str]:
        return dict(self._units)

    def model(self) -> str:
        """Model number from the manufacturer info (``??M*`` line M04), e.g. ``'MC-50SLPM-D'``."""
        model = model_number(self._query("??M*", multiline=True))
        if model is None:
            raise AlicatGarbledError("no model number (M04) in the manufacturer info", self.unit_id, "??M*")
        return model

    # --- polling ----------------------------------------------------------------------------------
    def read(self) -> MFCReading:
        return self._reading(self._frame(""))

    def _frame(self, command: str) -> DataFrame:
        return self._frame_from(self._query(command)[0], command)

    def _frame_from(self, text: str, command: str) -> DataFrame:
        frame = parse_data_frame(text, self.unit_id, self.controller, command)
        if frame.setpoint_decimals is not None:
            self._decimals = frame.setpoint_decimals
        return frame

    def _reading(self, frame: DataFrame) -> MFCReading:
        return MFCReading(
            unit=frame.unit,
            pressure=frame.pressure,
            temperature=frame.temperature,
            volumetric_flow=frame.volumetric_flow,
            mass_flow=frame.mass_flow,
            setpoint=frame.setpoint,
            gas=frame.gas,
            status=frame.status,
            totalizer=frame.totalizer,
            units=self.units,
        )

    # --- control ----------------------------------------------------------------------------------
    def set_flow_slpm(self, flow_slpm: float) -> None:
        """Set the mass-flow setpoint; checks the requested value the unit echoes (not the flow)."""
        if not self.controller:
            raise AlicatUnsupportedError("a meter has no setpoint", self.unit_id, "S")
        check_setpoint(flow_slpm, self.full_scale_slpm, self.unit_id, "S")
        units = self._units.get("setpoint", self._units["mass_flow"])
        try:
            value = flow_slpm / FLOW_UNIT_TO_SLPM[units.upper()]
        except KeyError:
            raise AlicatUnsupportedError(
                f"setpoint unit {units!r} has no SLPM factor", self.unit_id
            ) from None
        text = format_value(value, self._decimals)
        if self._version >= MODERN_SETPOINT:
            command = f"LS {text}"
            requested = parse_setpoint_reply(self._query(command)[0], self.unit_id, command).requested
        else:
            command = f"S {text}"
            requested = self._frame(command).setpoint
        if requested is None or abs(requested - float(text)) > 0.51 * 10.0 ** (-self._decimals):
            raise AlicatError(
                f"setpoint not taken: asked {text}, unit reports {requested}", self.unit_id, command
            )

    def set_gas(self, gas: str | int) -> None:
        """Select the gas; verified from the unit's reply."""
        index = gas_number(gas, self.unit_id, "G")
        expected = ALICAT_GAS_BY_INDEX[index]
        if self._version >= MODERN_GAS:
            command = f"GS {index}"
            got_index, got = parse_gas_reply(self._query(command)[0], self.unit_id, command)
            ok = got_index == index
        else:
            command = f"G {index}"
            got = self._frame(command).gas
            ok = got.lower() == expected.lower()
        if not ok:
            raise AlicatError(f"gas not taken: asked {expected}, unit reports {got}", self.unit_id, command)

    def tare(self) -> None:
        """Tare the flow; refused unless the unit reads (almost) no flow."""
        check_tare(self.read(), self.full_scale_slpm, self.unit_id, "T")
        self._frame("T")

    def hold(self) -> None:
        self._valve("HP", expect_hold=True)

    def close_valve(self) -> None:
        self._valve("HC", expect_hold=True)

    def cancel_hold(self) -> None:
        self._valve("C", expect_hold=False)

    def _valve(self, command: str, expect_hold: bool) -> None:
        if not self.controller:
            raise AlicatUnsupportedError("a meter has no valve", self.unit_id, command)
        frame = self._frame(command)
        if ("HLD" in frame.status) != expect_hold:
            raise AlicatError(f"valve state not taken (status {sorted(frame.status)})", self.unit_id, command)

    def _query(self, command: str, multiline: bool = False) -> list[str]:
        if command.startswith("L") and self._version < LEGACY_LIMIT:
            raise AlicatUnsupportedError(
                f"firmware {self.firmware} reads L commands as 'lock display'", self.unit_id, command
            )
        return self.protocol.query(self.unit_id, command, multiline=multiline)

    def close(self) -> None:
        """Release this unit's share of the bus transport (if it was opened for it)."""
        release, self._release = self._release, None
        if release is not None:
            release()

    def __repr__(self) -> str:
        return f"AlicatMFC({self.name!r}, unit {self.unit_id}, firmware {self.firmware})"
