"""The task file of a two-orientation calibration: which images show which plate orientation in which view.

```toml
plate = "design-dual-plane"
main_origin_mm = [0.0, 25.0, 0.0]   # the main orientation's design placement (defines the global frame)
traverse_mm = [-10.0, 0.0, 10.0]    # plate offsets along its normal, one per image of every list
model = "rational"                  # camera model of every view: "rational" (default) or "polynomial"

[[view]]
view_angle_deg = 20.0
role = "link"                       # sees both orientations
turned_yaw_deg = 40.0               # the nominal turn of the turned plate
main = ["v+20_main_0.npy", "v+20_main_1.npy", "v+20_main_2.npy"]
turned = ["v+20_turned_0.npy", "v+20_turned_1.npy", "v+20_turned_2.npy"]

[[view]]
view_angle_deg = 70.0
role = "wide"                       # calibrated on the turned plate; main images optional
turned_yaw_deg = 40.0
turned = ["..."]
main = ["..."]

[[view]]
view_angle_deg = 30.0
role = "main"                       # the main orientation only
main = ["..."]
```

Image paths are relative to the task file. A wide view takes the pose found by the link view with the
same ``turned_yaw_deg``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from foundation.config.loader import parse_toml, read_text, validate
from foundation.errors import ConfigError


class ViewEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")
    view_angle_deg: float = Field(ge=-90.0, le=90.0)
    role: Literal["main", "link", "wide"]
    turned_yaw_deg: float | None = Field(default=None, ge=-90.0, le=90.0)
    main: list[str] = []
    turned: list[str] = []


class TwoOrientationTask(BaseModel):
    model_config = ConfigDict(extra="forbid")
    plate: str = "design-dual-plane"
    main_origin_mm: tuple[float, float, float] = (0.0, 25.0, 0.0)
    traverse_mm: list[float] = [0.0]
    model: Literal["rational", "polynomial"] = "rational"
    view: list[ViewEntry]
    simulation: dict | None = None  # written by `ctc calib simulate two-orientation`: the truth


def load_task(path: str | Path) -> TwoOrientationTask:
    """Read and check a two-orientation task file."""
    path = Path(path)
    task = validate(TwoOrientationTask, parse_toml(read_text(path, "task file"), str(path)), str(path))
    n = len(task.traverse_mm)
    for k, v in enumerate(task.view):
        where = f"{path}: view[{k}] (theta = {v.view_angle_deg:+g})"
        for name in ("main", "turned"):
            images = getattr(v, name)
            if images and len(images) != n:
                raise ConfigError(f"{where}: {name} has {len(images)} images, traverse_mm has {n} positions")
        if v.role in ("link", "wide") and (v.turned_yaw_deg is None or not v.turned):
            raise ConfigError(f"{where}: role {v.role!r} needs turned_yaw_deg and turned images")
        if v.role in ("link", "main") and not v.main:
            raise ConfigError(f"{where}: role {v.role!r} needs main images")
    links = {v.turned_yaw_deg for v in task.view if v.role == "link"}
    for v in task.view:
        if v.role == "wide" and v.turned_yaw_deg not in links:
            raise ConfigError(
                f"{path}: wide view theta = {v.view_angle_deg:+g} has turned_yaw_deg = {v.turned_yaw_deg}, but no "
                f"link view sees that orientation (link orientations: {sorted(links)})"
            )
    return task
