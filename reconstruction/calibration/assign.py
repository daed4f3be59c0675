"""Give each detected dot its plate identity (plane, row, column), hence its world position.

The thesis's procedure needs the origin dot and a neighbouring dot in each direction; so does ours,
except that both may be found automatically:

- the origin is the operator's ``origin_px`` (snapped to the nearest dot) or, on a plate with an origin
  marker, the dot whose integrated intensity is largest relative to its neighbours';
- the +x and +y neighbours are the operator's points or the pair of steps (+x near image right, +y near
  image up: a camera upright in the rig) that explains most dots of the 5 x 5 front lattice around the
  origin.

From these three dots the front plane is grown outwards: a homography from lattice to image, corrected
locally by the residual of the nearest assigned dot, predicts the next ring of nodes (up to two nodes
beyond the assigned set, so a missing dot or row does not stop it), each prediction claims the nearest
dot within 30 % of the local dot spacing, and the homography is refitted. The back plane's dots appear
shifted against the front lattice by parallax (``plane_gap * tan(angle)`` along the plate x axis for a
camera turned about the plate's vertical). The shift modulo one pitch is measured from the unassigned
dots; the whole-pitch part is the smallest one, or the one nearest ``gap * tan(view_angle_deg)`` when a
view angle is given (needed beyond ``tan(angle) = pitch / (2 gap)``, 68 degrees for the design plate).
The back plane is then grown the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from analysis.dots import DetectedDots
from reconstruction.calibration.plate import BACK, FRONT, DualPlanePlate
from reconstruction.cameras.errors import CalibrationError

MATCH_FRACTION = 0.3  # a prediction claims a dot within this fraction of the local dot spacing
SEED_MATCH_FRACTION = 0.15  # tighter, when testing neighbour hypotheses with an affine lattice
CONE_DEG = 40.0  # the +x / +y neighbour lies within this angle of image right / image up
REACH = 2  # nodes up to this many lattice steps beyond the assigned set are predicted
HYPOTHESES_TRIED = 3  # neighbour choices tried in rank order until one leaves a back plane
MIN_BACK_DOTS = 4
MARKER_ASPECT_TOLERANCE = 0.15  # the marker's minor/major axis ratio matches its neighbours' this closely


@dataclass(frozen=True)
class Assignment:
    """Which detected dot is which plate dot: ``detected_index[k]`` is dot ``(plane, row, col)[k]``."""

    detected_index: np.ndarray
    plane: np.ndarray
    row: np.ndarray
    col: np.ndarray
    parallax_pitch: float  # measured back-plane shift along plate x, in pitches

    def __len__(self) -> int:
        return int(self.detected_index.shape[0])


def _homography(lattice: np.ndarray, image: np.ndarray) -> np.ndarray:
    """Lattice (x, y) -> image (u, v) map as a 3x3 matrix (affine below four points)."""
    if lattice.shape[0] >= 4:
        h, _ = cv2.findHomography(lattice.astype(np.float64), image.astype(np.float64), 0)
        if h is not None:
            return h
    if lattice.shape[0] >= 3:
        a = np.hstack([lattice, np.ones((lattice.shape[0], 1))])
        m = np.linalg.lstsq(a, image, rcond=None)[0].T
        return np.vstack([m, [0.0, 0.0, 1.0]])
    raise ValueError("a lattice map needs at least three dots")


def _apply(h: np.ndarray, xy: np.ndarray) -> np.ndarray:
    p = np.hstack([xy, np.ones((xy.shape[0], 1))]) @ h.T
    return p[:, :2] / p[:, 2:3]


class _PlaneGrower:
    """Grows one plane's assignment from seeds; ``shift`` is the plane's lattice offset (x, y)."""

    def __init__(
        self, shape: tuple[int, int], shift: tuple[float, float], centres: np.ndarray, free: np.ndarray
    ):
        self.shape = shape
        self.shift = np.asarray(shift, dtype=np.float64)
        self.centres = centres
        self.free = free  # shared boolean mask of detected dots not yet assigned to any plane
        self.nodes: dict[tuple[int, int], int] = {}

    def lattice_xy(self, rc: np.ndarray) -> np.ndarray:
        return rc[:, ::-1].astype(np.float64) + self.shift

    def claim(self, rc: np.ndarray, predicted: np.ndarray, tolerance: np.ndarray) -> int:
        """Assign to nodes ``rc`` (M, 2) the nearest free dot within ``tolerance`` of ``predicted``."""
        free_idx = np.flatnonzero(self.free)
        if free_idx.size == 0 or rc.shape[0] == 0:
            return 0
        dist, nearest = cKDTree(self.centres[free_idx]).query(predicted)
        best: dict[int, tuple[float, tuple[int, int]]] = {}
        for k in np.flatnonzero(dist < tolerance):
            dot = int(free_idx[nearest[k]])
            if dot not in best or dist[k] < best[dot][0]:
                best[dot] = (float(dist[k]), (int(rc[k, 0]), int(rc[k, 1])))
        for dot, (_, node) in best.items():
            self.nodes[node] = dot
            self.free[dot] = False
        return len(best)

    def grow(self, homography: np.ndarray) -> np.ndarray:
        """Grow until nothing new is claimed; returns the last homography."""
        rows, cols = self.shape
        while True:
            rc = np.array(list(self.nodes), dtype=np.int64)
            xy, uv = self.lattice_xy(rc), self.centres[[self.nodes[tuple(n)] for n in rc.tolist()]]
            if rc.shape[0] >= 3:
                homography = _homography(xy, uv)
            residual = uv - _apply(homography, xy)
            occupied = np.zeros((rows + 2 * REACH, cols + 2 * REACH), dtype=bool)
            occupied[rc[:, 0] + REACH, rc[:, 1] + REACH] = True
            near = cv2.dilate(occupied.astype(np.uint8), np.ones((2 * REACH + 1,) * 2, np.uint8)).astype(bool)
            near = near[REACH:-REACH, REACH:-REACH] & ~occupied[REACH:-REACH, REACH:-REACH]
            cand = np.argwhere(near)
            if cand.shape[0] == 0:
                return homography
            cxy = self.lattice_xy(cand)
            _, nearest_assigned = cKDTree(rc).query(cand)
            predicted = _apply(homography, cxy) + residual[nearest_assigned]
            step_x = np.linalg.norm(_apply(homography, cxy + [1.0, 0.0]) - _apply(homography, cxy), axis=1)
            step_y = np.linalg.norm(_apply(homography, cxy + [0.0, 1.0]) - _apply(homography, cxy), axis=1)
            tolerance = MATCH_FRACTION * np.minimum(step_x, step_y)
            if self.claim(cand, predicted, tolerance) == 0:
                return homography


def _snap(centres: np.ndarray, point_px, what: str, view: str, limit_px: float) -> int:
    d = np.hypot(*(centres - np.asarray(point_px, dtype=np.float64)).T)
    k = int(np.argmin(d))
    if d[k] > limit_px:
        raise CalibrationError(
            f"view {view!r}: no detected dot within {limit_px:.1f} px of the given {what} {tuple(point_px)} "
            f"(nearest is {d[k]:.1f} px away)"
        )
    return k


def _aspect(covariance: np.ndarray) -> np.ndarray:
    """Minor / major axis ratio of each dot from its second moments (N, 2, 2)."""
    eig = np.linalg.eigvalsh(covariance)
    return np.sqrt(np.clip(eig[:, 0], 0, None) / np.maximum(eig[:, 1], 1e-12))


def find_origin_marker(dots: DetectedDots, plate: DualPlanePlate, view: str) -> int:
    """Index of the origin marker: the one dot whose integrated intensity exceeds its 8 nearest
    neighbours' by a good part of (marker / dot diameter)^2 and whose shape matches theirs (two dots
    blurred into one also look heavy, but usually not like a scaled copy of their neighbours). Several
    such dots make the marker ambiguous: refused rather than guessed."""
    if plate.origin_marker_diameter_mm is None:
        raise CalibrationError(
            f"view {view!r}: plate {plate.name!r} has no origin marker; give origin_px (the origin dot in "
            f"the image) as the thesis's operator did"
        )
    k = min(9, len(dots))
    _, near = cKDTree(dots.centres_px).query(dots.centres_px, k=k)
    ratio = dots.mass / np.median(dots.mass[near[:, 1:]], axis=1)
    aspect = _aspect(dots.covariance_px2)
    shape_match = np.abs(aspect - np.median(aspect[near[:, 1:]], axis=1)) < MARKER_ASPECT_TOLERANCE
    expected = (plate.origin_marker_diameter_mm / plate.dot_diameter_mm) ** 2
    heavy = ratio > 1.0 + 0.4 * (expected - 1.0)
    candidates = np.flatnonzero(heavy & shape_match)
    if candidates.size == 0:
        best = int(np.argmax(np.where(shape_match, ratio, 0.0)))
        raise CalibrationError(
            f"view {view!r}: origin marker not found (the heaviest well-shaped dot is {ratio[best]:.2f} "
            f"times its neighbours, the marker should be about {expected:.2f}); give origin_px, or check "
            f"that it is in view"
        )
    if candidates.size > 1:
        where = ", ".join(f"({u:.0f}, {v:.0f})" for u, v in dots.centres_px[candidates[:5]])
        raise CalibrationError(
            f"view {view!r}: origin marker ambiguous: {candidates.size} dots look like it, at {where} px "
            f"(blurred dots merged into one?); give origin_px"
        )
    return int(candidates[0])


def _neighbour_hypotheses(centres: np.ndarray, origin: int, cos_expected: float | None) -> list[list]:
    """Ranked (+x, +y) neighbour choices around the origin, each as the 5 x 5 front nodes it explains.

    Each entry is a list of ``(row offset, col offset, dot)``. Ranking: upright (the x step no longer
    than the y step), then steps foreshortened as expected for the view angle (when known), then the
    number of nodes explained, then shorter steps.
    """
    k = min(40, centres.shape[0])
    dist, near = cKDTree(centres).query(centres[origin], k=k)
    o = centres[origin]
    tree = cKDTree(centres)
    x_cand, y_cand = [], []
    for d, j in zip(dist[1:], near[1:], strict=True):
        du, dv = centres[j] - o
        if np.degrees(np.arccos(np.clip(du / d, -1, 1))) < CONE_DEG:
            x_cand.append(int(j))
        if np.degrees(np.arccos(np.clip(-dv / d, -1, 1))) < CONE_DEG:
            y_cand.append(int(j))
    ranked = []
    for xj in x_cand[:5]:
        for yj in y_cand[:5]:
            ex, ey = centres[xj] - o, centres[yj] - o
            if abs(ex[0] * ey[1] - ex[1] * ey[0]) < 1e-6:
                continue
            ii, jj = np.meshgrid(np.arange(-2, 3), np.arange(-2, 3), indexing="ij")
            pred = o + ii.ravel()[:, None] * ex + jj.ravel()[:, None] * ey
            dd, hit = tree.query(pred)
            tol = SEED_MATCH_FRACTION * min(np.linalg.norm(ex), np.linalg.norm(ey))
            matched = [
                (int(j), int(i), int(h))
                for i, j, d, h in zip(ii.ravel(), jj.ravel(), dd, hit, strict=True)
                if d < tol
            ]
            # turned about the vertical only, the plate's x step is foreshortened, its y step is not
            lx, ly = np.linalg.norm(ex), np.linalg.norm(ey)
            upright = lx <= 1.05 * ly
            expected = cos_expected is None or abs(lx / ly - cos_expected) < 0.2 * cos_expected + 0.05
            ranked.append(((upright, expected, len(matched), -(lx + ly)), matched))
    if not ranked:
        raise CalibrationError("no +x / +y neighbour dots found next to the origin dot")
    ranked.sort(key=lambda item: item[0], reverse=True)
    return [m for _, m in ranked]


def assign_dots(
    dots: DetectedDots,
    plate: DualPlanePlate,
    *,
    origin_px: tuple[float, float] | None = None,
    x_neighbour_px: tuple[float, float] | None = None,
    y_neighbour_px: tuple[float, float] | None = None,
    view_angle_deg: float | None = None,
    view: str = "image",
) -> Assignment:
    """Identify the detected dots on ``plate`` (see the module docstring for the method).

    ``origin_px``, ``x_neighbour_px``, ``y_neighbour_px``: the operator's image positions of the origin
    dot and its +x (next column) and +y (next row up) front-plane neighbours; each is optional.
    ``view_angle_deg``: the camera's angle about the plate's vertical from the plate normal, positive on
    the plate's +x side (the rig's view angle minus the plate's yaw), to resolve wide-view parallax.
    """
    centres = dots.centres_px
    if len(dots) < 4:
        raise CalibrationError(f"view {view!r}: only {len(dots)} dots detected; the plate is not in view")
    spacing = float(np.median(cKDTree(centres).query(centres, k=2)[0][:, 1]))
    if origin_px is not None:
        origin = _snap(centres, origin_px, "origin_px", view, 1.0 * spacing)
    else:
        origin = find_origin_marker(dots, plate, view)
    if x_neighbour_px is not None and y_neighbour_px is not None:
        x_dot = _snap(centres, x_neighbour_px, "x_neighbour_px", view, 1.0 * spacing)
        y_dot = _snap(centres, y_neighbour_px, "y_neighbour_px", view, 1.0 * spacing)
        hypotheses = [[(0, 0, origin), (0, 1, x_dot), (1, 0, y_dot)]]
    else:
        cos_expected = None if view_angle_deg is None else abs(np.cos(np.radians(view_angle_deg)))
        try:
            hypotheses = _neighbour_hypotheses(centres, origin, cos_expected)[:HYPOTHESES_TRIED]
        except CalibrationError as exc:
            raise CalibrationError(f"view {view!r}: {exc}; give x_neighbour_px and y_neighbour_px") from None
    best = None
    for seeds in hypotheses:
        if len({d for _, _, d in seeds} | {origin}) < 3:
            continue
        result = _grow_both(plate, centres, origin, seeds, view_angle_deg, view)
        n_back = int(np.count_nonzero(result.plane == BACK))
        if best is None or len(result) > len(best):
            best = result
        # a neighbour choice that swallows the back plane into the front lattice leaves no back dots
        if n_back >= MIN_BACK_DOTS or min(plate.back_shape) == 0:
            return result
    if best is None:
        raise CalibrationError(f"view {view!r}: the origin and its neighbours are not three distinct dots")
    return best


def _grow_both(
    plate: DualPlanePlate,
    centres: np.ndarray,
    origin: int,
    seeds: list[tuple[int, int, int]],
    view_angle_deg: float | None,
    view: str,
) -> Assignment:
    """Grow the front plane from ``seeds`` (row offset, col offset, dot), then the back plane."""
    r0, c0 = plate.origin_row_col
    free = np.ones(centres.shape[0], dtype=bool)
    front = _PlaneGrower(plate.front_shape, (0.0, 0.0), centres, free)
    for dr, dc, d in [(0, 0, origin), *seeds]:
        r, c = r0 + dr, c0 + dc
        if 0 <= r < plate.front_shape[0] and 0 <= c < plate.front_shape[1] and free[d]:
            front.nodes[(r, c)] = d
            free[d] = False
    if len(front.nodes) < 3:
        raise CalibrationError(
            f"view {view!r}: the origin and its neighbours give {len(front.nodes)} front-plane dots, 3 are "
            f"needed to start the lattice (is origin_dot = {plate.origin_row_col} right for this plate?)"
        )
    h_front = front.grow(
        _homography(front.lattice_xy(np.array(list(front.nodes))), centres[list(front.nodes.values())])
    )
    parallax = 0.0
    back_nodes: dict[tuple[int, int], int] = {}
    if min(plate.back_shape) > 0 and np.any(free):
        back_nodes, parallax = _grow_back(plate, h_front, centres, free, view_angle_deg)
    items = [(FRONT, r, c, d) for (r, c), d in front.nodes.items()] + [
        (BACK, r, c, d) for (r, c), d in back_nodes.items()
    ]
    arr = np.array(items, dtype=np.int64).reshape(-1, 4)
    return Assignment(
        detected_index=arr[:, 3], plane=arr[:, 0], row=arr[:, 1], col=arr[:, 2], parallax_pitch=parallax
    )


def _whole_pitches(
    plate: DualPlanePlate, h_front: np.ndarray, fraction: float, view_angle_deg: float | None
) -> int:
    """Whole pitches to add to the measured fractional parallax ``fraction``.

    The parallax is ``gap * tan(angle) / pitch``. With a view angle given, the nearest candidate to it
    wins. Otherwise the angle is estimated from the front lattice: its size from the foreshortening of
    the x step against the y step (cos(angle)), its sign from the perspective (the plate's near side,
    +x for a camera on the +x side, has the longer steps).
    """
    if view_angle_deg is not None:
        expected = plate.plane_gap_mm * np.tan(np.radians(view_angle_deg)) / plate.pitch_mm
    else:
        r0, c0 = plate.origin_row_col
        half = max(1, (plate.front_shape[1] - 1) // 4)

        def step_x(col: float) -> float:
            a, b = _apply(h_front, np.array([[col, r0], [col + 1.0, r0]], dtype=np.float64))
            return float(np.linalg.norm(b - a))

        step_y = np.linalg.norm(np.diff(_apply(h_front, np.array([[c0, r0], [c0, r0 + 1.0]])), axis=0))
        cos_angle = min(1.0, step_x(c0) / float(step_y))
        sign = np.sign(step_x(c0 + half) - step_x(c0 - half - 1))
        expected = sign * plate.plane_gap_mm * np.tan(np.arccos(cos_angle)) / plate.pitch_mm
    return int(np.round(expected - fraction))


def _grow_back(
    plate: DualPlanePlate,
    h_front: np.ndarray,
    centres: np.ndarray,
    free: np.ndarray,
    view_angle_deg: float | None,
) -> tuple[dict[tuple[int, int], int], float]:
    """Assign the back plane; returns its nodes and the measured parallax (pitches along plate x)."""
    r0, c0 = plate.origin_row_col
    ox, oy = plate.back_offset_pitch
    h_inv = np.linalg.inv(h_front)
    candidates = np.flatnonzero(free)
    xy = _apply(h_inv, centres[candidates])  # front-lattice coordinates of the unassigned dots
    fx, fy = xy[:, 0] - ox, xy[:, 1] - oy  # would be integers without parallax
    # dots near the front plane's centre first: the homography is best there
    close = np.argsort(np.hypot(xy[:, 0] - c0, xy[:, 1] - r0))[: max(8, candidates.size // 4)]
    angle_x = 2 * np.pi * fx[close]
    shift_x = float(np.angle(np.mean(np.exp(1j * angle_x))) / (2 * np.pi))  # in (-0.5, 0.5]
    shift_y = float(np.angle(np.mean(np.exp(2j * np.pi * fy[close]))) / (2 * np.pi))
    shift_x += _whole_pitches(plate, h_front, shift_x, view_angle_deg)
    # the back grower's lattice coordinates are front-plane (col, row) coordinates: the same homography
    # predicts both planes until the back plane has its own
    grower = _PlaneGrower(plate.back_shape, (ox + shift_x, oy + shift_y), centres, free)
    # seed: every back node whose parallax-corrected prediction has a dot close by
    rr, cc = np.meshgrid(np.arange(plate.back_shape[0]), np.arange(plate.back_shape[1]), indexing="ij")
    rc = np.stack([rr.ravel(), cc.ravel()], axis=1)
    bxy = grower.lattice_xy(rc)
    predicted = _apply(h_front, bxy)
    step = np.minimum(
        np.linalg.norm(_apply(h_front, bxy + [1.0, 0.0]) - predicted, axis=1),
        np.linalg.norm(_apply(h_front, bxy + [0.0, 1.0]) - predicted, axis=1),
    )
    central = np.hypot(bxy[:, 0] - c0, bxy[:, 1] - r0) <= 2.5
    grower.claim(rc[central], predicted[central], 0.5 * MATCH_FRACTION * step[central])
    if len(grower.nodes) < 3:
        return {}, shift_x
    grower.grow(h_front)
    return grower.nodes, shift_x
