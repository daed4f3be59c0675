"""The simulated operator: answers the sequencer's prompts by doing what they ask on the simulated rig.

On the real rig the prompts ("move the camera to -30 deg and lock the hinge", "insert the calibration
plate", "remove the plate", "cap the lens", "place the diffuser in front of the lens and light the
flat-field source", ...) are done by hand. On a simulated rig, ``--yes`` hands them to this operator,
which acts through the simulator link (``camera.set_view_angle``, ``rig.plate``, ``camera.lens_cap``,
``rig.flat_field``) the way the operator's hands would, so that a campaign recorded unattended on the
simulator has its views at the right angles, real plate images in its calibration runs, dark frames
with the lens capped and flat fields of the flat-field source. Prompts it does not know are answered with
their default. It fits the sequencer's ``Prompter`` protocol (``ask(message, *, default) -> bool``).

Given ``answers`` (another prompter, e.g. the console's), it is the hands of a person rehearsing by hand:
each prompt is asked there first, and when it is answered yes (done), the step is done on the simulated
rig, so an interactive rehearsal records the same data as ``--yes``.
"""

from __future__ import annotations

import logging
import re

from acquisition.protocols import Prompter
from foundation.simlink import SimLinkClient

log = logging.getLogger(__name__)

_MOVE = re.compile(r"^move the camera to (?P<angle>[-+]?\d+(?:\.\d+)?) deg")


class SimulatedOperator:
    """Does each prompt's manual step on the simulated rig, then answers yes (the default)."""

    def __init__(self, link: SimLinkClient, answers: Prompter | None = None) -> None:
        self.link = link
        self.answers = answers
        """Who answers the prompts (None: every prompt with its default, as ``--yes``)."""
        self.asked: list[str] = []

    @classmethod
    def connect(cls, address: str, answers: Prompter | None = None) -> SimulatedOperator:
        """An operator for the simulated rig whose simulator link is at ``host:port``."""
        host, _, port = address.rpartition(":")
        return cls(SimLinkClient(host, int(port)), answers)

    def ask(self, message: str, *, default: bool = True) -> bool:
        self.asked.append(message)
        answer = default if self.answers is None else self.answers.ask(message, default=default)
        if answer:
            self._do(message)
        log.info("simulated operator: %r answered %s", message, "yes (done)" if answer else "no")
        return answer

    def _do(self, message: str) -> None:
        """The manual step ``message`` asks for, on the simulated rig."""
        move = _MOVE.match(message)
        if move:
            self.link.call("camera.set_view_angle", {"angle_deg": float(move.group("angle"))})
        elif message.startswith("insert the calibration plate") or message.startswith(
            "remove the plate and insert it again"
        ):
            self.link.call("rig.plate", {"inserted": True})
        elif message.startswith("remove the plate"):
            self.link.call("rig.plate", {"inserted": False})
        elif message.startswith("cap the lens"):
            self.link.call("camera.lens_cap", {"capped": True})
        elif message.startswith("uncap the lens"):
            self.link.call("camera.lens_cap", {"capped": False})
        elif message.startswith("place the diffuser"):
            self.link.call("rig.flat_field", {"on": True})
        elif message.startswith("switch off the flat-field source"):
            self.link.call("rig.flat_field", {"on": False})

    def close(self) -> None:
        self.link.close()
