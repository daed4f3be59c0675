"""Volume self-calibration of the views from the flame images themselves.

Tomographic PIV corrects its mapping functions from particle disparities (Wieneke 2008); a flame has
no particles, so we register images instead. Each round:

1. **Judge**: for every view ``k`` a reconstruction that was not pulled towards view ``k``: one made
   without it (``leave_one_out``, SMART) or one order-independent reconstruction of all views (``joint``,
   SMART or SIRT). MART is refused as a judge: it makes the volume agree with the view it processed last.
2. **Warp**: the judge's reprojection into view ``k`` is registered to the recorded image by one global
   parametric fit (:mod:`.registration`: shift, affine or quadratic warp with gain and offset), or,
   with ``measurement="windows"``, window by window (:mod:`.disparity`).
3. **Judges' bias**: the same judges and registration are run on the reprojections of one all-view
   reconstruction, images consistent with the cameras by construction; the warp found there is the
   procedure's own bias for this geometry and flame (a limited-angle reconstruction reprojects slightly
   magnified or shrunk) and is subtracted.
4. **Correction**: views that stand out (above ``tolerance_px`` and ``worst_fraction`` of the worst view,
   per image axis) get the measured warp added to their correction, divided by a secant estimate of how
   strongly their measurement answers their own correction (:class:`_Gains`).
5. **Gauge**: the common world motion of the corrections (translation for shifts, a full affine motion
   of the world for affine corrections, which affine image corrections cannot observe either) is removed
   with robust weights per view (:mod:`.gauge`), or a reference view is held fixed.

Two stages for ``correction_order >= 1`` (:meth:`SelfCalibrationSettings.stages`): the full warp first,
judged jointly (a joint judge spreads a distorted view's error onto the others less than leave-one-out
judges do), one view per round; then the shifts, judged leave-one-out (a joint judge partly absorbs a
view's shift, a leave-one-out one sees all of it). A stage ends when every view is below its tolerance,
no view stands out, the mean disparity stops shrinking by ``min_improvement``; a round that made the mean
disparity grow is undone; ``max_rounds`` counts all rounds. The result holds the corrected cameras
(:class:`CorrectedCamera`, each with a record of its correction), the disparity maps before and after,
and the history.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from reconstruction.cameras.base import Camera
from reconstruction.errors import ReconstructionError
from reconstruction.grid import Grid
from reconstruction.projectors.matrix_free import Projector
from reconstruction.reconstruct import reconstruct
from reconstruction.self_calibration.correction import CorrectedCamera, ImageCorrection, correction_terms
from reconstruction.self_calibration.disparity import DisparityMap, DisparitySettings, measure_disparity
from reconstruction.self_calibration.gauge import common_motion, projection_jacobians
from reconstruction.self_calibration.registration import register_warp, warp_difference

log = logging.getLogger(__name__)

JUDGES = ("leave_one_out", "joint")
MEASUREMENTS = ("warp", "windows")
JUDGE_METHODS = ("smart", "sirt")
GAUGES = ("similarity", "reference")
MIN_WINDOWS_PER_TERM = 2
MAX_GAUGE_POINTS = 3000
SUPPORT_FRACTION = 0.2  # voxels above this fraction of the judge's maximum define the flame region
ROBUST_FLOOR = 1.5  # robust residual scale floor, in window standard errors
FLOOR_PERCENTILE = 25.0  # of the views' disparities: the judges' own floor
MAX_JUDGE_VOXEL_PX = (
    1.6  # 1.5 px measured good; 2.7 px judges moved good cameras by 0.1-0.3 px (docs/self-calibration.md)
)
WARP_SAMPLE_STEP_PX = 4  # lattice on which a fitted warp is sampled into a disparity map
WARP_SAMPLE_STD_PX = 0.1  # nominal standard error given to those samples (they are exact values of the warp)


@dataclass(frozen=True)
class SelfCalibrationSettings:
    """Options of :func:`self_calibrate` (defaults ours; see docs/self-calibration.md)."""

    correction_order: int = 1  # 0 shift, 1 affine (exact in the projector), 2 quadratic (refitted)
    # the shift stage (the last one; the only one for correction_order = 0)
    judge: str = "leave_one_out"
    method: str = "smart"
    iterations: int = 10
    tolerance_px: float = 0.15  # along v (the burner axis: little structure, the judges' floor is higher)
    tolerance_u_px: float = 0.15  # along u
    stop_when_ambiguous: bool = False  # end the stage when two views stand out together on one axis
    worst_fraction: float = 0.9
    # the warp stage (first, for correction_order >= 1)
    warp_judge: str = "joint"
    warp_iterations: int = 30
    warp_tolerance_px: float = 0.1
    warp_worst_fraction: float = 1.0  # one view per round: a joint judge spreads one view's error
    measurement: str = "warp"  # global parametric registration; "windows": windowed disparities
    bias_correction: bool = True  # subtract the judges' own warp on self-consistent synthetic images
    bias_iterations: int = 60  # of the all-view reconstruction whose reprojections are those images
    relaxation: float = 1.0
    max_rounds: int = 12
    min_improvement: float = 0.1
    significance: float = 0.0  # x the quartile of the views (0: off; the bias subtraction replaces it)
    gauge: str = "similarity"
    reference_view: int | None = None
    disparity: DisparitySettings = field(default_factory=DisparitySettings)

    def check(self, n_views: int) -> None:
        if self.measurement not in MEASUREMENTS:
            raise ReconstructionError(
                f"measurement = {self.measurement!r}: must be one of {', '.join(MEASUREMENTS)}"
            )
        for name in ("judge", "warp_judge"):
            if getattr(self, name) not in JUDGES:
                raise ReconstructionError(
                    f"{name} = {getattr(self, name)!r}: must be one of {', '.join(JUDGES)}"
                )
        if self.method not in JUDGE_METHODS:
            raise ReconstructionError(
                f"method = {self.method!r}: the judging reconstruction must be order-independent, one of "
                f"{', '.join(JUDGE_METHODS)} (MART hides the error of the view it processes last)"
            )
        if not 0 <= self.correction_order <= 2:
            raise ReconstructionError(f"correction_order = {self.correction_order}: must be 0, 1 or 2")
        if self.gauge not in GAUGES:
            raise ReconstructionError(f"gauge = {self.gauge!r}: must be one of {', '.join(GAUGES)}")
        if self.gauge == "reference" and not (
            self.reference_view is not None and 0 <= self.reference_view < n_views
        ):
            raise ReconstructionError(
                f"reference_view = {self.reference_view!r}: the reference gauge needs a view index in "
                f"0..{n_views - 1}"
            )
        if self.judge == "leave_one_out" and n_views < 3:
            raise ReconstructionError(f"{n_views} views: leave-one-out self-calibration needs at least 3")
        if not (isinstance(self.max_rounds, int) and self.max_rounds >= 0):
            raise ReconstructionError(f"max_rounds = {self.max_rounds!r}: must be an integer >= 0")
        for name in ("tolerance_px", "tolerance_u_px", "warp_tolerance_px"):
            if not getattr(self, name) >= 0:
                raise ReconstructionError(f"{name} = {getattr(self, name)!r}: must be >= 0")

    @property
    def tolerances_uv_px(self) -> np.ndarray:
        return np.array([self.tolerance_u_px, self.tolerance_px])

    def stages(self) -> list[SelfCalibrationSettings]:
        """The settings of each stage.

        ``correction_order`` 0: one stage of shifts, judged by ``judge`` (leave-one-out: it sees a view's
        whole shift, which a joint judge partly absorbs). ``correction_order`` >= 1: (1) shifts, judged
        leave-one-out, for as long as a single view stands out (a shifted view is found and corrected
        exactly; when two stand out together, as a distorted view and its neighbour do, the judges cannot
        tell them apart); (2) the full correction judged by ``warp_judge`` (a joint reconstruction: it
        spreads a distorted view's error onto the others less), one view per round; (3) shifts again.
        """
        shifts = replace(self, correction_order=0)
        if self.correction_order == 0:
            return [shifts]
        warps = replace(
            self,
            judge=self.warp_judge,
            iterations=self.warp_iterations,
            tolerance_px=self.warp_tolerance_px,
            tolerance_u_px=self.warp_tolerance_px,
            worst_fraction=self.warp_worst_fraction,
        )
        return [replace(shifts, stop_when_ambiguous=True), warps, shifts]

    def to_dict(self) -> dict:
        data = {k: v for k, v in self.__dict__.items() if k != "disparity"}
        data["disparity"] = self.disparity.to_dict()
        return data


@dataclass
class SelfCalibrationResult:
    """What :func:`self_calibrate` found.

    ``cameras``: the corrected cameras (``CorrectedCamera``, base = the input camera, ``record`` = this
    view's history); ``before`` / ``after``: the disparity maps of the first and the last accepted
    round; ``history``: per round, the disparity RMS (px) of every view; ``rounds``: corrections
    applied; ``stop_reason``.
    """

    cameras: list[CorrectedCamera]
    before: list[DisparityMap]
    after: list[DisparityMap]
    history: list[list[float]]
    rounds: int
    stop_reason: str
    settings: SelfCalibrationSettings
    gauge_params: list[list[float]] = field(default_factory=list)
    round_orders: list[int] = field(default_factory=list)

    def summary(self) -> dict:
        views = []
        for k, cam in enumerate(self.cameras):
            views.append({"view": k, **cam.record})
        return {
            "rounds": self.rounds,
            "stop_reason": self.stop_reason,
            "disparity_history_px": self.history,
            "history_orders": self.round_orders,
            "views": views,
            "settings": self.settings.to_dict(),
        }


def judge_reprojections(images, cameras, grid, s: SelfCalibrationSettings, joint_volume=None):
    """(reprojection of a judge into every view, a volume for the flame region).

    ``joint_volume``: the joint judge's reconstruction if already made (``s.method``, ``s.iterations``
    iterations of all views), e.g. an intermediate state of the bias reconstruction (:class:`_AllViews`).
    """
    options = dict(method=s.method, iterations=s.iterations, relaxation=s.relaxation, progress=False)
    n = len(cameras)
    if s.judge == "joint":
        volume = reconstruct(images, cameras, grid, **options) if joint_volume is None else joint_volume
        return Projector(cameras, grid).forward(volume), volume
    reprojections = []
    support = grid.zeros()
    for k in range(n):
        others = [j for j in range(n) if j != k]
        volume = reconstruct([images[j] for j in others], [cameras[j] for j in others], grid, **options)
        reprojections.append(Projector([cameras[k]], grid).forward(volume)[0])
        support += volume / n
    return reprojections, support


def judge_voxel_px(cameras, grid: Grid) -> float:
    """The largest size (px) a voxel of ``grid`` projects to in any view, at the grid's centre."""
    centre = np.array([[np.mean(grid.x_mm), np.mean(grid.y_mm), np.mean(grid.z_mm)]])
    return float(
        max(
            grid.spacing_mm * np.linalg.norm(projection_jacobians(cam, centre)[0], axis=1).max()
            for cam in cameras
        )
    )


def judge_bias(images, cameras, grid, s: SelfCalibrationSettings, volume=None) -> list[ImageCorrection]:
    """The warp the judges find on images that agree with ``cameras`` by construction.

    The reprojections of one all-view reconstruction (``s.method``, ``s.bias_iterations``; ``volume``
    if already made) are consistent with the cameras, so whatever warp the identical judge procedure
    (judges, registration) measures on them is the procedure's own bias for this geometry and this
    object: a reconstruction from fewer views over a limited angle reprojects the flame slightly
    magnified or shrunk (up to about 0.6 px at the flame's edge on the test phantom).
    """
    if volume is None:
        volume = reconstruct(
            images,
            cameras,
            grid,
            method=s.method,
            iterations=s.bias_iterations,
            relaxation=s.relaxation,
            progress=False,
        )
    synthetic = list(Projector(cameras, grid).forward(volume))
    reprojections, _ = judge_reprojections(synthetic, cameras, grid, s)
    return [
        register_warp(synthetic[k], reprojections[k], s.correction_order, s.disparity.max_shift_px).warp
        for k in range(len(cameras))
    ]


def judge_warps(
    images, reprojections, cameras, grid, s: SelfCalibrationSettings, bias_volume=None
) -> list[ImageCorrection]:
    """Per view, the warp from its judge's reprojection to its image, less the judges' bias
    (``bias_volume``: the all-view reconstruction of :func:`judge_bias`, if already made)."""
    warps = [
        register_warp(images[k], reprojections[k], s.correction_order, s.disparity.max_shift_px).warp
        for k in range(len(cameras))
    ]
    if not s.bias_correction:
        return warps
    bias = judge_bias(images, cameras, grid, s, bias_volume)
    return [warp_difference(w, b) for w, b in zip(warps, bias, strict=True)]


def warp_map(image: np.ndarray, warp: ImageCorrection) -> DisparityMap:
    """A fitted warp sampled on a lattice over the flame (pixels above ``SUPPORT_FRACTION`` of the image's
    maximum): the disparity map of the warp measurement (uniform weights, nominal covariance)."""
    rows, cols = image.shape
    vv, uu = np.mgrid[
        WARP_SAMPLE_STEP_PX // 2 : rows : WARP_SAMPLE_STEP_PX,
        WARP_SAMPLE_STEP_PX // 2 : cols : WARP_SAMPLE_STEP_PX,
    ]
    inside = image[vv, uu] > SUPPORT_FRACTION * float(image.max())
    recorded_uv = np.stack([uu[inside], vv[inside]], axis=1).astype(np.float64)
    disparity = warp.displacement(recorded_uv)
    m = recorded_uv.shape[0]
    cov = np.broadcast_to(WARP_SAMPLE_STD_PX**2 * np.eye(2), (m, 2, 2)).copy()
    # a map's centres are reprojected (current-camera) positions: the recorded x came from x - d(x)
    return DisparityMap(recorded_uv - disparity, disparity, cov, np.ones(m), np.ones(m))


def _flame_points(volume: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) and weights of the bright voxels of ``volume`` (at most MAX_GAUGE_POINTS)."""
    threshold = SUPPORT_FRACTION * float(volume.max())
    idx = np.argwhere(volume > threshold)
    if idx.shape[0] == 0:
        raise ReconstructionError("self-calibration: the judging reconstruction is empty")
    idx = idx[:: max(1, idx.shape[0] // MAX_GAUGE_POINTS)]
    points = np.asarray(grid.origin_mm) + (idx + 0.5) * grid.spacing_mm
    return points, volume[tuple(idx.T)].astype(np.float64)


def _fit_total(current: ImageCorrection, dmap: DisparityMap, order: int):
    """Fit the total correction (relative to the base camera) to one view's disparity map.

    Window centres are in current-camera pixels; the base-camera pixel that maps there is found by
    inverting the current correction. Returns (correction, robust weights) or None with too few windows.
    """
    n_terms = len(correction_terms(order))
    while dmap.n_windows < MIN_WINDOWS_PER_TERM * n_terms and order > 0:
        order -= 1
        n_terms = len(correction_terms(order))
    if dmap.n_windows < 1:
        return None
    base_uv = current.invert(dmap.centres_px)
    targets = current.displacement(base_uv) + dmap.disparity_px
    shell = ImageCorrection(order, np.zeros((n_terms, 2)), current.centre_px, current.scale_px)
    # whitened by each window's information matrix: unknowns (du coeffs, dv coeffs), rows (2 per window)
    white = dmap.whitening()  # (M, 2, 2)
    basis = shell.basis(base_uv)  # (M, P)
    design = np.einsum("mij,mp->mijp", white, basis).reshape(-1, 2, 2 * n_terms)
    rhs = np.einsum("mij,mj->mi", white, targets)
    coeffs, weights = _robust_whitened(design, rhs)
    return replace(shell, coeffs=coeffs.reshape(2, n_terms).T), weights


def _robust_whitened(design: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """IRLS over windows (one weight per window from its whitened 2D residual): Huber, then bisquare."""
    from reconstruction.robust import HUBER_TUNING, bisquare_weights, residual_scale

    m = design.shape[0]
    weights = np.ones(m)
    a, b = design.reshape(2 * m, -1), rhs.ravel()
    coeffs = np.linalg.lstsq(a, b, rcond=None)[0]
    for iteration in range(30):
        norms = np.linalg.norm(rhs - design @ coeffs, axis=1)
        scale = max(residual_scale(norms, 2), ROBUST_FLOOR)
        weights = (
            np.minimum(1.0, HUBER_TUNING * scale / np.maximum(norms, 1e-300))
            if iteration < 3
            else bisquare_weights(norms, scale)
        )
        sw = np.repeat(np.sqrt(weights), 2)
        new = np.linalg.lstsq(a * sw[:, None], b * sw, rcond=None)[0]
        done = iteration >= 3 and np.max(np.abs(new - coeffs)) < 1e-6
        coeffs = new
        if done:
            break
    return coeffs, weights


def self_calibrate(
    images: Sequence[np.ndarray],
    cameras: Sequence[Camera],
    grid: Grid,
    settings: SelfCalibrationSettings | None = None,
    progress: Callable[[int, list[float]], None] | None = None,
) -> SelfCalibrationResult:
    """Correct the cameras of ``images`` from the images themselves (see the module docstring).

    ``images``: one mean image (rows, cols) per camera, same order as ``cameras``; ``grid`` the volume
    to reconstruct (a coarser grid than the final one is enough). ``progress(round, rms_per_view)`` is
    called once before correcting (round 0) and once per round kept (an undone round is not reported). Returns a :class:`SelfCalibrationResult`.
    """
    s = settings or SelfCalibrationSettings()
    cameras = list(cameras)
    if len(images) != len(cameras):
        raise ReconstructionError(f"got {len(images)} images for {len(cameras)} cameras: one per camera")
    s.check(len(cameras))
    images = [np.asarray(im, dtype=np.float64) for im in images]
    n = len(cameras)
    box = np.array([grid.x_mm, grid.y_mm, grid.z_mm], dtype=np.float64)
    voxel_px = judge_voxel_px(cameras, grid)
    if voxel_px > MAX_JUDGE_VOXEL_PX:
        log.warning(
            "self-calibration: the judging voxels project to %.2f px (> %.1f px): the judges read "
            "disparities of their own and may move good cameras; use a finer grid",
            voxel_px,
            MAX_JUDGE_VOXEL_PX,
        )
    corrections = [ImageCorrection.identity(cam.image_shape, s.correction_order) for cam in cameras]

    def corrected(corrs):
        return [CorrectedCamera(cam, c, box) for cam, c in zip(cameras, corrs, strict=True)]

    measurements: dict[tuple, tuple] = {}  # a stage that changed nothing is not measured again

    def measure(corrs, st: SelfCalibrationSettings):
        key = (st.judge, st.iterations, st.correction_order, tuple(c.coeffs.tobytes() for c in corrs))
        if key not in measurements:
            measurements[key] = measure_once(corrs, st)
        return measurements[key]

    stages = s.stages()
    all_views = _AllViews(images, grid, s, [st.iterations for st in stages if st.judge == "joint"])

    def measure_once(corrs, st: SelfCalibrationSettings):
        cams = corrected(corrs)
        bias_volume, joint_volume = None, None
        if st.measurement == "warp" and st.bias_correction:
            bias_volume, snapshots = all_views.get(corrs, cams)
            joint_volume = snapshots.get(st.iterations) if st.judge == "joint" else None
        reprojections, support = judge_reprojections(images, cams, grid, st, joint_volume)
        if st.measurement == "windows":
            maps = [measure_disparity(images[k], reprojections[k], st.disparity) for k in range(n)]
        else:
            warps = judge_warps(images, reprojections, cams, grid, st, bias_volume)
            maps = [warp_map(images[k], warps[k]) for k in range(n)]
        # the total correction keeps the full order: a shift stage's constant disparity is added to the
        # current affine/quadratic correction, which it must not reset
        fits = [_fit_total(corrs[k], maps[k], s.correction_order) for k in range(n)]
        maps = [m if f is None else m.with_weights(f[1]) for m, f in zip(maps, fits, strict=True)]
        return maps, fits, support

    stage = 0
    maps, fits, support = measure(corrections, stages[0])
    before = maps
    history = [[m.rms_px() for m in maps]]
    round_orders = [stages[0].correction_order]
    gauge_params: list[list[float]] = []
    if progress:
        progress(0, history[-1])
    rounds, stop_reason = 0, f"max_rounds = {s.max_rounds} reached"
    gains = _Gains(n)
    while True:
        st = stages[stage]
        reason = _stage_stop(maps, fits, st)
        if reason is None and rounds >= s.max_rounds:
            break
        if reason is None:
            chosen = _chosen_axes(maps, fits, st)
            measured = [
                None if f is None else f[0].coeffs - c.coeffs for f, c in zip(fits, corrections, strict=True)
            ]
            steps = gains.steps(measured, chosen)
            proposed = [
                _take_axes(c, replace(c, coeffs=c.coeffs + steps[k]), chosen[k]) if chosen[k].any() else c
                for k, c in enumerate(corrections)
            ]
            points, weights = _flame_points(support, grid)
            proposed, params = _fix_gauge(cameras, proposed, points, weights, st)
            new_maps, new_fits, new_support = measure(proposed, st)
            new_rms = [m.rms_px() for m in new_maps]
            old_mean, new_mean = float(np.nanmean(history[-1])), float(np.nanmean(new_rms))
            if new_mean > old_mean:
                reason = f"round {rounds + 1} made the disparity grow ({old_mean:.3f} -> {new_mean:.3f} px): undone"
            else:
                gains.applied(
                    [p.coeffs - c.coeffs for p, c in zip(proposed, corrections, strict=True)], chosen
                )
                corrections, maps, fits, support = proposed, new_maps, new_fits, new_support
                history.append(new_rms)
                round_orders.append(st.correction_order)
                gauge_params.append(params)
                rounds += 1
                if progress:
                    progress(rounds, new_rms)
                if new_mean > (1.0 - s.min_improvement) * old_mean and not _below_tolerance(maps, st):
                    reason = f"disparity stopped shrinking ({old_mean:.3f} -> {new_mean:.3f} px)"
        if reason is None:
            continue
        stop_reason = f"order {st.correction_order}: {reason}"
        if stage + 1 == len(stages) or rounds >= s.max_rounds:
            break
        stage += 1  # the next stage starts from a fresh measurement with its own judge
        gains = _Gains(n)
        maps, fits, support = measure(corrections, stages[stage])
        history.append([m.rms_px() for m in maps])
        round_orders.append(stages[stage].correction_order)
    log.info("self-calibration: %d rounds, %s", rounds, stop_reason)
    points, weights = _flame_points(support, grid)
    result_cams = corrected(corrections)
    for k, cam in enumerate(result_cams):
        base_uv = cameras[k].project(points)
        change = np.linalg.norm(corrections[k].displacement(base_uv), axis=1)
        cam.record = {
            "status": "corrected" if not corrections[k].is_identity else "unchanged",
            "rounds": rounds,
            "disparity_before_px": float(before[k].rms_px()),
            "disparity_after_px": float(maps[k].rms_px()),
            "disparity_before_uv_px": before[k].rms_axes_px().tolist(),
            "disparity_after_uv_px": maps[k].rms_axes_px().tolist(),
            "windows_before": before[k].n_windows,
            "windows_after": maps[k].n_windows,
            "windows_rejected_after": int(np.count_nonzero(maps[k].weight < 0.05)),
            "change_max_px": float(change.max()),
            "change_rms_px": float(np.sqrt(np.average(change**2, weights=weights))),
            "stop_reason": stop_reason,
        }
    return SelfCalibrationResult(
        result_cams, before, maps, history, rounds, stop_reason, s, gauge_params, round_orders
    )


class _AllViews:
    """The all-view reconstruction of the judges' bias (:func:`judge_bias`), one per set of corrections.

    Every stage measured at the same corrections needs the same one, and the joint judge (the same
    method, relaxation and first guess, fewer iterations) is one of its intermediate states: both are
    made once (kept at each iteration count in ``joint_iterations``) instead of once per measurement.
    """

    def __init__(self, images, grid: Grid, s: SelfCalibrationSettings, joint_iterations: Sequence[int]):
        self.images, self.grid, self.s = images, grid, s
        self.keep = set(joint_iterations)
        self.made: dict[tuple, tuple[np.ndarray, dict[int, np.ndarray]]] = {}

    def get(self, corrections, cameras) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """(the bias reconstruction, {iterations: intermediate state}) for these corrections; a joint
        judge of more iterations than the bias reconstruction (or of none) finds no state and is made apart."""
        key = tuple(c.coeffs.tobytes() for c in corrections)
        if key not in self.made:
            snapshots: dict[int, np.ndarray] = {}

            def keep(done: int, volume: np.ndarray) -> None:
                if done in self.keep:
                    snapshots[done] = volume.copy()

            s = self.s
            volume = reconstruct(
                self.images,
                cameras,
                self.grid,
                method=s.method,
                iterations=s.bias_iterations,
                relaxation=s.relaxation,
                progress=False,
                on_iteration=keep,
            )
            self.made[key] = volume, snapshots
        return self.made[key]


GAIN_RANGE = (0.5, 2.5)


class _Gains:
    """Per view, how strongly its measured disparity responds to its own correction (secant estimate).

    A judge can read a view's error amplified or damped: with few views, a leave-one-out judge of an
    end view extrapolates and read a 1.5 px shift as 2.8 px. If the last round applied the step ``s`` to
    a view and its measured correction went from ``m0`` to ``m1``, the response is ``g = (m0 - m1) . s /
    |s|^2`` (1 for a faithful judge), and the next step is ``m1 / g`` (g clipped to GAIN_RANGE).
    """

    def __init__(self, n: int) -> None:
        self.gain = np.ones(n)
        self.last_step: list[np.ndarray | None] = [None] * n
        self.last_measured: list[np.ndarray | None] = [None] * n
        self.measured: list[np.ndarray | None] = [None] * n

    def steps(self, measured: list[np.ndarray | None], chosen: np.ndarray) -> list[np.ndarray]:
        out = []
        for k, m in enumerate(measured):
            if m is None:
                out.append(None)
                continue
            s, m0 = self.last_step[k], self.last_measured[k]
            if s is not None and m0 is not None and np.sum(s**2) > 1e-12:
                self.gain[k] = float(np.clip(np.sum((m0 - m) * s) / np.sum(s**2), *GAIN_RANGE))
            out.append(m / self.gain[k])
        self.measured = [
            None if m is None else m * np.asarray(c, dtype=float)[None, :]
            for m, c in zip(measured, chosen, strict=True)
        ]
        return out

    def applied(self, steps: list[np.ndarray], chosen: np.ndarray) -> None:
        """Record the steps the accepted round applied (after the gauge) and what they answered."""
        self.last_step = [st if c.any() else None for st, c in zip(steps, chosen, strict=True)]
        self.last_measured = [m if c.any() else None for m, c in zip(self.measured, chosen, strict=True)]


def _stage_stop(maps, fits, st: SelfCalibrationSettings) -> str | None:
    """Why the current stage is done (None: it goes on)."""
    if _below_tolerance(maps, st):
        return f"every view's disparity below tolerance (u {st.tolerance_u_px}, v {st.tolerance_px} px)"
    chosen = _chosen_axes(maps, fits, st)
    rms = np.array([m.rms_px() for m in maps])
    together = np.flatnonzero(rms >= st.worst_fraction * np.nanmax(rms))
    if st.stop_when_ambiguous and chosen.any() and len(together) > 1:
        return f"views {together.tolist()} stand out together: left to the next stage"
    if not chosen.any():
        floor = np.nanpercentile(np.array([m.rms_axes_px() for m in maps]), FLOOR_PERCENTILE, axis=0)
        return (
            f"no view stands out ({st.worst_fraction:g} x the worst view, "
            f"{st.significance:g} x the quartile: u {floor[0]:.3f} px, v {floor[1]:.3f} px)"
        )
    return None


def _below_tolerance(maps, st: SelfCalibrationSettings) -> bool:
    axes = np.array([m.rms_axes_px() for m in maps])
    return bool(np.all(np.nan_to_num(axes, nan=0.0) < st.tolerances_uv_px))


def _chosen_axes(maps, fits, st: SelfCalibrationSettings) -> np.ndarray:
    """(views, 2) the axes (u, v) on which each view stands out and is corrected.

    The judges' own inconsistency gives every view a disparity floor, and a bad view disturbs its
    neighbours' judges; a low quantile over the views estimates the floor, and only views standing out
    of it, worst first, are corrected, on the axes where they stand out.
    """
    axes = np.array([m.rms_axes_px() for m in maps])  # (views, 2)
    floor = np.nanpercentile(axes, FLOOR_PERCENTILE, axis=0)
    limit = np.maximum(
        np.maximum(st.tolerances_uv_px, st.worst_fraction * np.nanmax(axes, axis=0)), st.significance * floor
    )
    return (axes >= limit) & np.array([f is not None for f in fits])[:, None]


def _take_axes(current: ImageCorrection, fitted: ImageCorrection, axes: np.ndarray) -> ImageCorrection:
    """``fitted`` on the chosen axes (u, v), ``current`` on the others (same order after padding)."""
    coeffs = np.zeros((max(current.coeffs.shape[0], fitted.coeffs.shape[0]), 2))
    order = max(current.order, fitted.order)
    for axis in range(2):
        src = fitted if axes[axis] else current
        coeffs[: src.coeffs.shape[0], axis] = src.coeffs[:, axis]
    return replace(fitted, order=order, coeffs=coeffs)


def _fix_gauge(cameras, corrections, points, weights, s: SelfCalibrationSettings):
    """Remove the common motion from the corrections (or hold the reference view)."""
    base_uv = [cam.project(points) for cam in cameras]
    if s.gauge == "reference":
        ref = s.reference_view
        held = [
            replace(c, coeffs=np.zeros_like(c.coeffs)) if k == ref else c for k, c in enumerate(corrections)
        ]
        return held, []
    displacements = [c.displacement(uv) for c, uv in zip(corrections, base_uv, strict=True)]
    jacobians = [projection_jacobians(cam, points) for cam in cameras]
    gauge, params, _ = common_motion(
        displacements,
        jacobians,
        points,
        weights,
        motion="affine" if s.correction_order >= 1 else "translation",
    )
    fixed = []
    sw = np.sqrt(weights / weights.sum())[:, None]
    for c, uv, d, g in zip(corrections, base_uv, displacements, gauge, strict=True):
        coeffs = np.linalg.lstsq(c.basis(uv) * sw, (d - g) * sw, rcond=None)[0]
        fixed.append(replace(c, coeffs=coeffs))
    return fixed, params.tolist()
