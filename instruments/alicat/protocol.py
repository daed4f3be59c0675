"""Framing of the Alicat ASCII protocol: one command, its reply lines, with checks and retries.

A command is ``<unit ID><command>\\r``; every reply line ends in a single CR. Before sending, the
input is drained (a late reply to a timed-out command must not be taken for this one). Reply lines are
stripped of NUL bytes; blank lines are skipped. A line whose first field is another unit's ID is
logged and skipped: it is never taken as ours. ``?`` is a rejection (not retried: the unit will
reject it again). A timeout or an unreadable reply is retried up to ``retries`` times; after a
timeout the next exchange first waits ``idle_s`` so that a late reply is discarded, not taken for the
answer to the next command.
"""

from __future__ import annotations

import logging
import time

from instruments.alicat.errors import (
    AlicatError,
    AlicatGarbledError,
    AlicatRejectedError,
    AlicatTimeoutError,
    AlicatWrongUnitError,
)
from instruments.alicat.transport import SerialTransport

log = logging.getLogger(__name__)


class AlicatProtocol:
    """Exchange commands with the units of one bus."""

    def __init__(
        self,
        transport: SerialTransport,
        *,
        timeout_s: float = 0.5,
        retries: int = 2,
        idle_s: float = 0.15,
    ) -> None:
        self.transport = transport
        self.timeout_s = timeout_s
        self.retries = retries
        self.idle_s = idle_s
        self._late_reply_possible = False

    def query(self, unit_id: str, command: str, *, multiline: bool = False) -> list[str]:
        """Send ``command`` to ``unit_id``; the reply lines (text, without the CR).

        ``multiline`` replies (``??D*``, ``??M*``) end when no line arrives for ``idle_s``.
        Raises a subclass of :class:`AlicatError` naming the unit and the command.
        """
        last: AlicatError | None = None
        for attempt in range(self.retries + 1):
            try:
                return self._exchange(unit_id, command, multiline)
            except AlicatRejectedError:
                raise
            except (AlicatTimeoutError, AlicatGarbledError, AlicatWrongUnitError) as exc:
                last = exc
                log.info("%s (attempt %d of %d)", exc, attempt + 1, self.retries + 1)
        assert last is not None
        raise type(last)(f"{_detail(last)} after {self.retries + 1} attempts", unit_id, command)

    def _exchange(self, unit_id: str, command: str, multiline: bool) -> list[str]:
        with self.transport.lock:
            if self._late_reply_possible:
                # after a timeout the unit may still answer: let a late reply arrive, then discard it
                time.sleep(self.idle_s)
                self._late_reply_possible = False
            self.transport.drain()
            self.transport.write(f"{unit_id}{command}\r".encode("ascii"))
            lines: list[str] = []
            foreign = 0
            deadline = time.monotonic() + self.timeout_s
            while True:
                remaining = deadline - time.monotonic()
                if lines and multiline:
                    remaining = self.idle_s
                raw = self.transport.read_line(max(remaining, 0.0))
                if raw is None:
                    if lines:
                        return lines
                    if foreign:
                        raise AlicatWrongUnitError(
                            f"only replies from other units arrived ({foreign}) in {self.timeout_s} s",
                            unit_id,
                            command,
                        )
                    self._late_reply_possible = True
                    raise AlicatTimeoutError(f"no reply in {self.timeout_s} s", unit_id, command)
                try:
                    text = raw.decode("ascii").strip()
                except UnicodeDecodeError:
                    raise AlicatGarbledError(f"unreadable reply {raw[:40]!r}", unit_id, command) from None
                if not text:
                    continue
                if text == "?":
                    raise AlicatRejectedError("rejected by the unit ('?')", unit_id, command)
                if not text.isprintable():
                    raise AlicatGarbledError(f"unreadable reply {text[:40]!r}", unit_id, command)
                first = text.split(maxsplit=1)[0]
                if first != unit_id and not _is_unit_id(first):
                    raise AlicatGarbledError(f"unreadable reply {text[:40]!r}", unit_id, command)
                if first != unit_id:
                    foreign += 1
                    log.warning("unit %s %r: skipped a reply from another unit: %r", unit_id, command, text)
                    continue
                lines.append(text)
                if not multiline:
                    return lines


def _detail(error: AlicatError) -> str:
    """The message of ``error`` without the 'Alicat unit X command Y: ' prefix."""
    return str(error).split(": ", 1)[-1]


def _is_unit_id(token: str) -> bool:
    return len(token) == 1 and "A" <= token <= "Z"
