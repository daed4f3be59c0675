"""The study's files: one CSV per study, PNG plots of Q against the swept parameters, PNG slices.

Plots are drawn with matplotlib's Agg backend (no display needed). File names:
``<study>.csv``; ``arc_q_vs_views.png`` (figure 3.1), ``arc_q_vs_beta.png`` (3.2),
``calibration_model.png`` (table 3.1), ``reflection.png`` (3.5, 3.6), ``shift.png`` (3.7, 3.8),
``algorithms.png``, ``experiment.png``; ``slices_<study>.png`` (phantom vs reconstruction, like 2.7, 3.3);
``study.toml``, the run's complete configuration (``--config`` on it reruns the same study).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ctc.studies.phantom_study.cases import CaseResult  # noqa: E402
from ctc.studies.phantom_study.config import StudyConfig  # noqa: E402
from ctc.studies.phantom_study.runner import StudyResults  # noqa: E402


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a valid TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")


def to_toml(data: dict, prefix: str = "") -> str:
    """``data`` (a config dump: tables, scalars, lists, inline tables) as TOML; ``None`` values are left out."""
    scalars = [
        f"{k} = {_toml_value(v)}" for k, v in data.items() if v is not None and not isinstance(v, dict)
    ]
    tables = [to_toml(v, f"{prefix}{k}.") for k, v in data.items() if isinstance(v, dict)]
    head = [f"[{prefix[:-1]}]"] if prefix and scalars else []
    return "\n".join(part for part in ("\n".join(head + scalars), *tables) if part) + "\n"


def write_config(path: Path, config: StudyConfig) -> Path:
    """The run's complete configuration as a study file: ``--config`` on it reruns the same study."""
    path.write_text(
        "# the complete configuration of this phantom study run\n" + to_toml(config.model_dump(mode="json")),
        encoding="utf-8",
    )
    return path


def write_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` as CSV, columns in order of first appearance."""
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (f"{v:.6f}" if isinstance(v, float) else v) for k, v in r.items()})


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _line(ax, rows, x: str, label: str, **style):
    rows = sorted(rows, key=lambda r: r[x])
    ax.plot([r[x] for r in rows], [r["Q"] for r in rows], marker="o", ms=3, label=label, **style)


def plot_arc(rows: list[dict], out: Path) -> list[Path]:
    betas = sorted({r["beta_deg"] for r in rows})
    views = sorted({r["views"] for r in rows})
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    cmap = plt.get_cmap("viridis")
    for k, b in enumerate(betas):
        _line(
            ax,
            [r for r in rows if r["beta_deg"] == b],
            "views",
            f"beta = {b:g} deg",
            color=cmap(k / max(len(betas) - 1, 1)),
        )
    ax.set(xlabel="number of views Nc", ylabel="Q", title=f"Q against Nc ({rows[0]['phantom']} phantom)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    paths = [_save(fig, out / "arc_q_vs_views.png")]
    n15 = min(views, key=lambda n: abs(n - 15))
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    _line(ax, [r for r in rows if r["views"] == n15], "beta_deg", f"Nc = {n15}")
    ax.set(xlabel="arc width beta (deg)", ylabel="Q", title=f"Q against beta, Nc = {n15}")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "arc_q_vs_beta.png"))
    return paths


def plot_calibration_model(rows: list[dict], out: Path) -> list[Path]:
    layouts = list(dict.fromkeys((r["beta_deg"], r["views"]) for r in rows))
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    x = np.arange(len(layouts))
    for k, model in enumerate(("pinhole", "polynomial")):
        q = [
            next(r["Q"] for r in rows if (r["beta_deg"], r["views"]) == lay and r["camera_model"] == model)
            for lay in layouts
        ]
        ax.bar(x + (k - 0.5) * 0.38, q, 0.38, label=model)
    ax.set_xticks(x, [f"{b:g}/{n}" for b, n in layouts])
    lo = min(r["Q"] for r in rows)
    ax.set(
        xlabel="beta (deg) / Nc", ylabel="Q", ylim=(max(0.0, lo - 0.05), 1.0), title="pinhole vs polynomial"
    )
    ax.legend()
    return [_save(fig, out / "calibration_model.png")]


def plot_reflection(rows: list[dict], out: Path) -> list[Path]:
    methods = list(dict.fromkeys(r["method"] for r in rows))
    fig, axes = plt.subplots(1, len(methods), figsize=(4.2 * len(methods), 3.8), squeeze=False, sharey=True)
    for ax, method in zip(axes[0], methods, strict=True):
        mine = [r for r in rows if r["method"] == method and r["order"] == "forward"]
        clean = [r for r in mine if r["fraction"] == 0.0]
        views = sorted({r["reflection_view"] for r in mine if r["reflection_view"]})
        cmap = plt.get_cmap("plasma")
        for k, v in enumerate(views):
            _line(
                ax,
                clean + [r for r in mine if r["reflection_view"] == v],
                "fraction",
                f"view {v}",
                color=cmap(k / max(len(views) - 1, 1)),
            )
        ax.set(xlabel="strip intensity (fraction of the image sum)", title=method.upper())
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    axes[0][0].set_ylabel("Q")
    return [_save(fig, out / "reflection.png")]


def plot_shift(rows: list[dict], out: Path) -> list[Path]:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for order, style in zip(dict.fromkeys(r["order"] for r in rows), ("-", "--"), strict=False):
        mine = [r for r in rows if r["order"] == order]
        clean = [r for r in mine if r["shift_px"] == 0.0]
        for v in sorted({r["shift_view"] for r in mine if r["shift_view"]}):
            _line(
                ax,
                clean + [r for r in mine if r["shift_view"] == v],
                "shift_px",
                f"view {v}, {order}",
                linestyle=style,
            )
    ax.set(xlabel="calibration shift (px)", ylabel="Q", title="uniform calibration error in one view")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=2)
    return [_save(fig, out / "shift.png")]


def plot_algorithms(rows: list[dict], out: Path) -> list[Path]:
    phantoms = list(dict.fromkeys(r["phantom"] for r in rows))
    fig, axes = plt.subplots(1, len(phantoms), figsize=(4.2 * len(phantoms), 3.8), squeeze=False, sharey=True)
    colours = dict(zip(("mart", "smart", "sart", "sirt"), ("C0", "C1", "C2", "C3"), strict=True))
    styles = ("-", "--", ":", "-.")
    mus = sorted({r["relaxation"] for r in rows})
    for ax, ph in zip(axes[0], phantoms, strict=True):
        for method in dict.fromkeys(r["method"] for r in rows):
            for mu, style in zip(mus, styles * 4, strict=False):
                _line(
                    ax,
                    [
                        r
                        for r in rows
                        if r["phantom"] == ph and r["method"] == method and r["relaxation"] == mu
                    ],
                    "iterations",
                    f"{method.upper()} mu={mu:g}",
                    color=colours[method],
                    linestyle=style,
                )
        ax.set(
            xlabel="iterations",
            title=ph,
            xscale="log" if max(r["iterations"] for r in rows) > 10 else "linear",
        )
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("Q")
    axes[0][-1].legend(fontsize=6, ncol=2)
    return [_save(fig, out / "algorithms.png")]


def plot_experiment(rows: list[dict], out: Path) -> list[Path]:
    labels = list(dict.fromkeys((r["phantom"], r["beta_deg"], r["views"]) for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    fig, ax = plt.subplots(figsize=(max(5.0, 1.1 * len(labels)), 3.8))
    x = np.arange(len(labels))
    width = 0.8 / len(methods)
    for k, m in enumerate(methods):
        q = [
            next(
                (
                    r["Q"]
                    for r in rows
                    if (r["phantom"], r["beta_deg"], r["views"]) == lab and r["method"] == m
                ),
                np.nan,
            )
            for lab in labels
        ]
        ax.bar(x + (k - (len(methods) - 1) / 2) * width, q, width, label=m.upper())
    ax.set_xticks(x, [f"{p}\n{b:g}/{n}" for p, b, n in labels], fontsize=7)
    ax.set(
        ylabel="Q",
        ylim=(max(0.0, min(r["Q"] for r in rows) - 0.05), 1.0),
        title="experiment layout (600 mm, 7 px/mm)",
    )
    ax.legend()
    return [_save(fig, out / "experiment.png")]


def plot_slices(results: list[CaseResult], out: Path, name: str) -> list[Path]:
    """Phantom vs reconstruction, XZ at Y = 0 and XY at Z = 0, one row per kept case."""
    if not results:
        return []
    fig, axes = plt.subplots(len(results), 4, figsize=(9.6, 2.5 * len(results)), squeeze=False)
    for row, res in zip(axes, results, strict=True):
        c = res.case
        for ax, key, title in zip(
            row,
            ("xz_truth", "xz_rec", "xy_truth", "xy_rec"),
            ("phantom XZ, Y=0", "reconstruction XZ", "phantom XY, Z=0", "reconstruction XY"),
            strict=True,
        ):
            img = res.slices[key]
            ax.imshow(img.T, origin="lower", cmap="inferno", vmin=0, vmax=float(img.max()) or 1.0)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(title, fontsize=7)
        row[0].set_ylabel(
            f"{c.phantom}\n{c.method.upper()} {c.beta_deg:g}/{c.views}\nQ={res.row['Q']:.3f}", fontsize=7
        )
    return [_save(fig, out / f"slices_{name}.png")]


PLOTS: dict[str, Callable[[list[dict], Path], list[Path]]] = {
    "arc": plot_arc,
    "calibration_model": plot_calibration_model,
    "reflection": plot_reflection,
    "shift": plot_shift,
    "algorithms": plot_algorithms,
    "experiment": plot_experiment,
}


def write_outputs(results: StudyResults, out: Path) -> list[Path]:
    """Write every CSV and PNG of ``results`` into ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_config(out / "study.toml", results.config)]
    for name, rows in results.rows.items():
        path = out / f"{name}.csv"
        write_csv(path, rows)
        paths.append(path)
        paths += PLOTS[name](rows, out)
        paths += plot_slices(results.slices.get(name, []), out, name)
    return paths
