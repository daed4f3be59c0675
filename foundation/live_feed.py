"""The live feed: what the process that owns the rig's devices publishes for the operator's live view.

Writers are the control loop and its threads (the interlock monitor, the sequencer's steps, the
tuning); the reader is the live view's server, at its own pace. A writer never waits on a reader:
:meth:`LiveFeed.set` replaces a topic's latest value and :meth:`LiveFeed.append` adds to a topic's
bounded history (a ``deque`` with ``maxlen``: when full, the oldest entry is dropped), both under a lock
held only for a dictionary store. The reader takes a :meth:`LiveFeed.snapshot` (a shallow copy) and
does every costly thing (spectra, images, JSON) in its own thread.

The one thing that flows the other way is the operator's safe stop: :meth:`LiveFeed.request_stop`
calls the handler the owner of the devices registered (the same path as its first Ctrl-C).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

log = logging.getLogger(__name__)

HISTORY = 240
"""Entries kept per history topic (the oldest dropped first)."""


@dataclass(frozen=True)
class FeedSnapshot:
    """A reader's copy of the feed: ``latest[topic] = (wall time s, value)``, ``history[topic] = [values]``."""

    version: int
    latest: dict[str, tuple[float, Any]]
    history: dict[str, list[Any]]


class LiveFeed:
    """Latest values and bounded histories by topic (see the module docstring)."""

    def __init__(self, history: int = HISTORY) -> None:
        self._history_len = history
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[float, Any]] = {}
        self._history: dict[str, deque[Any]] = {}
        self._version = 0
        self._stop_handler: Callable[[str], object] | None = None
        self._stop_requested: str | None = None

    # -- writing (never blocks on a reader) -------------------------------------------------------
    def set(self, topic: str, value: Any) -> None:
        """``topic``'s latest value (the caller hands it over: it must not change it afterwards)."""
        stamped = (time.time(), value)
        with self._lock:
            self._latest[topic] = stamped
            self._version += 1

    def append(self, topic: str, value: Any) -> None:
        """Add ``value`` to ``topic``'s bounded history (and make it the topic's latest value)."""
        stamped = (time.time(), value)
        with self._lock:
            queue = self._history.get(topic)
            if queue is None:
                queue = self._history[topic] = deque(maxlen=self._history_len)
            queue.append(value)
            self._latest[topic] = stamped
            self._version += 1

    def clear_history(self, topic: str) -> None:
        """Forget ``topic``'s history (a new tuning starts its own record list)."""
        with self._lock:
            self._history.pop(topic, None)
            self._latest.pop(topic, None)
            self._version += 1

    # -- reading ----------------------------------------------------------------------------------
    @property
    def version(self) -> int:
        """Grows by one at every write: a reader skips a snapshot when it has not changed."""
        return self._version

    def snapshot(self) -> FeedSnapshot:
        """A shallow copy of every topic."""
        with self._lock:
            return FeedSnapshot(
                self._version, dict(self._latest), {k: list(v) for k, v in self._history.items()}
            )

    # -- the safe stop ----------------------------------------------------------------------------
    def on_stop(self, handler: Callable[[str], object] | None) -> None:
        """Who runs the safe stop (the owner's first-Ctrl-C path); ``None`` when nothing can be stopped."""
        with self._lock:
            self._stop_handler = handler

    @property
    def stop_requested(self) -> str | None:
        """Why the safe stop was asked for, once it was."""
        return self._stop_requested

    def request_stop(self, reason: str) -> bool:
        """Ask the owner for the safe stop, once; True when a handler took the request."""
        with self._lock:
            handler, first = self._stop_handler, self._stop_requested is None
            if handler is None or not first:
                return handler is not None
            self._stop_requested = reason
        log.warning("live view: safe stop requested (%s)", reason)
        handler(reason)
        self.set("stop", {"reason": reason})
        return True
