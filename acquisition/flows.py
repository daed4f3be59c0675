"""Flow setpoints from the operating point: bulk velocity, equivalence ratio, fuel, open burners.

Basis (docs/conventions.md): the bulk velocity is the mean velocity of the premixed gas in the annular gap
between each open burner's tube and its bluff body, as actual volume at ``bulk_temperature_c``
(20 C) and atmospheric pressure. The total actual flow ``Q = v * n_open * A_gap`` is converted to the
MFCs' standard litres (their ``reference_conditions``, Alicat default 25 C and 14.696 psia) by the
ideal-gas law, then split by the equivalence ratio: ``fuel / air = phi * (fuel / air)_stoich`` with
``(fuel / air)_stoich = x_O2 / nu_O2`` (molar = standard-volume ratio), so
``fuel = Q_std * r / (1 + r)`` and ``air = Q_std / (1 + r)``, ``r = phi * (fuel/air)_stoich``. The air
is split across the air MFCs in proportion to their full scales (each then runs at the same fraction
of its range). On the default rig, 18 m/s and phi 0.95 give 25.0 SLPM C2H4 and 376 SLPM air.

Everything is checked before any device is touched: the equivalence ratio against ``safety.phi_min``
/ ``phi_max``, the velocity against ``safety.flashback_min_velocity_m_s``, each setpoint against its
MFC's full scale.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from foundation.clock import Clock
from foundation.config import RigConfig
from foundation.errors import SafetyError
from foundation.gases import O2_MOLE_FRACTION_IN_AIR, STOICH_O2_PER_FUEL
from instruments.protocols import MFC

log = logging.getLogger(__name__)

ATMOSPHERIC_PRESSURE_PSIA = 14.696
ZERO_CELSIUS_K = 273.15
BULK_TEMPERATURE_C = 20.0
"""Temperature at which the bulk velocity is defined (docs/conventions.md)."""


@dataclass(frozen=True)
class FlowSetpoints:
    """The setpoints of one operating point (standard litres per minute at the MFCs' reference)."""

    velocity_m_s: float
    phi: float
    fuel: str
    open_burners: int
    actual_flow_l_min: float
    total_slpm: float
    fuel_slpm: float
    air_slpm: float
    mfc_slpm: dict[str, float]

    def as_dict(self) -> dict:
        return asdict(self)


def stoich_fuel_air(fuel: str) -> float:
    """Fuel-to-air molar ratio of the stoichiometric mixture."""
    return O2_MOLE_FRACTION_IN_AIR / STOICH_O2_PER_FUEL[fuel]


def standard_per_actual(rig: RigConfig, temperature_c: float = BULK_TEMPERATURE_C) -> float:
    """Standard litres per actual litre at ``temperature_c`` and atmospheric pressure."""
    ref = rig.reference_conditions
    return (
        (ref.temperature_c + ZERO_CELSIUS_K)
        / (temperature_c + ZERO_CELSIUS_K)
        * (ATMOSPHERIC_PRESSURE_PSIA / ref.pressure_psia)
    )


def total_slpm_for_velocity(rig: RigConfig, velocity_m_s: float, open_burners: int | None = None) -> float:
    """Total standard flow that gives ``velocity_m_s`` in the open burners."""
    n = rig.burners.open_count if open_burners is None else open_burners
    actual_l_min = velocity_m_s * n * rig.burners.annular_area_mm2 * 1e-6 * 1000.0 * 60.0
    return actual_l_min * standard_per_actual(rig)


def compute_setpoints(
    rig: RigConfig, velocity_m_s: float, phi: float, open_burners: int | None = None
) -> FlowSetpoints:
    """Setpoints for ``velocity_m_s`` and ``phi``; :class:`SafetyError` when a limit forbids them."""
    safety = rig.safety
    n = rig.burners.open_count if open_burners is None else open_burners
    if not 1 <= n <= rig.burners.positions:
        raise SafetyError(f"open burners = {n}: allowed 1..{rig.burners.positions}")
    if not (math.isfinite(phi) and safety.phi_min <= phi <= safety.phi_max):
        raise SafetyError(
            f"equivalence ratio phi = {phi}: allowed {safety.phi_min}..{safety.phi_max} "
            "(safety.phi_min/phi_max)"
        )
    if not (math.isfinite(velocity_m_s) and velocity_m_s >= safety.flashback_min_velocity_m_s):
        raise SafetyError(
            f"bulk velocity = {velocity_m_s} m/s is below the flashback minimum "
            f"{safety.flashback_min_velocity_m_s} m/s (safety.flashback_min_velocity_m_s)"
        )
    air_units, fuel_units = rig.mfc_units("air"), rig.mfc_units("fuel")
    if not air_units or not fuel_units:
        raise SafetyError(
            f"the rig needs air and fuel MFCs; it has air {list(air_units)}, fuel {list(fuel_units)}"
        )
    total = total_slpm_for_velocity(rig, velocity_m_s, n)
    r = phi * stoich_fuel_air(rig.gases.fuel)
    air, fuel = total / (1.0 + r), total * r / (1.0 + r)
    per_mfc: dict[str, float] = {}
    air_scale = sum(u.full_scale_slpm for u in air_units.values())
    fuel_scale = sum(u.full_scale_slpm for u in fuel_units.values())
    for name, unit in air_units.items():
        per_mfc[name] = air * unit.full_scale_slpm / air_scale
    for name, unit in fuel_units.items():
        per_mfc[name] = fuel * unit.full_scale_slpm / fuel_scale
    for name, flow in per_mfc.items():
        scale = rig.mfc[name].full_scale_slpm
        if flow > scale:
            raise SafetyError(
                f"mfc.{name}: setpoint {flow:.1f} SLPM exceeds its full scale {scale:g} SLPM "
                f"(at {velocity_m_s} m/s, phi {phi}; allowed 0..{scale:g} SLPM)"
            )
    return FlowSetpoints(
        velocity_m_s=velocity_m_s,
        phi=phi,
        fuel=rig.gases.fuel,
        open_burners=n,
        actual_flow_l_min=total / standard_per_actual(rig),
        total_slpm=total,
        fuel_slpm=fuel,
        air_slpm=air,
        mfc_slpm=per_mfc,
    )


def minimum_air_slpm(rig: RigConfig, fuel_slpm: float) -> float:
    """The least air that may flow with ``fuel_slpm`` of fuel: rich limit and flashback velocity."""
    if fuel_slpm <= 0:
        return 0.0
    rich = fuel_slpm / (rig.safety.phi_max * stoich_fuel_air(rig.gases.fuel))
    flashback = total_slpm_for_velocity(rig, rig.safety.flashback_min_velocity_m_s) - fuel_slpm
    return max(rich, flashback)


def check_air_for_fuel(rig: RigConfig, air_slpm: float, fuel_slpm: float) -> None:
    """:class:`SafetyError` unless ``air_slpm`` of air flowing allows ``fuel_slpm`` of fuel."""
    needed = minimum_air_slpm(rig, fuel_slpm)
    if fuel_slpm > 0 and air_slpm < needed:
        raise SafetyError(
            f"fuel setpoint {fuel_slpm:g} SLPM refused: air flowing is {air_slpm:.1f} SLPM, at least "
            f"{needed:.1f} SLPM needed (safety.phi_max and flashback_min_velocity_m_s)"
        )


def set_air(
    rig: RigConfig,
    setpoints: FlowSetpoints,
    mfcs: Mapping[str, MFC],
    clock: Clock,
    *,
    timeout_s: float = 10.0,
) -> dict[str, float]:
    """Set every air MFC and wait until each reads its setpoint within tolerance; the readings (SLPM).

    :class:`SafetyError` when the air does not settle within ``timeout_s`` (clock time).
    """
    names = list(rig.mfc_units("air"))
    for name in names:
        mfcs[name].set_flow_slpm(setpoints.mfc_slpm[name])
        log.info("air %s set to %.2f SLPM", name, setpoints.mfc_slpm[name])
    tolerance = rig.safety.flow_tolerance_fraction
    deadline = clock.now() + timeout_s
    while True:
        flows = {name: mfcs[name].read().mass_flow_slpm for name in names}
        off = {
            n: f
            for n, f in flows.items()
            if abs(f - setpoints.mfc_slpm[n]) > tolerance * setpoints.mfc_slpm[n]
        }
        if not off:
            return flows
        if clock.now() >= deadline:
            detail = ", ".join(
                f"{n} reads {f:.1f} of {setpoints.mfc_slpm[n]:.1f} SLPM" for n, f in off.items()
            )
            raise SafetyError(f"air did not reach its setpoint within {timeout_s} s: {detail}")
        clock.sleep(0.2)


def set_fuel(rig: RigConfig, setpoints: FlowSetpoints, mfcs: Mapping[str, MFC]) -> None:
    """Set the fuel MFCs after checking the air that flows now allows it."""
    air = sum(mfcs[name].read().mass_flow_slpm for name in rig.mfc_units("air"))
    check_air_for_fuel(rig, air, setpoints.fuel_slpm)
    for name in rig.mfc_units("fuel"):
        mfcs[name].set_flow_slpm(setpoints.mfc_slpm[name])
        log.info("fuel %s set to %.2f SLPM", name, setpoints.mfc_slpm[name])
