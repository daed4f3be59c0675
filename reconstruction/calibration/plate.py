"""The calibration plate: its dot lattice (plate frame) and its placement in the global frame.

A dual-plane plate carries a square lattice of dots on its front plane and a second lattice on a back
plane ``plane_gap_mm`` behind it, offset by half a pitch in both directions (docs/conventions.md: 11 x 11 dots in
front, 10 x 10 behind, 10 mm pitch, planes 2 mm apart). Plate frame: ``x`` along the dot rows, ``y`` up
the dot columns, ``z`` the plate normal pointing out of the front face; the origin is the centre of the
origin dot (default the central front dot), the front plane is ``z = 0`` and the back plane
``z = -plane_gap_mm``. Row 0 is the bottom row, column 0 the ``-x`` column.

:class:`PlatePlacement` puts the plate in the global frame (docs/conventions.md: Y up the burner axis, origin at
the bluff-body centre on the dump plane). The default stands the plate vertical with its front face
towards the camera at theta = 0: plate x = global X, y = Y, z = Z, so the planes are Z = 0 and
Z = -2 mm. ``yaw_deg`` turns it about the vertical so that it faces a camera at that view angle.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from reconstruction.cameras.errors import CalibrationError

FRONT, BACK = 0, 1
PLANE_NAMES = ("front", "back")


@dataclass(frozen=True)
class PlatePlacement:
    """Where the plate origin sits (global mm) and how far it is turned about +Y (degrees)."""

    origin_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0

    @property
    def rotation(self) -> np.ndarray:
        """3x3 matrix taking plate-frame vectors to global ones (a turn by ``yaw_deg`` about +Y)."""
        t = np.radians(self.yaw_deg)
        c, s = np.cos(t), np.sin(t)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    @property
    def normal(self) -> np.ndarray:
        """Global direction of the front-face normal."""
        return self.rotation[:, 2]

    def to_global(self, local_mm: np.ndarray) -> np.ndarray:
        """Global coordinates (N, 3) of plate-frame points (N, 3), mm."""
        return np.asarray(local_mm, dtype=np.float64) @ self.rotation.T + np.asarray(self.origin_mm)

    def shifted(self, offset_mm: tuple[float, float, float]) -> PlatePlacement:
        """The same plate moved by ``offset_mm`` (global), e.g. one step of a traverse."""
        return PlatePlacement(
            tuple(float(a + b) for a, b in zip(self.origin_mm, offset_mm, strict=True)), self.yaw_deg
        )


@dataclass(frozen=True)
class PlateDots:
    """A table of plate dots: lattice identity, plate-frame and global positions, diameter."""

    plane: np.ndarray  # (N,) FRONT or BACK
    row: np.ndarray  # (N,) lattice row on its plane, 0 = bottom
    col: np.ndarray  # (N,) lattice column on its plane, 0 = -x side
    local_mm: np.ndarray  # (N, 3) plate frame
    world_mm: np.ndarray  # (N, 3) global frame
    diameter_mm: np.ndarray  # (N,)

    def __len__(self) -> int:
        return int(self.plane.shape[0])

    def select(self, index: np.ndarray) -> PlateDots:
        """The rows picked by a boolean mask or an integer index array."""
        return PlateDots(*(np.asarray(getattr(self, f))[index] for f in self.__dataclass_fields__))

    def keys(self) -> list[tuple[int, int, int]]:
        """``(plane, row, col)`` of every dot: its identity across images."""
        return list(zip(self.plane.tolist(), self.row.tolist(), self.col.tolist(), strict=True))


@dataclass(frozen=True)
class DualPlanePlate:
    """Geometry of a dual-plane dot calibration plate (defaults: the campaign plate of docs/conventions.md).

    ``origin_marker_diameter_mm`` is the diameter of a larger dot marking the origin (``None``: the plate
    has no marker and the operator gives the origin dot in the image, as in the thesis). The dot and
    marker diameters are ours (the thesis does not give them); set them for the real plate.
    """

    front_shape: tuple[int, int] = (11, 11)  # (rows, cols)
    back_shape: tuple[int, int] = (10, 10)
    pitch_mm: float = 10.0
    plane_gap_mm: float = 2.0
    back_offset_pitch: tuple[float, float] = (0.5, 0.5)  # (x, y) of back dot (0, 0) from front dot (0, 0)
    dot_diameter_mm: float = 2.5
    origin_marker_diameter_mm: float | None = 4.0
    origin_dot: tuple[int, int] | None = None  # (row, col) of the front origin dot; None: the centre
    dots_bright: bool = True  # white dots on a dark plate
    name: str = field(default="design-dual-plane")

    def __post_init__(self) -> None:
        for fname in ("front_shape", "back_shape"):
            shape = tuple(int(n) for n in getattr(self, fname))
            if len(shape) != 2 or min(shape) < 0 or (fname == "front_shape" and min(shape) < 2):
                raise CalibrationError(f"plate {self.name!r}: {fname} = {shape} must be (rows, cols) >= 2")
            object.__setattr__(self, fname, shape)
        for fname in ("pitch_mm", "dot_diameter_mm", "plane_gap_mm"):
            if not getattr(self, fname) > 0:
                raise CalibrationError(f"plate {self.name!r}: {fname} = {getattr(self, fname)} must be > 0")
        if self.dot_diameter_mm >= 0.8 * self.pitch_mm:
            raise CalibrationError(
                f"plate {self.name!r}: dot_diameter_mm = {self.dot_diameter_mm} must be below 0.8 pitch "
                f"({0.8 * self.pitch_mm:g} mm)"
            )
        marker = self.origin_marker_diameter_mm
        if marker is not None and not self.dot_diameter_mm < marker < 0.8 * self.pitch_mm:
            raise CalibrationError(
                f"plate {self.name!r}: origin_marker_diameter_mm = {marker} must lie between the dot "
                f"diameter ({self.dot_diameter_mm:g} mm) and 0.8 pitch ({0.8 * self.pitch_mm:g} mm)"
            )
        r, c = self.origin_row_col
        if not (0 <= r < self.front_shape[0] and 0 <= c < self.front_shape[1]):
            raise CalibrationError(
                f"plate {self.name!r}: origin_dot = {(r, c)} is outside {self.front_shape}"
            )
        object.__setattr__(self, "back_offset_pitch", tuple(float(v) for v in self.back_offset_pitch))

    @property
    def origin_row_col(self) -> tuple[int, int]:
        if self.origin_dot is not None:
            return (int(self.origin_dot[0]), int(self.origin_dot[1]))
        return (self.front_shape[0] // 2, self.front_shape[1] // 2)

    @property
    def shapes(self) -> tuple[tuple[int, int], tuple[int, int]]:
        return (self.front_shape, self.back_shape)

    def lattice_local_mm(self, plane: np.ndarray, row: np.ndarray, col: np.ndarray) -> np.ndarray:
        """Plate-frame positions (N, 3) of lattice nodes (any real row/col, for predictions too)."""
        plane = np.asarray(plane)
        r0, c0 = self.origin_row_col
        back = plane == BACK
        x = np.asarray(col, dtype=np.float64) - c0 + np.where(back, self.back_offset_pitch[0], 0.0)
        y = np.asarray(row, dtype=np.float64) - r0 + np.where(back, self.back_offset_pitch[1], 0.0)
        z = np.where(back, -self.plane_gap_mm, 0.0)
        return np.stack([x * self.pitch_mm, y * self.pitch_mm, z], axis=-1)

    def dots(self, placement: PlatePlacement | None = None) -> PlateDots:
        """Every dot of the plate, placed in the global frame."""
        placement = placement or PlatePlacement()
        planes, rows, cols = [], [], []
        for plane, (n_rows, n_cols) in enumerate(self.shapes):
            rr, cc = np.meshgrid(np.arange(n_rows), np.arange(n_cols), indexing="ij")
            planes.append(np.full(rr.size, plane))
            rows.append(rr.ravel())
            cols.append(cc.ravel())
        plane, row, col = (np.concatenate(a) for a in (planes, rows, cols))
        local = self.lattice_local_mm(plane, row, col)
        diameter = np.full(plane.size, self.dot_diameter_mm)
        if self.origin_marker_diameter_mm is not None:
            r0, c0 = self.origin_row_col
            diameter[(plane == FRONT) & (row == r0) & (col == c0)] = self.origin_marker_diameter_mm
        return PlateDots(plane, row, col, local, placement.to_global(local), diameter)

    def to_dict(self) -> dict:
        data = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in data.items()}

    @classmethod
    def from_dict(cls, data: dict) -> DualPlanePlate:
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise CalibrationError(
                f"plate spec: unknown field(s) {sorted(unknown)}; allowed: {sorted(cls.__dataclass_fields__)}"
            )
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})


# Plates by name. "design-dual-plane" is the campaign plate of docs/conventions.md; "phantom-fine" is ours, sized for the
# thesis phantom set-up (a 33 mm field of view at ~12 px/mm, where the campaign plate shows only ~3x3 dots).
PLATES: dict[str, DualPlanePlate] = {
    "design-dual-plane": DualPlanePlate(),
    "phantom-fine": DualPlanePlate(
        front_shape=(17, 17),
        back_shape=(16, 16),
        pitch_mm=2.0,
        plane_gap_mm=2.0,
        dot_diameter_mm=0.6,
        origin_marker_diameter_mm=0.9,
        name="phantom-fine",
    ),
}


def plate_by_name(name: str) -> DualPlanePlate:
    """A predefined plate (see :data:`PLATES`); a clear error for an unknown name."""
    try:
        return PLATES[name]
    except KeyError:
        raise CalibrationError(f"unknown plate spec {name!r}; known plates: {sorted(PLATES)}") from None
