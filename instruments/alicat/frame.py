"""Parsing Alicat replies of every firmware dialect: data frames, firmware, ``LS``, ``GS``, ``??D*``.

A data frame is ``<unit> <pressure> <temperature> <volumetric flow> <mass flow> [<setpoint>]
[<totalizer>] <gas> [<status code> ...]``. Widths, decimals and signs vary by firmware (``+014.62``,
``014.70``, ``-00.034``), so the frame is split on whitespace, never cut in fixed columns: the numbers
are the run of numeric fields after the unit ID, the gas is the first field after them and every
field after the gas is a status code, collected as a set (the known codes are :data:`STATUS_CODES`,
unknown ones are kept too). The count of numbers tells whether a totalizer column is present once the
kind of unit is known; the kind itself comes from :func:`controller_from_model` (``??M*``),
:func:`layout_has_setpoint` (``??D*``) or, where unambiguous, :func:`controller_from_frame`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from instruments.alicat.errors import AlicatGarbledError

STATUS_CODES = frozenset(
    {"ADC", "EXH", "HLD", "LCK", "MOV", "OPL", "OVR", "POV", "TMF", "TOV", "VOV", "P2O", "COM", "GTA"}
)
"""Status codes documented or seen at the tail of data frames."""

_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)$")
_FIRMWARE = re.compile(r"(\d+)v(\d+)", re.IGNORECASE)


@dataclass(frozen=True)
class DataFrame:
    """One parsed data frame, in the unit's engineering units."""

    unit: str
    pressure: float
    temperature: float
    volumetric_flow: float
    mass_flow: float
    setpoint: float | None
    totalizer: float | None
    gas: str
    status: frozenset[str]
    setpoint_decimals: int | None


def is_number(token: str) -> bool:
    return bool(_NUMBER.match(token))


def decimals_of(token: str) -> int:
    """Digits after the decimal point of a number as the unit printed it."""
    return len(token.split(".", 1)[1]) if "." in token else 0


def parse_data_frame(text: str, unit_id: str, controller: bool, command: str = "") -> DataFrame:
    """Parse a data frame from ``unit_id``; :class:`AlicatGarbledError` when it is not one."""
    fields = text.split()
    if not fields or fields[0] != unit_id:
        raise AlicatGarbledError(f"not a data frame of unit {unit_id}: {text!r}", unit_id, command)
    numbers: list[str] = []
    for token in fields[1:]:
        if not is_number(token):
            break
        numbers.append(token)
    rest = fields[1 + len(numbers) :]
    base = 5 if controller else 4
    if len(numbers) not in (base, base + 1) or not rest:
        kind = "controller" if controller else "meter"
        raise AlicatGarbledError(
            f"a {kind} frame has {base} or {base + 1} numbers then the gas; got {text!r}", unit_id, command
        )
    gas, codes = rest[0], rest[1:]
    if any(is_number(code) for code in codes):
        raise AlicatGarbledError(f"number among the status codes: {text!r}", unit_id, command)
    values = [float(n) for n in numbers]
    return DataFrame(
        unit=unit_id,
        pressure=values[0],
        temperature=values[1],
        volumetric_flow=values[2],
        mass_flow=values[3],
        setpoint=values[4] if controller else None,
        totalizer=values[base] if len(values) > base else None,
        gas=gas,
        status=frozenset(codes),
        setpoint_decimals=decimals_of(numbers[4]) if controller else None,
    )


def parse_firmware(text: str) -> tuple[int, int]:
    """``(major, minor)`` from a ``VE`` reply such as ``A   10v20.0-R24 Jan  9 2025,...``."""
    match = _FIRMWARE.search(text)
    if match is None:
        raise ValueError(f"no firmware version in {text!r}")
    return int(match.group(1)), int(match.group(2))


@dataclass(frozen=True)
class SetpointReply:
    """The ``LS`` reply: ``<unit> <current> <requested> <unit code> <unit label>``."""

    current: float
    requested: float
    units: str


def parse_setpoint_reply(text: str, unit_id: str, command: str = "") -> SetpointReply:
    fields = text.split()
    if len(fields) != 5 or fields[0] != unit_id or not all(map(is_number, fields[1:4])):
        raise AlicatGarbledError(f"not a setpoint reply: {text!r}", unit_id, command)
    return SetpointReply(float(fields[1]), float(fields[2]), fields[4])


def parse_gas_reply(text: str, unit_id: str, command: str = "") -> tuple[int, str]:
    """The ``GS`` reply ``<unit> <index> <short name> <long name...>`` -> (index, short name)."""
    fields = text.split()
    if len(fields) < 3 or fields[0] != unit_id or not fields[1].isdigit():
        raise AlicatGarbledError(f"not a gas reply: {text!r}", unit_id, command)
    return int(fields[1]), fields[2]


LAYOUT_NAMES = {
    "abs press": "pressure",
    "flow temp": "temperature",
    "volu flow": "volumetric_flow",
    "mass flow": "mass_flow",
    "mass flow setpt": "setpoint",
    "mass total": "totalizer",
}


def parse_layout(lines: list[str]) -> dict[str, str]:
    """Units of the data-frame quantities from a ``??D*`` reply, e.g. ``{"mass_flow": "SLPM"}``.

    Each numeric row reads ``<unit> Dnn <code> <name...> s decimal <width>/<dec> <unit code> <n>
    <label>``; the label is the last field (``\\`C`` is degrees Celsius).
    """
    units: dict[str, str] = {}
    for line in lines:
        fields = line.split()
        if len(fields) < 6 or "decimal" not in fields:
            continue
        at = fields.index("decimal")
        name = " ".join(fields[3 : at - 1] if fields[at - 1] in ("s", "u") else fields[3:at]).lower()
        key = LAYOUT_NAMES.get(name)
        if key is not None:
            label = fields[-1]
            units[key] = "C" if label in ("`C", "C", "°C") else label
    return units


def format_value(value: float, decimals: int) -> str:
    """A setpoint as the unit prints it: ``decimals`` digits after the point (no exponent)."""
    if not math.isfinite(value):
        raise ValueError(f"setpoint {value!r} is not a finite number")
    return f"{value:.{decimals}f}"


def model_number(manufacturer_info: list[str]) -> str | None:
    """The model number of a ``??M*`` reply (line ``M04``, e.g. ``A M04 Model Number MC-50SLPM-D``)."""
    for line in manufacturer_info:
        fields = line.split()
        if len(fields) >= 3 and fields[1] == "M04":
            return fields[-1]
    return None


def controller_from_model(model: str) -> bool | None:
    """True for a controller, False for a meter, from the model family before the first ``-``.

    Alicat families: ``M``/``MS``/``MW``/``MB``... are meters, ``MC``/``MCR``/``MCS``/``LC``/``PC``/
    ``BC``... controllers: the second letter of the family is ``C`` on every controller. None when the
    model has no recognisable family.
    """
    family = model.split("-", 1)[0].upper()
    if not family.isalpha() or "-" not in model:
        return None
    return len(family) >= 2 and family[1] == "C"


def layout_has_setpoint(layout: list[str]) -> bool:
    """Whether a ``??D*`` layout lists the setpoint column (only a controller's frame has one)."""
    return "setpoint" in parse_layout(layout)


def controller_from_frame(text: str, unit_id: str) -> bool | None:
    """The kind from the count of numbers where it is unambiguous: 4 a meter, 6 a controller with a
    totalizer; 5 fits both (a controller, or a meter with a totalizer): None."""
    fields = text.split()
    numbers = 0
    for token in fields[1:] if fields and fields[0] == unit_id else []:
        if not is_number(token):
            break
        numbers += 1
    return {4: False, 6: True}.get(numbers)
