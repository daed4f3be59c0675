"""The Alicat gas table (index -> formula) and the combustion facts the flow maths needs.

Indices are Alicat's standard gas numbers (``docs/protocols.md``), as the rig file and the driver use
them; the emulator has its own table, written separately from the manual (``sim/alicat_gases.py``).
``STOICH_O2_PER_FUEL`` is the number of O2 molecules per fuel molecule for complete combustion
(CxHy: x + y/4).
"""

from __future__ import annotations

ALICAT_GAS_INDEX: dict[str, int] = {
    "Air": 0,
    "Ar": 1,
    "CH4": 2,
    "CO": 3,
    "CO2": 4,
    "C2H6": 5,
    "H2": 6,
    "He": 7,
    "N2": 8,
    "N2O": 9,
    "Ne": 10,
    "O2": 11,
    "C3H8": 12,
    "n-C4H10": 13,
    "C2H2": 14,
    "C2H4": 15,
    "i-C4H10": 16,
    "Kr": 17,
    "Xe": 18,
    "SF6": 19,
}
"""Alicat standard gas numbers, by the short name the units display."""

ALICAT_GAS_BY_INDEX: dict[int, str] = {i: name for name, i in ALICAT_GAS_INDEX.items()}

STOICH_O2_PER_FUEL: dict[str, float] = {
    "CH4": 2.0,
    "C2H6": 3.5,
    "C3H8": 5.0,
    "n-C4H10": 6.5,
    "i-C4H10": 6.5,
    "C2H2": 2.5,
    "C2H4": 3.0,
    "H2": 0.5,
    "CO": 0.5,
}
"""Moles of O2 per mole of fuel for complete combustion."""

O2_MOLE_FRACTION_IN_AIR = 0.2095


def gas_index(name: str) -> int:
    """Alicat gas number of ``name`` (case-insensitive); ``ValueError`` naming the allowed names."""
    for known, index in ALICAT_GAS_INDEX.items():
        if known.lower() == name.lower():
            return index
    raise ValueError(f"unknown gas {name!r}; allowed: {', '.join(ALICAT_GAS_INDEX)}")


def canonical_gas_name(name: str) -> str:
    """The table's spelling of ``name`` (``'c2h4'`` -> ``'C2H4'``)."""
    return ALICAT_GAS_BY_INDEX[gas_index(name)]
