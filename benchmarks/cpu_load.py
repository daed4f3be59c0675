"""Keep every core busy while a benchmark measures something that must not depend on an idle machine."""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Iterator
from contextlib import contextmanager


def _spin(stop: mp.synchronize.Event) -> None:
    while not stop.is_set():
        sum(i * i for i in range(10000))


@contextmanager
def busy_cores(count: int | None = None) -> Iterator[int]:
    """One busy-loop process per core (or ``count``) for the duration of the block; yields how many."""
    stop = mp.Event()
    processes = [
        mp.Process(target=_spin, args=(stop,), daemon=True) for _ in range(count or os.cpu_count() or 2)
    ]
    for process in processes:
        process.start()
    try:
        yield len(processes)
    finally:
        stop.set()
        for process in processes:
            process.join(timeout=5)
