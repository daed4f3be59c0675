"""The rig procedures as code (docs/conventions.md, thesis attachment E): start-up, cool-down, extinguish, shutdown.

- :func:`safe_start`: what every sitting begins with, whatever the last process left: forcing outputs
  off and read back, fuel setpoint zero and read back, solenoid closed, and (when the hot-time ledger
  says the rig may still be hot) air at purge; the ledger's flame time and owed cool-down carried over.
- :func:`start_up`: the cool-down the ledger still owes waited out (countdown); air on and verified at
  its setpoint; the interlocks armed; the fuel setpoint zero (read back) before the solenoid's heartbeat
  starts, then the fuel set (refused unless the air flowing allows it); the flame confirmed within
  ``safety.ignition_timeout_s`` of opening the solenoid (by the flame sensor where the rig has one, and
  by the operator), otherwise the fuel is shut and :class:`IgnitionError` raised (the interlocks' own
  ignition timer trips the stop if the procedure itself is held up).
- :func:`extinguish`: the flame declared out (so the flame monitor does not trip on the fuel it cuts),
  fuel setpoint zero and solenoid closed, air left as it is; the fuel is verified off before the
  interlocks are disarmed.
- :func:`cool_down`: air at the purge setpoint with a countdown (``safety.cool_down_s``).
- :func:`shutdown`: extinguish, cool down with air on, then air off.
- :func:`safe_stop`: what a first Ctrl-C or a failed step runs when the emergency stop has not: fuel
  off, forcing off, air left at purge to cool the rig (each step tried whatever the others do).
- :func:`ensure_hot_time`: the flame lit for the next hot step, with a cool-down break first (extinguish,
  cool down, start up again) when the step would pass ``safety.hot_run_max_s`` since the last break;
  :func:`guard_hot_time` puts the flame out near the limit while the frames download (they are safe in
  the camera's memory).
"""

from __future__ import annotations

import logging

from acquisition.estop import purge_setpoints
from acquisition.flows import set_air, set_fuel
from acquisition.session import Session
from foundation.clock import real_margin_s
from foundation.errors import SafetyError

log = logging.getLogger(__name__)

AIR_SETTLE_TIMEOUT_S = 10.0
SETPOINT_ZERO_SLPM = 1e-6
"""A fuel setpoint read back below this is zero."""
FUEL_OFF_TIMEOUT_S = 5.0
FLAME_POLL_S = 0.1
HOT_GUARD_MARGIN_S = 5.0
"""The flame is put out this long before the hot-run limit when nothing needs it (a download)."""
HOT_GUARD_REAL_MARGIN_S = 2.0
"""...and at least this much real time before it: the guard runs between download chunks, which take up
to about 0.5 s of real time each on a machine with both cores busy (on a simulated rig the clock speed
multiplies that delay; ``foundation.clock.real_margin_s``)."""


class IgnitionError(SafetyError):
    """The flame was not confirmed within the ignition timeout; the fuel has been shut."""


def air_on(s: Session) -> None:
    """Set the air to the operating point and wait until every air MFC reads its setpoint."""
    s.step("air on")
    air = {name: s.setpoints.mfc_slpm[name] for name in s.rig.mfc_units("air")}
    s.monitor.expect(air)
    flows = set_air(s.rig, s.setpoints, s.devices.mfcs, s.clock, timeout_s=AIR_SETTLE_TIMEOUT_S)
    log.info("air verified at setpoint: %s", {n: round(f, 2) for n, f in flows.items()})


def fuel_setpoints_zero(s: Session) -> None:
    """Every fuel MFC's setpoint zero, read back from the unit (:class:`SafetyError` if it is not)."""
    for name in s.rig.mfc_units("fuel"):
        mfc = s.devices.mfcs[name]
        mfc.set_flow_slpm(0.0)
        setpoint = mfc.read().setpoint_slpm
        if setpoint is None or abs(setpoint) > SETPOINT_ZERO_SLPM:
            raise SafetyError(f"mfc.{name}: setpoint zero sent, the unit reports {setpoint} SLPM")


def fuel_on(s: Session) -> float:
    """Arm the interlocks, fuel setpoint zero, open the solenoid (heartbeat), set the fuel; returns the
    clock time the solenoid opened (the ignition timer starts there)."""
    s.step("fuel on")
    s.monitor.arm()
    fuel_setpoints_zero(s)  # whatever setpoint the unit kept, nothing flows when the solenoid opens
    s.devices.solenoid.open()
    opened = s.clock.now()
    s.monitor.solenoid_opened()
    s.monitor.expect({name: s.setpoints.mfc_slpm[name] for name in s.rig.mfc_units("fuel")})
    set_fuel(s.rig, s.setpoints, s.devices.mfcs)
    return opened


def ignite(s: Session, fuel_opened_s: float) -> None:
    """Confirm the flame within ``safety.ignition_timeout_s`` of opening the fuel, else shut the fuel."""
    s.step("ignite")
    timeout = s.rig.safety.ignition_timeout_s
    deadline = fuel_opened_s + timeout
    sensor = s.devices.flame
    lit: bool | None = None
    if sensor is not None:
        sensor.ignite()
        while (lit := sensor.flame_lit()) is False and s.clock.now() < deadline:
            s.wait(FLAME_POLL_S)
            sensor.ignite()
    if lit is False:
        extinguish(s)
        raise IgnitionError(
            f"the flame did not light within {timeout:g} s of opening the fuel (safety.ignition_timeout_s)"
        )
    confirmed = s.ask("confirm the flame is lit", default=True)
    late = s.clock.now() - fuel_opened_s
    if not confirmed or late > timeout:
        extinguish(s)
        why = "the operator did not confirm it" if not confirmed else f"confirmed only after {late:.1f} s"
        raise IgnitionError(f"flame not confirmed within {timeout:g} s of opening the fuel: {why}; fuel shut")
    s.monitor.flame_on(True)
    log.info("flame lit %.1f s after opening the fuel", late)


def start_up(s: Session) -> None:
    """The owed cool-down waited out, air on and verified, fuel on, flame confirmed."""
    cool_down_owed(s)
    air_on(s)
    ignite(s, fuel_on(s))


def cool_down_owed(s: Session) -> None:
    """Wait out (with the countdown) the cool-down the hot-time ledger says is still owed, if any."""
    if s.cool_down_owed_s > 0:
        log.warning("the rig may still be hot: %.0f s of cool-down owed before lighting", s.cool_down_owed_s)
        cool_down(s, s.cool_down_owed_s)


def safe_start(s: Session) -> None:
    """Bring the rig to a known safe state at the start of a sitting, whatever the last process left.

    Forcing outputs off and confirmed off, fuel setpoints zero and read back, solenoid closed; with the
    hot-time ledger, the flame time since the last full cool-down carried into the hot-run timer and
    the cool-down still owed kept for :func:`start_up`, with air at purge meanwhile. Raises
    :class:`SafetyError` when a read-back disagrees (the sitting does not start).
    """
    s.step("safe start")
    if s.devices.forcing is not None:
        s.devices.forcing.outputs_off()
        if not s.devices.forcing.confirm_outputs_off():
            raise SafetyError("safe start: the forcing outputs could not be confirmed off")
    s.devices.solenoid.close()
    fuel_setpoints_zero(s)
    if s.ledger is None:
        return
    state = s.ledger.state(s.rig.safety.cool_down_s)
    s.monitor.resume_hot_time(state.hot_s)
    s.cool_down_owed_s = state.cool_down_remaining_s
    if state.cool_down_remaining_s > 0:
        log.warning(
            "safe start: flame %.0f s since the last cool-down, %.0f s of cool-down owed%s: air at purge",
            state.hot_s,
            state.cool_down_remaining_s,
            " (the last process died with the flame lit)" if state.flame_was_lit else "",
        )
        air_at_purge(s)


def extinguish(s: Session) -> None:
    """Fuel off (setpoint zero, solenoid closed), air left on; disarm once the fuel reads off."""
    s.step("extinguish")
    fuel = list(s.rig.mfc_units("fuel"))
    s.monitor.flame_on(False)  # first: the flame goes out as the fuel goes, that is no flame-out
    s.monitor.expect({name: 0.0 for name in fuel})
    for name in fuel:
        s.devices.mfcs[name].set_flow_slpm(0.0)
    s.devices.solenoid.close()
    threshold = 0.01 * sum(s.rig.mfc[n].full_scale_slpm for n in fuel)
    deadline = s.clock.now() + FUEL_OFF_TIMEOUT_S
    while sum(s.devices.mfcs[n].read().mass_flow_slpm for n in fuel) > threshold:
        if s.clock.now() > deadline:
            raise SafetyError(
                f"fuel still reads above {threshold:.2f} SLPM {FUEL_OFF_TIMEOUT_S:g} s after shut-off"
            )
        s.wait(0.1)
    s.monitor.disarm()
    log.info("fuel off and verified")


def air_at_purge(s: Session) -> None:
    """Every air MFC at its share of ``safety.purge_air_slpm``."""
    purge = purge_setpoints(s.rig)
    s.monitor.expect(purge)
    for name, flow in purge.items():
        s.devices.mfcs[name].set_flow_slpm(flow)


def cool_down(s: Session, duration_s: float | None = None) -> None:
    """Air at purge for ``duration_s`` (default ``safety.cool_down_s``), with a countdown."""
    duration = s.rig.safety.cool_down_s if duration_s is None else duration_s
    s.step("cool down")
    air_at_purge(s)
    s.wait(duration, desc="cool-down, air on")
    s.monitor.cooled()
    s.cool_down_owed_s = 0.0
    if s.ledger is not None:
        s.ledger.cooled()


def shutdown(s: Session) -> None:
    """Fuel first, air kept on while cooling, then air off."""
    extinguish(s)
    cool_down(s)
    s.step("air off")
    for name in s.rig.mfc_units("air"):
        s.devices.mfcs[name].set_flow_slpm(0.0)
    log.info("shutdown complete: fuel and air off")


def ensure_hot_time(s: Session, needed_s: float) -> None:
    """Make sure the flame burns and ``needed_s`` more seconds of it stay within the hot-run limit.

    When they would not: extinguish (if lit), a cool-down break, then start up again. When the flame is
    out (after an earlier run's guard put it out), start up.
    """
    limit = s.rig.safety.hot_run_max_s
    if needed_s > limit:
        raise SafetyError(f"a hot step of {needed_s:.0f} s exceeds safety.hot_run_max_s = {limit:g} s")
    if not s.monitor.flame_lit:
        cool_down_owed(s)
    if s.monitor.hot_elapsed_s() + needed_s > limit:
        log.info(
            "hot for %.0f s; a cool-down break before the next %.0f s", s.monitor.hot_elapsed_s(), needed_s
        )
        if s.monitor.flame_lit:
            extinguish(s)
        cool_down(s)
    if not s.monitor.flame_lit:
        start_up(s)


def guard_hot_time(s: Session) -> None:
    """Put the flame out when the hot-run limit is near (while frames download from camera memory)."""
    margin_s = max(HOT_GUARD_MARGIN_S, real_margin_s(s.clock, HOT_GUARD_REAL_MARGIN_S))
    if s.monitor.flame_lit and s.monitor.hot_elapsed_s() > s.rig.safety.hot_run_max_s - margin_s:
        log.warning(
            "hot-run limit near (%.0f s): extinguishing; the download goes on", s.monitor.hot_elapsed_s()
        )
        extinguish(s)


def safe_stop(s: Session, reason: str) -> None:
    """Fuel off, forcing off, air at purge, every step tried; nothing if the emergency stop already ran."""
    if s.estop.tripped:
        return
    log.warning("safe stop: %s", reason)
    s.monitor.flame_on(False)
    steps = [
        (
            "fuel setpoint zero",
            lambda: [s.devices.mfcs[n].set_flow_slpm(0.0) for n in s.rig.mfc_units("fuel")],
        ),
        ("fuel solenoid closed", s.devices.solenoid.close),
    ]
    if s.devices.forcing is not None:
        steps.append(("forcing outputs off", s.devices.forcing.outputs_off))
    steps.append(("air at purge", lambda: air_at_purge(s)))
    failed = []
    for name, action in steps:
        try:
            action()
        except Exception as exc:  # every step is tried
            failed.append(f"{name}: {exc}")
            log.error("safe stop: %s FAILED: %s", name, exc)
    if failed:
        s.estop(f"safe stop incomplete ({'; '.join(failed)})")
    else:
        s.monitor.disarm()
