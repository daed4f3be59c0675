"""``campaign.log``: every state change, step, prompt, device command and reply of a campaign.

While a campaign runs, the loggers of the acquisition (``acquisition``), the device proxies
(``ctc.devices``, one line per command and reply) and the drivers (``instruments``, wire-level detail at
debug level) also write to the campaign's log file, appended across sittings.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOGGERS = ("acquisition", "ctc.devices", "instruments", "foundation.runfile")
FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"


@contextmanager
def campaign_log(path: Path, level: int = logging.INFO) -> Iterator[logging.Handler]:
    """Append the campaign loggers' records at ``level`` and above to ``path`` during the block."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(path, encoding="utf-8")
    handler.setLevel(level)
    handler.setFormatter(logging.Formatter(FORMAT))
    changed: list[tuple[logging.Logger, int]] = []
    for name in LOGGERS:
        logger = logging.getLogger(name)
        changed.append((logger, logger.level))
        if logger.getEffectiveLevel() > level:
            logger.setLevel(level)
        logger.addHandler(handler)
    try:
        yield handler
    finally:
        for logger, old in changed:
            logger.removeHandler(handler)
            logger.setLevel(old)
        handler.close()
