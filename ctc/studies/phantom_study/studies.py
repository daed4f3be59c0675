"""The studies: each turns its config section into the list of :class:`~.cases.Case` it needs.

``STUDY_CASES[name](config)`` gives the cases of study ``name``; :mod:`.runner` runs them all in one
pool and hands the rows back per study.
"""

from __future__ import annotations

from collections.abc import Callable

from ctc.studies.phantom_study.cases import Case
from ctc.studies.phantom_study.config import StudyConfig


def _base(config: StudyConfig) -> dict:
    r = config.reconstruction
    return {"method": r.method, "iterations": r.iterations, "relaxation": r.relaxation}


def arc_cases(config: StudyConfig) -> list[Case]:
    """Arc width x view count (figures 3.1, 3.2); the ``slices`` layouts keep XZ/XY slices (figure 3.3)."""
    s = config.arc
    keep = {(float(lay.beta_deg), lay.views) for lay in s.slices}
    return [
        Case("arc", s.phantom, float(b), n, **_base(config), keep_slice=(float(b), n) in keep)
        for b in s.beta_deg
        for n in s.views
    ]


def calibration_model_cases(config: StudyConfig) -> list[Case]:
    """Each layout reconstructed with the true pinhole cameras and with fitted polynomial ones (table 3.1)."""
    s = config.calibration_model
    return [
        Case(
            "calibration_model",
            s.phantom,
            float(lay.beta_deg),
            lay.views,
            **_base(config),
            camera_model=model,
        )
        for lay in s.layouts
        for model in ("pinhole", "polynomial")
    ]


def _reversed(n: int) -> tuple[int, ...]:
    return tuple(range(n, 0, -1))


def reflection_cases(config: StudyConfig) -> list[Case]:
    """A strip in one view at a time; MART over ``mart_views``, the other methods over ``other_views``.

    Every method also runs the last view's worst strip with the view order reversed (that view then
    processed first): MART's Q recovers, SMART/SIRT are unchanged (order-independent by definition).
    """
    s = config.reflection
    n = s.layout.views
    b = float(s.layout.beta_deg)
    base = _base(config)
    runs = [("mart", base["iterations"], list(range(1, n + 1)) if s.mart_views == "all" else s.mart_views)]
    runs += [(m, s.other_iterations[m], s.other_views) for m in s.other_methods]
    cases = []
    for method, iterations, views in runs:
        common = {"method": method, "iterations": iterations, "relaxation": base["relaxation"]}
        cases.append(
            Case(
                "reflection",
                s.phantom,
                b,
                n,
                **common,
                params=(("reflection_view", 0), ("fraction", 0.0), ("order", "forward")),
            )
        )
        for fraction in s.fractions:
            if fraction == 0:
                continue
            for v in views:
                cases.append(
                    Case(
                        "reflection",
                        s.phantom,
                        b,
                        n,
                        **common,
                        reflection_view=v,
                        reflection_fraction=fraction,
                        params=(("reflection_view", v), ("fraction", fraction), ("order", "forward")),
                    )
                )
        worst = max(s.fractions)
        cases.append(
            Case(
                "reflection",
                s.phantom,
                b,
                n,
                **common,
                reflection_view=n,
                reflection_fraction=worst,
                view_order=_reversed(n),
                params=(("reflection_view", n), ("fraction", worst), ("order", "reversed")),
            )
        )
    return cases


def shift_cases(config: StudyConfig) -> list[Case]:
    """A uniform image shift in one view, in the default order and with ``swap`` exchanged (3.7, 3.8)."""
    s = config.shift
    n = s.layout.views
    a, b = s.swap
    swapped = list(range(1, n + 1))
    swapped[a - 1], swapped[b - 1] = b, a
    orders = (("default", None), (f"swap {a}<->{b}", tuple(swapped)))
    cases = []
    for label, order in orders:
        views = s.views if order is None else sorted({a, b})
        for v in views:
            for px in s.shift_px:
                if px == 0 and v != views[0]:
                    continue  # one unshifted reference per order
                cases.append(
                    Case(
                        "shift",
                        s.phantom,
                        float(s.layout.beta_deg),
                        n,
                        **_base(config),
                        shift_view=v if px else None,
                        shift_px=px,
                        shift_direction_deg=s.direction_deg,
                        view_order=order,
                        params=(("shift_view", v if px else 0), ("shift_px", px), ("order", label)),
                    )
                )
    return cases


def algorithm_cases(config: StudyConfig) -> list[Case]:
    """Every method x relaxation x iteration count on every phantom (thesis further work 6.2.4, 6.2.5)."""
    s = config.algorithms
    return [
        Case(
            "algorithms",
            ph,
            float(s.layout.beta_deg),
            s.layout.views,
            method=m,
            iterations=it,
            relaxation=mu,
            keep_slice=(m == "mart" and it == max(s.iterations) and mu == 1.0),
        )
        for ph in s.phantoms
        for m in s.methods
        for mu in s.relaxation
        for it in s.iterations
    ]


def experiment_cases(config: StudyConfig) -> list[Case]:
    """The experiment's layouts at 600 mm and 7 px/mm (docs/conventions.md), per phantom and method."""
    s = config.experiment
    base = _base(config)
    cases = []
    for ph in s.phantoms:
        for lay in s.layouts:
            for m in s.methods:
                iterations = s.smart_iterations if m in ("smart", "sirt") else base["iterations"]
                cases.append(
                    Case(
                        "experiment",
                        ph,
                        float(lay.beta_deg),
                        lay.views,
                        method=m,
                        iterations=iterations,
                        relaxation=base["relaxation"],
                        rig="experiment",
                        keep_slice=(m == "mart" and lay == s.layouts[0]),
                    )
                )
    return cases


STUDY_CASES: dict[str, Callable[[StudyConfig], list[Case]]] = {
    "arc": arc_cases,
    "calibration_model": calibration_model_cases,
    "reflection": reflection_cases,
    "shift": shift_cases,
    "algorithms": algorithm_cases,
    "experiment": experiment_cases,
}
