"""The emulated Alicat units' gas list, written from the manual's gas select table (not the driver's).

Each row is the gas number a unit accepts (serial ``G``/``gas`` command, Modbus register 1200), the
short name it displays and the long name its gas query prints.
"""

from __future__ import annotations

GAS_TABLE: tuple[tuple[int, str, str], ...] = (
    (0, "Air", "Air"),
    (1, "Ar", "Argon"),
    (2, "CH4", "Methane"),
    (3, "CO", "Carbon Monoxide"),
    (4, "CO2", "Carbon Dioxide"),
    (5, "C2H6", "Ethane"),
    (6, "H2", "Hydrogen"),
    (7, "He", "Helium"),
    (8, "N2", "Nitrogen"),
    (9, "N2O", "Nitrous Oxide"),
    (10, "Ne", "Neon"),
    (11, "O2", "Oxygen"),
    (12, "C3H8", "Propane"),
    (13, "n-C4H10", "normal-Butane"),
    (14, "C2H2", "Acetylene"),
    (15, "C2H4", "Ethylene"),
    (16, "i-C4H10", "iso-Butane"),
    (17, "Kr", "Krypton"),
    (18, "Xe", "Xenon"),
    (19, "SF6", "Sulfur Hexafluoride"),
)  # fmt: skip

GAS_BY_NUMBER: dict[int, str] = {number: short for number, short, _ in GAS_TABLE}
NUMBER_OF_GAS: dict[str, int] = {short: number for number, short, _ in GAS_TABLE}
LONG_NAME: dict[str, str] = {short: long for _, short, long in GAS_TABLE}
