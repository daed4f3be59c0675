"""Run the enabled studies: build the scene, render the images, evaluate every case in parallel.

Parallelism: independent cases run in a :class:`~concurrent.futures.ProcessPoolExecutor` of
``config.workers`` processes (spawned, so no numba thread pool is forked), each with numba limited to
one thread, so two workers fill the two cores without oversubscription. ``workers = 0`` runs every case
in this process with numba's full thread count (useful for debugging). Rendering is spread the same
way, one image per task, and the images are shared through ``.npy`` files in a scene directory
(``OUT/scene``), removed at the end unless ``keep_scene = true``.
"""

from __future__ import annotations

import logging
import multiprocessing
import shutil
import time
from collections import defaultdict
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ctc.studies.phantom_study import cases as case_mod
from ctc.studies.phantom_study.cases import Case, CaseResult
from ctc.studies.phantom_study.config import STUDIES, StudyConfig
from ctc.studies.phantom_study.scene import phantom_volume, study_grid, truth_path
from ctc.studies.phantom_study.studies import STUDY_CASES

log = logging.getLogger(__name__)


@dataclass
class StudyResults:
    """Every study's rows (one dict per case) and the slices kept for figures."""

    config: StudyConfig
    rows: dict[str, list[dict]] = field(default_factory=dict)
    slices: dict[str, list[CaseResult]] = field(default_factory=dict)
    wall_s: dict[str, float] = field(default_factory=dict)


def enabled_studies(config: StudyConfig) -> list[str]:
    return [name for name in STUDIES if getattr(config, name).enabled]


def _map(pool, fn, items, desc: str, progress: bool):
    """Results of ``fn`` over ``items`` (in ``items`` order), in ``pool`` or here, with a progress bar."""
    out = [None] * len(items)
    with tqdm(total=len(items), desc=desc, unit="case", disable=not progress, smoothing=0.05) as bar:
        if pool is None:
            for k, item in enumerate(items):
                out[k] = fn(item)
                bar.update()
            return out
        pending = {pool.submit(fn, item): k for k, item in enumerate(items)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_EXCEPTION)
            for future in done:
                k = pending.pop(future)
                out[k] = future.result()  # re-raises a worker's error here
                bar.update()
    return out


def run_studies(config: StudyConfig, out_dir: Path, progress: bool = True) -> StudyResults:
    """Run every enabled study; scene files go to ``out_dir / "scene"``."""
    scene_dir = Path(out_dir) / "scene"
    scene_dir.mkdir(parents=True, exist_ok=True)
    for stale in scene_dir.glob("*.npy"):
        stale.unlink()
    names = enabled_studies(config)
    if "calibration_model" in names:
        case_mod.calibration_api()  # fail before any work when the calibration is not available
    cases: list[Case] = [c for name in names for c in STUDY_CASES[name](config)]
    t0 = time.perf_counter()
    grid = study_grid(config)
    for phantom in sorted({c.phantom for c in cases}):
        np.save(truth_path(scene_dir, phantom), phantom_volume(config, phantom, grid))
    keys = sorted({k for c in cases for k in c.image_keys()}, key=lambda k: (k.rig, k.phantom, k.angle_deg))
    log.info(
        "phantom study: %d cases in %s, %d images to render, grid %s, %d workers",
        len(cases),
        ", ".join(names),
        len(keys),
        grid.shape,
        config.workers,
    )
    init_args = (config.model_dump(mode="json"), str(scene_dir))
    results = StudyResults(config)
    if config.workers == 0:
        case_mod.init_worker(*init_args, None)
        pool = None
    else:
        pool = ProcessPoolExecutor(
            max_workers=config.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=case_mod.init_worker,
            initargs=(*init_args, 1),
        )
    try:
        _map(pool, case_mod.render_task, keys, "render", progress)
        results.wall_s["render"] = time.perf_counter() - t0
        ordered = sorted(range(len(cases)), key=lambda k: -cases[k].cost)  # long cases first
        done = _map(pool, case_mod.run_case, [cases[k] for k in ordered], "cases", progress)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        if not config.keep_scene:
            shutil.rmtree(scene_dir, ignore_errors=True)
    by_case = dict(zip(ordered, done, strict=True))
    grouped: dict[str, list[CaseResult]] = defaultdict(list)
    for k in range(len(cases)):
        grouped[cases[k].study].append(by_case[k])
    for name in names:
        results.rows[name] = [r.row for r in grouped[name]]
        results.slices[name] = [r for r in grouped[name] if r.slices]
    results.wall_s["total"] = time.perf_counter() - t0
    return results
