"""Plot of a tuning: spin ratio and amplitude against record number (PNG)."""

from __future__ import annotations

from pathlib import Path

from acquisition.tuning import TuningResult


def plot_tuning(results: dict[str, TuningResult], path: str | Path, title: str = "Forcing tuning") -> Path:
    """Spin ratio (top) and amplitude / target (bottom) against record, one line per labelled tuning.

    Probes are drawn as open markers, iterations as filled ones; the grey bands are the tolerances.
    """
    from matplotlib.backends.backend_agg import (
        FigureCanvasAgg,  # loaded on first use: the command line starts fast
    )
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 5.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax_sr, ax_amp = fig.subplots(2, 1, sharex=True)
    for i, (label, result) in enumerate(results.items()):
        color = f"C{i % 10}"
        steps = result.steps
        x = [s.index + 1 for s in steps]
        sr = [s.spin_ratio for s in steps]
        amp = [s.amplitude_pa / result.target.amplitude_pa for s in steps]
        probe = [s.kind == "probe" for s in steps]
        for ax, y in ((ax_sr, sr), (ax_amp, amp)):
            ax.plot(x, y, "-", lw=1.0, color=color, label=label if ax is ax_sr else None)
            for is_probe, face in ((True, "none"), (False, color)):
                pts = [(xi, yi) for xi, yi, p in zip(x, y, probe, strict=True) if p == is_probe]
                if pts:
                    ax.plot(*zip(*pts, strict=True), "o", color=color, mfc=face, ms=5, ls="none")
        target, tol = result.target.spin_ratio, result.options.sr_tolerance
        ax_sr.axhspan(target - tol, target + tol, color="0.85", zorder=0)
        amp_tol = result.options.amplitude_tolerance
        ax_amp.axhspan(1.0 - amp_tol, 1.0 + amp_tol, color="0.85", zorder=0)
    ax_sr.set_ylabel("spin ratio SR")
    ax_sr.set_ylim(-1.1, 1.1)
    ax_sr.set_title(title + " (open: probes, filled: iterations)")
    ax_sr.legend(fontsize="small", loc="upper left")
    ax_amp.set_ylabel("amplitude / target")
    ax_amp.set_xlabel("record (probes included)")
    ax_amp.set_xticks(range(1, 1 + max(len(r.steps) for r in results.values())))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
