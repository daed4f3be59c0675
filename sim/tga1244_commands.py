"""The TGA1244 command spellings the emulator knows: its own table, never the driver's configuration.

Sources: the Aim-TTI TGA1200 series manual (``WAVFREQ``, ``ZLOAD 50|600|OPEN``) and the sibling
Aim-TTI generators' manuals (``FREQ`` for the frequency; ``ZLOAD?`` / ``AMPUNIT?`` read-backs, which a
TGA1244 firmware may not answer). The rig file's ``fgen.commands`` says which spellings the DRIVER
sends; the served emulator takes a unit of this table that speaks them and refuses spellings no manual
gives, so a wrong entry in the rig file fails on the simulated rig as it would on the real one.
"""

from __future__ import annotations

from dataclasses import dataclass

from foundation.config.forcing import FgenCommands
from foundation.errors import ConfigError

FREQ_MNEMONICS: dict[str, str] = {
    "WAVFREQ": "TGA1200 series manual",
    "FREQ": "other Aim-TTI generators",
}
"""Frequency command spellings, with where each comes from."""

HIGH_Z_TOKENS: dict[str, str] = {"OPEN": "TGA1200 series manual (ZLOAD 50, 600 or OPEN)"}
"""``ZLOAD`` arguments meaning a high-impedance load."""


@dataclass(frozen=True)
class UnitSpelling:
    """How one emulated unit spells its commands."""

    freq_mnemonic: str = "WAVFREQ"
    high_z_token: str = "OPEN"
    readback: bool = True
    """Answers ``ZLOAD?``, ``AMPUNIT?`` and the other setting queries."""


def unit_speaking(commands: FgenCommands) -> UnitSpelling:
    """The emulated unit that understands the spellings the driver is configured to send."""
    freq, high_z = commands.freq_mnemonic.upper(), commands.high_z_token.upper()
    if freq not in FREQ_MNEMONICS:
        raise ConfigError(
            f"fgen.commands.freq_mnemonic = {commands.freq_mnemonic!r}: no Aim-TTI manual spells the "
            f"frequency command so; allowed: {', '.join(FREQ_MNEMONICS)}"
        )
    if high_z not in HIGH_Z_TOKENS:
        raise ConfigError(
            f"fgen.commands.high_z_token = {commands.high_z_token!r}: no Aim-TTI manual has this ZLOAD "
            f"argument; allowed: {', '.join(HIGH_Z_TOKENS)}"
        )
    return UnitSpelling(freq, high_z, commands.readback)
