"""A ``ctc acquire`` subprocess SIGKILLed during the forced recording (flame lit, generator on, fuel at its
setpoint), then resumed, against the simulated rig served in this process. What the kill leaves is
checked first (it is what the resume must cope with), then what the resume does before it lights:

- the generator's outputs are switched off and read back before the flame is lit again;
- the fuel setpoint is zero (read back) before the solenoid opens, and only then set;
- the hot-time ledger makes the resume wait out the rest of the cool-down before lighting."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import pytest
from sequencer_support import SAVED_FORCING, fast_rig, rig_toml, wait_until, write_small_plan
from test_acquisition_faults import saved_setting
from test_acquisition_sigkill import ctc, kill_at

from acquisition.forcing_setting import save_setting
from acquisition.hot_ledger import LEDGER_NAME
from foundation.clock import ScaledClock, real_margin_s
from foundation.layout import CampaignLayout
from sim.serve import serving

COOL_DOWN_S = 10.0


@dataclass
class Killed:
    """What the kill left and what the resume did, on the served rig's clock."""

    model: object
    kill_s: float
    after_kill: dict = field(default_factory=dict)
    outputs: list = field(default_factory=list)
    """``(time_s, any output on)`` after every generator line that changed its state."""
    resumed_s: float = 0.0


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    rig = fast_rig(clock_speed=4.0, cool_down_s=COOL_DOWN_S)
    clock = ScaledClock(rig.sim.clock_speed)
    folder = tmp_path_factory.mktemp("killed")
    with serving(rig, clock) as services:
        rig_file = folder / "live.toml"
        rig_file.write_text(rig_toml(services.rig), encoding="utf-8")
        write_small_plan(folder, extra=SAVED_FORCING)
        save_setting(folder / "saved.toml", saved_setting(0.8))
        model, fgen = services.model, services.devices["tga1244"]
        args = ["acquire", "--config", str(folder / "campaign.toml"), "--rig", str(rig_file), "--yes",
                "--no-progress", "--view-angle-deg", "-30"]  # fmt: skip
        layout = CampaignLayout(folder)
        process = ctc(*args)
        kill_at(process, layout.log_path, lambda steps: "forced: record" in steps)
        result = Killed(model, clock.now())
        wait_until(SimpleNamespace(clock=clock), lambda: not model.solenoid_open(),
                   real_margin_s(clock, rig.solenoid.watchdog_timeout_s) + 1.0)  # fmt: skip
        result.after_kill = {
            "outputs_on": [n for n, o in fgen.outputs().items() if o.output_on],
            "fuel_setpoint_slpm": model.flows["fuel"].setpoint_slpm,
            "air_setpoint_slpm": model.flows["air1"].setpoint_slpm,
            "ledger": (folder / LEDGER_NAME).read_text(),
            "forced": layout.run_state(-30.0, "forced"),
        }
        fgen.subscribe(
            lambda outputs: result.outputs.append((clock.now(), any(o.output_on for o in outputs.values())))
        )
        result.resumed_s = clock.now()
        resume = ctc(*args)
        code = resume.wait(180)
        assert code == 0, (model.relay.switches, resume.stderr.read().decode()[-3000:])
        result.after_kill["resumed_forced"] = layout.run_state(-30.0, "forced")
        yield result


def first_after(events, t_s, value=True):
    return next(t for t, v in events if t > t_s and v == value)


def test_sigkill_while_forcing_leaves_the_generator_on_and_the_resume_turns_it_off_before_lighting(killed):
    assert killed.after_kill["outputs_on"] == [1, 2, 3, 4]  # what the kill left: every output on
    assert killed.after_kill["forced"] == "partial"
    lit = first_after(killed.model.flame_events, killed.resumed_s)
    off = [t for t, on in killed.outputs if not on and t < lit]
    assert off, killed.outputs  # switched off (and read back) before the flame was lit
    assert killed.after_kill["resumed_forced"] == "complete"


def test_sigkill_leaves_the_fuel_setpoint_and_the_resume_zeroes_it_before_the_solenoid_opens(killed):
    model = killed.model
    assert killed.after_kill["fuel_setpoint_slpm"] > 20.0  # the unit kept its setpoint
    opened = first_after(model.relay.switches, killed.resumed_s)
    setpoints = [(t, v) for t, v in model.flows["fuel"].setpoint_log if t > killed.resumed_s]
    before = [v for t, v in setpoints if t < opened]
    after = [v for t, v in setpoints if t > opened]
    assert before and before[-1] == 0.0, setpoints
    assert after and after[0] > 20.0  # then the fuel is set


def test_sigkill_with_the_flame_lit_and_the_resume_waits_out_the_cool_down(killed):
    assert '"flame_on"' in killed.after_kill["ledger"] and '"flame_off"' not in killed.after_kill["ledger"]
    lit = first_after(killed.model.flame_events, killed.resumed_s)
    assert lit - killed.kill_s >= COOL_DOWN_S - 0.5, (lit, killed.kill_s)
