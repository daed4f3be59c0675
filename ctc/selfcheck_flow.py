"""A self-check of flow control on a simulated rig: air set and verified, fuel set, solenoid watchdog."""

from __future__ import annotations

from pathlib import Path

from ctc.selfcheck_result import Check
from foundation.clock import ScaledClock, real_margin_s
from foundation.config import RigConfig


def check_flow_control(rig: RigConfig, workdir: Path) -> Check:
    """On a simulated rig: the design operating point applied through the drivers, and the relay
    dropping out when the heartbeat stops. Skipped (ok) on a real rig: a self-check never opens fuel."""
    from acquisition.flows import compute_setpoints, set_air, set_fuel
    from instruments.alicat.factory import open_mfc
    from instruments.digital import open_solenoid_line
    from instruments.solenoid import FuelSolenoid
    from sim.serve import running_sim_rig

    if not rig.is_simulated:
        return Check("flow control", True, "real rig: skipped (a self-check never sets flows)")
    clock = ScaledClock(rig.sim.clock_speed)
    setpoints = compute_setpoints(rig, 18.0, 0.95)
    with running_sim_rig(rig, clock) as (live, model):
        mfcs = {name: open_mfc(name, unit) for name, unit in live.mfc.items()}
        try:
            set_air(live, setpoints, mfcs, clock)
            set_fuel(live, setpoints, mfcs)
            solenoid = FuelSolenoid(open_solenoid_line(live), live.solenoid.heartbeat_period_s)
            solenoid.open()
            clock.sleep(3.0)
            fuel_on, phi = model.fuel_slpm(), model.phi()
            solenoid.close()
            clock.sleep(
                real_margin_s(clock, live.solenoid.watchdog_timeout_s) + 3.0
            )  # the relay's real-time watchdog
            fuel_off = model.fuel_slpm()
            for name in live.mfc_units("fuel"):
                mfcs[name].set_flow_slpm(0.0)
        finally:
            for mfc in mfcs.values():
                mfc.close()
    ok = abs(phi - 0.95) < 0.05 and fuel_off < 0.01 * max(fuel_on, 1e-9)
    return Check(
        "flow control",
        ok,
        f"18 m/s, phi 0.95: fuel {fuel_on:.2f} SLPM, phi {phi:.3f} with the solenoid open; "
        f"{fuel_off:.3f} SLPM after it closed",
    )
