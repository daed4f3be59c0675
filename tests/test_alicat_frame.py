"""Parsing of Alicat replies: examples of every dialect and property-based frames."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from instruments.alicat.errors import AlicatGarbledError
from instruments.alicat.frame import (
    STATUS_CODES,
    parse_data_frame,
    parse_firmware,
    parse_gas_reply,
    parse_layout,
    parse_setpoint_reply,
)


def test_v10_controller_frame():
    frame = parse_data_frame("A +014.62 +021.89 +000.00 +000.00 +078.95     N2", "A", controller=True)
    assert (frame.pressure, frame.temperature, frame.mass_flow, frame.setpoint) == (14.62, 21.89, 0.0, 78.95)
    assert frame.gas == "N2" and frame.status == frozenset() and frame.totalizer is None
    assert frame.setpoint_decimals == 2


def test_5v12_unsigned_frame_with_negative_noise():
    frame = parse_data_frame("B 014.70 021.9 -00.034 0116.3 0116.3 Air", "B", controller=True)
    assert frame.volumetric_flow == pytest.approx(-0.034) and frame.mass_flow == 116.3
    assert frame.setpoint_decimals == 1


def test_locked_unit_reports_the_gas_not_lck():
    """The numat/alicat bug: a locked unit's gas came out as 'LCK'."""
    frame = parse_data_frame("A +014.62 +021.89 +000.00 +000.00 +000.00 Air LCK HLD", "A", controller=True)
    assert frame.gas == "Air" and frame.status == {"LCK", "HLD"}


def test_meter_and_totalizer_columns():
    meter = parse_data_frame("C 014.70 +021.90 +010.00 +010.00 C2H4", "C", controller=False)
    assert meter.setpoint is None and meter.totalizer is None
    metered = parse_data_frame("C 014.70 +021.90 +010.00 +010.00 +0001234.5 C2H4 MOV", "C", controller=False)
    assert metered.totalizer == 1234.5 and metered.status == {"MOV"}
    mc = parse_data_frame("C 014.70 +021.90 +010.00 +010.00 +010.00 +0001234.5 C2H4", "C", controller=True)
    assert mc.setpoint == 10.0 and mc.totalizer == 1234.5


@pytest.mark.parametrize(
    "text",
    [
        "B +014.62 +021.89 +000.00 +000.00 +078.95 N2",  # another unit
        "A +014.62 +021.89 +000.00 N2",  # too few numbers
        "A +014.62 +021.89 +000.00 +000.00 +078.95",  # no gas
        "A +014.62 +021.89 +000.00 +000.00 +078.95 N2 12.5",  # number among the codes
        "",
    ],
)
def test_not_a_frame_is_garbled(text):
    with pytest.raises(AlicatGarbledError, match="unit A"):
        parse_data_frame(text, "A", controller=True)


def test_other_replies():
    assert parse_firmware("A   10v20.0-R24 Jan  9 2025,15:04:07") == (10, 20)
    assert parse_firmware("C   5v12.0-R22 Nov 30 2016") == (5, 12)
    reply = parse_setpoint_reply("A +000.00 +012.50 12 SLPM", "A")
    assert (reply.current, reply.requested, reply.units) == (0.0, 12.5, "SLPM")
    assert parse_gas_reply("A 15 C2H4 Ethylene", "A") == (15, "C2H4")
    layout = parse_layout(
        [
            "A D00 ID_ NAME______________________ TYPE_______ WIDTH NOTES",
            "A D02 002 Abs Press                  s decimal   7/2 010 02 PSIA",
            "A D03 003 Flow Temp                  s decimal   7/2 002 02 `C",
            "A D05 005 Mass Flow                  s decimal   7/2 012 02 SCCM",
            "A D06 037 Mass Flow Setpt            s decimal   7/2 012 02 SCCM",
        ]
    )
    assert layout == {"pressure": "PSIA", "temperature": "C", "mass_flow": "SCCM", "setpoint": "SCCM"}


def _number(value: float, decimals: int, signed: bool, width: int) -> str:
    if signed:
        return f"{value:+0{width}.{decimals}f}"
    return f"{value:0{width}.{decimals}f}"


values = st.floats(min_value=-999.0, max_value=9999.0, allow_nan=False)
GASES = ["Air", "Ar", "CH4", "CO2", "C2H4", "N2", "N2O", "He", "i-C4H10"]


@settings(max_examples=100, deadline=None)
@given(
    unit=st.sampled_from("ABCXYZ"),
    numbers=st.lists(values, min_size=6, max_size=6),
    decimals=st.integers(0, 3),
    signed=st.booleans(),
    width=st.integers(4, 9),
    controller=st.booleans(),
    totalizer=st.booleans(),
    gas=st.sampled_from(GASES),
    codes=st.lists(st.sampled_from(sorted(STATUS_CODES)), unique=True, max_size=5),
    spaces=st.lists(st.integers(1, 6), min_size=12, max_size=12),
)
def test_any_dialect_frame_parses(
    unit, numbers, decimals, signed, width, controller, totalizer, gas, codes, spaces
):
    count = (5 if controller else 4) + int(totalizer)
    tokens = [unit] + [_number(v, decimals, signed, width) for v in numbers[:count]] + [gas] + codes
    text = "".join(tok + " " * n for tok, n in zip(tokens, spaces + [1] * len(tokens), strict=False)).strip()
    frame = parse_data_frame(text, unit, controller=controller)
    expected = [float(_number(v, decimals, signed, width)) for v in numbers[:count]]
    assert [frame.pressure, frame.temperature, frame.volumetric_flow, frame.mass_flow] == expected[:4]
    assert frame.setpoint == (expected[4] if controller else None)
    assert frame.totalizer == (expected[-1] if totalizer else None)
    assert frame.gas == gas and frame.status == frozenset(codes)


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=60))
def test_random_bytes_never_parse_as_a_frame_silently(data):
    text = data.decode("latin-1")
    try:
        frame = parse_data_frame(text, "A", controller=True)
    except AlicatGarbledError:
        return
    assert frame.unit == "A" and text.split()[0] == "A"  # only a well-formed frame of unit A passes
