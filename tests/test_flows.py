"""Flow setpoints from the operating point, their refusals, and applying them to the simulated rig."""

from __future__ import annotations

import pytest

from acquisition.flows import (
    check_air_for_fuel,
    compute_setpoints,
    minimum_air_slpm,
    set_air,
    set_fuel,
    stoich_fuel_air,
)
from foundation.clock import ScaledClock
from foundation.errors import SafetyError
from instruments.alicat.factory import open_mfc
from sim.serve import running_sim_rig


def test_design_figures(sim_rig):
    sp = compute_setpoints(sim_rig, 18.0, 0.95)
    assert sp.fuel_slpm == pytest.approx(25.0, rel=0.01)
    assert sp.air_slpm == pytest.approx(376.0, rel=0.01)
    assert sp.actual_flow_l_min == pytest.approx(394.0, rel=0.01)
    assert sp.fuel_slpm / sp.air_slpm / stoich_fuel_air("C2H4") == pytest.approx(0.95)
    # the air split follows the full scales (500 and 100 SLPM)
    assert sp.mfc_slpm["air1"] / sp.mfc_slpm["air2"] == pytest.approx(5.0)
    assert sp.mfc_slpm["air1"] + sp.mfc_slpm["air2"] == pytest.approx(sp.air_slpm)


def test_reference_conditions_and_burner_count_scale_the_flow(sim_rig):
    base = compute_setpoints(sim_rig, 18.0, 0.95)
    two = compute_setpoints(sim_rig, 18.0, 0.95, open_burners=2)
    assert two.total_slpm == pytest.approx(base.total_slpm * 2 / 3)
    sim_rig.reference_conditions.temperature_c = 0.0  # standard litres at 0 C are denser
    cold = compute_setpoints(sim_rig, 18.0, 0.95)
    assert cold.total_slpm == pytest.approx(base.total_slpm * 273.15 / 298.15)


@pytest.mark.parametrize(
    ("velocity", "phi", "message"),
    [
        (18.0, 1.5, r"phi = 1.5: allowed 0.5..1.3"),
        (18.0, 0.2, r"phi = 0.2: allowed 0.5..1.3"),
        (5.0, 0.95, r"5.0 m/s is below the flashback minimum 8.0 m/s"),
        (40.0, 0.95, r"mfc.\w+: setpoint .* exceeds its full scale"),
        (float("nan"), 0.95, "flashback"),
    ],
)
def test_refusals(sim_rig, velocity, phi, message):
    with pytest.raises(SafetyError, match=message):
        compute_setpoints(sim_rig, velocity, phi)


def test_minimum_air(sim_rig):
    assert minimum_air_slpm(sim_rig, 0.0) == 0.0
    assert minimum_air_slpm(sim_rig, 25.0) > 25.0 / (1.3 * stoich_fuel_air("C2H4")) - 1e-9
    check_air_for_fuel(sim_rig, 376.0, 25.0)
    with pytest.raises(SafetyError, match="fuel setpoint 25 SLPM refused"):
        check_air_for_fuel(sim_rig, 100.0, 25.0)


def test_apply_air_then_fuel_on_the_simulated_rig(sim_rig):
    clock = ScaledClock(20.0)
    sp = compute_setpoints(sim_rig, 18.0, 0.95)
    with running_sim_rig(sim_rig, clock) as (live, model):
        mfcs = {name: open_mfc(name, unit) for name, unit in live.mfc.items()}
        try:
            with pytest.raises(SafetyError, match="air flowing"):
                set_fuel(live, sp, mfcs)  # no air yet
            readings = set_air(live, sp, mfcs, clock)
            assert readings["air1"] == pytest.approx(sp.mfc_slpm["air1"], rel=0.05)
            set_fuel(live, sp, mfcs)
            assert model.flows["fuel"].setpoint_slpm == pytest.approx(sp.fuel_slpm, abs=0.01)
        finally:
            for mfc in mfcs.values():
                mfc.close()


def test_air_that_cannot_settle_is_reported(sim_rig):
    clock = ScaledClock(20.0)
    sp = compute_setpoints(sim_rig, 18.0, 0.95)
    with running_sim_rig(sim_rig, clock) as (live, model):
        model.flows["air2"].max_flow_fraction = 0.3  # a blocked valve: 30 of the 62.7 SLPM asked
        mfcs = {name: open_mfc(name, unit) for name, unit in live.mfc.items()}
        try:
            with pytest.raises(SafetyError, match="air2 reads"):
                set_air(live, sp, mfcs, clock, timeout_s=3.0)
        finally:
            for mfc in mfcs.values():
                mfc.close()


def test_selfcheck_of_flow_control(sim_rig, tmp_path):
    from ctc.selfcheck_flow import check_flow_control

    result = check_flow_control(sim_rig, tmp_path)
    assert result.ok, result.detail
    assert "phi 0.95" in result.detail
