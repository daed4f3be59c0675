"""The thesis's qualitative findings (chapter 3) as checks on a study's rows.

Each check returns a :class:`Trend` with the numbers it judged, so the report can quote them and the
tests can assert them:

- ``arc``: Q rises with the arc width beta far more than with the view count Nc (figures 3.1, 3.2):
  the median over Nc of ``Q(beta_max) - Q(beta_min)`` is positive and more than twice the magnitude of
  the median over beta of ``Q(Nc_max) - Q(Nc_min)``.
- ``reflection_last_view``: under MART a strip in the last-processed view costs the most Q and at least
  twice what it costs in the first view (figures 3.5, 3.6).
- ``reflection_reorder``: processing that view first instead (order reversed) recovers Q under MART.
- ``shift_reorder``: a calibration shift in the last view costs less once that view is moved to the
  middle of the order (figure 3.8).
- ``order_independent``: SMART and SIRT, which update from all views at once, give the same Q whatever
  the order (to 1e-4). SART (Andersen & Kak) updates view by view like MART, so it is order-dependent
  by construction; its change is reported, not judged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ORDER_TOLERANCE_Q = 1e-4


@dataclass(frozen=True)
class Trend:
    name: str
    holds: bool
    detail: str
    numbers: dict


def _q(rows, **match) -> float | None:
    hits = [r["Q"] for r in rows if all(r.get(k) == v for k, v in match.items())]
    return hits[0] if hits else None


def arc_trend(rows: list[dict]) -> Trend:
    betas = sorted({r["beta_deg"] for r in rows})
    views = sorted({r["views"] for r in rows})
    beta_gain = float(
        np.median(
            [_q(rows, beta_deg=betas[-1], views=n) - _q(rows, beta_deg=betas[0], views=n) for n in views]
        )
    )
    nc_gain = float(
        np.median(
            [_q(rows, beta_deg=b, views=views[-1]) - _q(rows, beta_deg=b, views=views[0]) for b in betas]
        )
    )
    holds = beta_gain > 0 and beta_gain > 2 * abs(nc_gain)
    return Trend(
        "arc",
        holds,
        f"median Q gain from beta {betas[0]:g} to {betas[-1]:g} deg: {beta_gain:+.3f}; "
        f"from Nc {views[0]} to {views[-1]}: {nc_gain:+.3f}",
        {"beta_gain": beta_gain, "nc_gain": nc_gain},
    )


def reflection_drops(rows: list[dict], method: str) -> tuple[float, dict[int, float]]:
    """(worst fraction, {view: Q(no strip) - Q(strip in view)}) for ``method`` in the default order."""
    mine = [r for r in rows if r["method"] == method and r["order"] == "forward"]
    clean = _q(mine, fraction=0.0)
    worst = max(r["fraction"] for r in mine)
    return worst, {
        r["reflection_view"]: clean - r["Q"] for r in mine if r["fraction"] == worst and r["reflection_view"]
    }


def reflection_trends(rows: list[dict]) -> list[Trend]:
    n = rows[0]["views"]
    worst, drops = reflection_drops(rows, "mart")
    last, first = drops.get(n), drops.get(1)
    out = []
    if last is not None and first is not None:
        holds = last >= max(drops.values()) - 1e-12 and last >= 2 * first and last > 0.01
        out.append(
            Trend(
                "reflection_last_view",
                holds,
                f"MART, strip of {worst:.0%}: Q drops {first:.3f} in view 1 (processed first), "
                f"{last:.3f} in view {n} (processed last); largest drop "
                f"{max(drops.values()):.3f} in view {max(drops, key=drops.get)}",
                {"first": first, "last": last, "drops": drops},
            )
        )
    forward = _q(rows, method="mart", reflection_view=n, fraction=worst, order="forward")
    backward = _q(rows, method="mart", reflection_view=n, fraction=worst, order="reversed")
    if forward is not None and backward is not None:
        out.append(
            Trend(
                "reflection_reorder",
                backward > forward,
                f"MART, strip of {worst:.0%} in view {n}: Q {forward:.3f} processed last, "
                f"{backward:.3f} processed first (order reversed)",
                {"last": forward, "first": backward},
            )
        )
    out.append(order_independence(rows))
    return out


def order_independence(rows: list[dict]) -> Trend:
    n = rows[0]["views"]
    changes = {}
    for method in sorted({r["method"] for r in rows}):
        mine = [r for r in rows if r["method"] == method and r["reflection_view"] == n]
        worst = max((r["fraction"] for r in mine), default=None)
        forward = _q(mine, fraction=worst, order="forward")
        backward = _q(mine, fraction=worst, order="reversed")
        if forward is not None and backward is not None:
            changes[method] = backward - forward
    simultaneous = {m: d for m, d in changes.items() if m in ("smart", "sirt")}
    holds = bool(simultaneous) and all(abs(d) <= ORDER_TOLERANCE_Q for d in simultaneous.values())
    detail = "; ".join(f"{m.upper()} {d:+.4f}" for m, d in changes.items())
    return Trend(
        "order_independent",
        holds,
        f"Q change when the view order is reversed: {detail}",
        {"changes": changes},
    )


def shift_trends(rows: list[dict]) -> list[Trend]:
    orders = list(dict.fromkeys(r["order"] for r in rows))
    default, swapped = orders[0], orders[-1]
    n = rows[0]["views"]
    worst = max(r["shift_px"] for r in rows)
    swap_views = sorted({r["shift_view"] for r in rows if r["order"] == swapped and r["shift_view"]})
    last = n if n in swap_views else swap_views[-1]
    q_default = _q(rows, order=default, shift_view=last, shift_px=worst)
    q_swapped = _q(rows, order=swapped, shift_view=last, shift_px=worst)
    clean = _q(rows, order=default, shift_px=0.0)
    drops = {
        r["shift_view"]: clean - r["Q"]
        for r in rows
        if r["order"] == default and r["shift_px"] == worst and r["shift_view"]
    }
    return [
        Trend(
            "shift_reorder",
            q_swapped > q_default,
            f"{worst:g} px shift in view {last}: Q {q_default:.3f} processed last, {q_swapped:.3f} with "
            f"the order {swapped}",
            {"last": q_default, "swapped": q_swapped, "drops": drops},
        )
    ]


def all_trends(rows_by_study: dict[str, list[dict]]) -> list[Trend]:
    out = []
    if rows_by_study.get("arc"):
        out.append(arc_trend(rows_by_study["arc"]))
    if rows_by_study.get("reflection"):
        out += reflection_trends(rows_by_study["reflection"])
    if rows_by_study.get("shift"):
        out += shift_trends(rows_by_study["shift"])
    return out
