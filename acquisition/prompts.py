"""Prompts for the steps that need hands ("move the camera to -30 deg and lock the hinge").

Every prompt has a default (Enter accepts it) and a way to abort (``a``/``abort``, or end of input).
:class:`ConsolePrompter` asks on the terminal; :class:`AutoPrompter` answers every prompt with its
default, for unattended runs (both are :class:`acquisition.protocols.Prompter`); the command line allows it only on a fully simulated rig (a hot rig is
watched at all times).
"""

from __future__ import annotations

import logging
import sys
from typing import TextIO

from foundation.errors import CtcError

log = logging.getLogger(__name__)


class PromptAborted(CtcError):
    """The operator chose to abort at a prompt."""


class ConsolePrompter:
    """Prompts on a terminal: ``[Y/n/a]`` (yes, no, abort)."""

    def __init__(self, stdin: TextIO | None = None, stdout: TextIO | None = None) -> None:
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stderr

    def ask(self, message: str, *, default: bool = True) -> bool:
        choices = "[Y/n/a=abort]" if default else "[y/N/a=abort]"
        while True:
            self.stdout.write(f"\n>>> {message} {choices} ")
            self.stdout.flush()
            line = self.stdin.readline()
            if not line:
                raise PromptAborted(f"no answer to {message!r} (end of input): aborted")
            answer = line.strip().lower()
            log.info("prompt %r answered %r", message, answer or "(default)")
            if answer == "":
                return default
            if answer in ("y", "yes", "done", "ok"):
                return True
            if answer in ("n", "no"):
                return False
            if answer in ("a", "abort", "q", "quit"):
                raise PromptAborted(f"aborted by the operator at {message!r}")
            self.stdout.write("answer y (yes), n (no) or a (abort)\n")


class AutoPrompter:
    """Answers every prompt with its default and logs it (``--yes``)."""

    def __init__(self) -> None:
        self.asked: list[str] = []

    def ask(self, message: str, *, default: bool = True) -> bool:
        self.asked.append(message)
        log.info("prompt %r answered %s automatically (--yes)", message, "yes" if default else "no")
        return default
