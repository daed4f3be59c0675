"""The simulated rig's own state on the live feed, for ``ctc sim serve --live``.

The server owns no driver: what it shows is the physical model (the flows the MFC emulators deliver,
the relay the heartbeat holds, the flame), read under the model's lock a few times a second.
"""

from __future__ import annotations

import logging
import math
import threading

from foundation.live_feed import LiveFeed
from sim.rig_model import SimRig

log = logging.getLogger(__name__)

SAMPLE_PERIOD_S = 0.25


def sample_model(feed: LiveFeed, model: SimRig) -> None:
    """Publish the model's flows (``mfc``), relay (``solenoid``) and flame (``hot``)."""
    with model.lock:
        model.advance()
        units = {name: {"flow_slpm": flow.flow_slpm, "setpoint_slpm": flow.setpoint_slpm}
                 for name, flow in model.flows.items()}  # fmt: skip
        phi, velocity = model.phi(), model.bulk_velocity_m_s()
        open_, lit = model.solenoid_open(), model.flame_lit
    feed.set(
        "mfc", {"units": units, "phi": phi if math.isfinite(phi) else None, "bulk_velocity_m_s": velocity}
    )
    feed.set("solenoid", {"open": open_, "heartbeat_period_s": model.config.solenoid.heartbeat_period_s,
                          "worst_gap_real_s": 0.0, "fault": None})  # fmt: skip
    feed.set("step", {"name": f"serving the simulated rig; flame {'lit' if lit else 'out'}", "number": 0})


class ModelSampler:
    """A daemon thread running :func:`sample_model` every :data:`SAMPLE_PERIOD_S` real seconds."""

    def __init__(self, feed: LiveFeed, model: SimRig) -> None:
        self.feed, self.model = feed, model
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-sim-sampler", daemon=True)

    def __enter__(self) -> ModelSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(SAMPLE_PERIOD_S):
            try:
                sample_model(self.feed, self.model)
            except Exception as exc:  # the view never stops the simulator
                log.warning("live view: sampling the simulated rig failed: %s", exc)
