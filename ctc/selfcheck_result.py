"""The outcome of one self-check, shared by the self-check modules."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Check:
    """Outcome of one self-check."""

    name: str
    ok: bool
    detail: str
