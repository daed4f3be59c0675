"""The registry of reconstruction methods: the one list the API, the configs and the CLI take.

:func:`reconstruction.reconstruct` validates ``method`` against it and runs the method's update; the
pipeline config (``reconstruction.method``), the phantom study's configs and ``ctc process --method``
take their choices from :data:`METHOD_NAMES`. This module imports nothing heavy, so a command's
``--help`` can list the methods without loading numba.

A new method: its module in ``reconstruction/algorithms/``, an entry here, and its update in
``reconstruction/reconstruct.py``'s ``_UPDATES``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class Method:
    """What the drivers of a reconstruction need to know about a method."""

    name: str
    summary: str
    view_by_view: bool
    """True: one view at a time in ``view_order`` (the order matters); False: all views at once."""
    row_sums: bool
    """True: the update divides by the row sums of the projection (SART, SIRT)."""


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "mart",
            "block MART, multiplicative, view by view (thesis 2.1.3)",
            view_by_view=True,
            row_sums=False,
        ),
        Method("smart", "simultaneous MART, all views at once", view_by_view=False, row_sums=False),
        Method(
            "sart", "SART, additive, view by view (Andersen & Kak 1984)", view_by_view=True, row_sums=True
        ),
        Method("sirt", "SIRT, additive, all views at once", view_by_view=False, row_sums=True),
    )
}
METHOD_NAMES: tuple[str, ...] = tuple(METHODS)
MethodName = Literal[METHOD_NAMES]  # type: ignore[valid-type]  # the pydantic field type of a method name
