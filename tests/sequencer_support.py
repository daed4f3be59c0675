"""Shared pieces of the sequencer tests: a fast simulated rig, small plans, the in-process simulator."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from acquisition.devices import RigDevices, logged_devices
from acquisition.plan import CampaignPlan
from acquisition.sequencer import Acquisition
from ctc.rig_session import open_devices
from foundation.clock import ScaledClock, real_margin_s
from foundation.config import RigConfig, default_sim_rig
from foundation.config.loader import validate
from foundation.config.writer import dump_toml
from foundation.simlink import SimLinkClient
from sim.operator import SimulatedOperator
from sim.serve import SimServices, serving

PLAN_TOML = """
name = "test"
views = [{views}]
[camera]
resolution = [256, 256]
[calibration]
images = 3
[unforced]
frames = 10
frame_rate_hz = 100
[forced]
frames = 100
frame_rate_hz = 10000
"""


SMALL_PLAN_TOML = """
name = "small"
views = [{views}]
[camera]
resolution = [256, 256]
[calibration]
images = 2
[unforced]
frames = {unforced_frames}
frame_rate_hz = 100
[forced]
frames = 20
frame_rate_hz = 10000
"""


SAVED_FORCING = 'setting = "saved.toml"\nretune_hot = false\n'
"""``extra`` for a small plan whose forced run applies the setting saved as ``saved.toml`` untuned."""


def write_small_plan(
    folder: Path, views: str = "{angle_deg = -30.0}", unforced_frames: int = 5, extra: str = ""
) -> Path:
    """A plan with the fewest frames a sitting needs; ``extra`` is appended to its ``[forced]`` table."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "campaign.toml"
    text = SMALL_PLAN_TOML.format(views=views, unforced_frames=unforced_frames) + extra
    path.write_text(text, encoding="utf-8")
    return path


def relay_watchdog_s(bench) -> float:
    """The relay's watchdog (real seconds in the rig file) in the clock time of ``bench`` (``clock``, ``rig``)."""
    return real_margin_s(bench.clock, bench.rig.solenoid.watchdog_timeout_s)


def fast_rig(
    clock_speed: float | None = None, watchdog_timeout_s: float | None = None, **safety: Any
) -> RigConfig:
    """The default simulated rig with short cool-downs (and ``safety`` overrides).

    Simulated time runs ``clock_speed`` times faster than real time; the heartbeat and the relay's
    watchdog (``watchdog_timeout_s``) stay real seconds (:attr:`SimBench.watchdog_s` is the watchdog in
    clock time; ``docs/safety.md``).
    """
    data = default_sim_rig().model_dump(mode="json", exclude_none=True)
    data["safety"].update({"cool_down_s": 0.5, "hot_run_max_s": 60.0, **safety})
    if watchdog_timeout_s is not None:
        data["solenoid"]["watchdog_timeout_s"] = watchdog_timeout_s
    if clock_speed is not None:
        data["sim"]["clock_speed"] = clock_speed
    return validate(RigConfig, data, "<fast test rig>")


def rig_toml(rig: RigConfig) -> str:
    return dump_toml(rig.model_dump(mode="json", exclude_none=True))


def write_plan(folder: Path, angles: list[float], extra: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    views = ", ".join(f"{{angle_deg = {a}}}" for a in angles)
    path = folder / "campaign.toml"
    path.write_text(PLAN_TOML.format(views=views) + extra, encoding="utf-8")
    return path


@dataclass
class SimBench:
    """A running simulated rig with its devices open, as an acquisition sees them."""

    services: SimServices
    rig: RigConfig
    devices: RigDevices
    clock: ScaledClock

    @property
    def model(self):
        return self.services.model

    @property
    def watchdog_s(self) -> float:
        return relay_watchdog_s(self)

    def device(self, name: str):
        return self.services.devices[name]

    def operator(self) -> SimulatedOperator:
        """The simulated operator's hands on this rig (answering every prompt with its default)."""
        return SimulatedOperator(SimLinkClient(*self.services.link.address))

    def acquisition(self, plan: CampaignPlan, folder: Path, **options: Any) -> Acquisition:
        prompter = options.pop("prompter", None) or _OnFirstPrompt(self)
        return Acquisition(
            plan,
            folder,
            self.rig,
            self.devices,
            self.clock,
            prompter,
            rig_toml=rig_toml(self.rig),
            progress=False,
            **options,
        )


class _OnFirstPrompt:
    """The bench's simulated operator, connected at the first prompt (an acquisition made only to plan,
    e.g. for ``todo``, may outlive the bench)."""

    def __init__(self, bench: SimBench) -> None:
        self.bench = bench
        self.operator: SimulatedOperator | None = None

    def ask(self, message: str, *, default: bool = True) -> bool:
        if self.operator is None:
            self.operator = self.bench.operator()
        return self.operator.ask(message, default=default)


@contextmanager
def sim_bench(rig: RigConfig | None = None) -> Iterator[SimBench]:
    """The simulated rig served in this process (wire level) and every device opened on it."""
    rig = rig or fast_rig()
    clock = ScaledClock(rig.sim.clock_speed)
    with serving(rig, clock) as services, ExitStack() as stack:
        devices = logged_devices(open_devices(services.rig, clock, stack))
        yield SimBench(services, services.rig, devices, clock)


def wait_until(bench: SimBench, condition, timeout_s: float = 5.0) -> float:
    """Sleep on the bench clock until ``condition()``; returns the clock time it held (AssertionError if never)."""
    deadline = bench.clock.now() + timeout_s
    while bench.clock.now() < deadline:
        if condition():
            return bench.clock.now()
        bench.clock.sleep(0.01)
    raise AssertionError(f"condition not met within {timeout_s} s of simulated time")
