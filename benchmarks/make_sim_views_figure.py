"""Make docs/img/sim-views.png: what the simulated camera sees at three view angles.

Top row: the dual-plane calibration plate at 550 nm through the quartz enclosure (uneven lighting, the
lens's depth-dependent defocus at f/2.8, so at wide angles the far side of the plate blurs). Bottom
row: the simulated V-flame (OH*, 310 nm) forced by a spinning mode at 955 Hz, one frame with
intensifier noise, 12-bit counts.

    python benchmarks/make_sim_views_figure.py [--out sim-views.png] [--angles -60 0 60]

(``--out docs/img/sim-views.png`` replaces the README's figure, a tracked file; never the default.)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from foundation.config import default_sim_rig  # noqa: E402
from sim.annulus import AnnulusAcoustics  # noqa: E402
from sim.flame import FlameAcoustics  # noqa: E402
from sim.flame_camera import FlameFrames, PlateFrames, PlateState  # noqa: E402

SHAPE = (400, 640)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("sim-views.png"))
    parser.add_argument("--angles", type=float, nargs="+", default=[-60.0, 0.0, 60.0])
    args = parser.parse_args(argv)

    rig = default_sim_rig()
    acoustics = AnnulusAcoustics.from_rig(rig)
    for channel, phase in ((1, 0.0), (2, 90.0), (3, 180.0), (4, 270.0)):
        acoustics.set_drive(channel, 1.0, phase, 955.0, True)
    angle = {"deg": 0.0}
    flame = FlameFrames(rig, FlameAcoustics(acoustics), lambda: True, lambda: angle["deg"], seed=1)
    plate = PlateFrames(rig, seed=1)
    n = len(args.angles)
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 5.6), constrained_layout=True)
    axes = np.asarray(axes).reshape(2, n)
    for j, theta in enumerate(args.angles):
        angle["deg"] = theta
        plate_image = plate(np.zeros(1), SHAPE, theta, PlateState())[0]
        flame_image = flame(np.array([0.1]), SHAPE)[0]
        for row, (image, title) in enumerate(((plate_image, "calibration plate, 550 nm"),
                                              (flame_image, "forced V-flame, OH* 310 nm"))):  # fmt: skip
            ax = axes[row, j]
            ax.imshow(
                image, cmap="gray" if row == 0 else "inferno", vmin=0, vmax=float(np.percentile(image, 99.9))
            )
            ax.set_title(f"theta = {theta:+.0f} deg: {title}", fontsize=9)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle("Simulated camera through the quartz enclosure (640 x 400 px, 12-bit)", fontsize=11)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=80)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
