"""The world's own attention density: each frame's expected oracle map under the driver model.

The release's ``video_saliency.avi`` holds ONE draw of the driver's gaze (the gaze stream of
:func:`dreyeve.synth.driver.gaze_stream` 0). Here the same driver in the same world (the run's
motion, scene, agents, driver parameters and annotated episodes are fixed: their random streams
do not change) looks again ``draws`` times with other gaze streams (1, 2, ...); each draw's Eq.
3.1 maps are rendered exactly as the writer renders the release's (:func:`writer.window_points`,
:func:`writer.fixation_map`), normalised to sum 1 (each one a distribution, as the metrics read
the ground truth), and averaged per frame. Draw 0, the one the models are scored against, never
enters the mean. As ``draws`` grows the mean tends to the expected map: the predictor that knows
the generator but not which gaze was drawn. How settled it is: ``split_half_cc`` (the odd
draws' mean against the even draws'), and ``convergence``, the CC and KLD against draw 0 of the
odd draws' mean and of the full mean (a ceiling still rising from half to all draws wants more).

Files: ``ROOT/_truth/expected_maps/<run:02d>.npz`` (:func:`dreyeve.data.truth.
expected_maps_path`; fields read by :func:`dreyeve.data.truth.load_expected_maps`). A file
is drawn again when its settings or the run's truth files (their digest) differ.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from ..data import GARMIN_FPS
from ..data.truth import expected_maps_path, load_expected_maps, load_meta, truth_source_digest
from ..evaluation import metrics
from ..study.parallel import map_jobs
from . import rig
from .driver import eye_track, simulate_gaze
from .motion import simulate_motion
from .world import build_world
from .writer import fixation_map, samples_by_frame, save_npz, window_points


def _settings_match(path: Path, root, run: int, *, draws: int, frames: np.ndarray,
                    map_scale: float) -> bool:
    try:
        old = load_expected_maps(root, run)
    except (OSError, ValueError, KeyError):
        return False
    return (old.draws == draws and np.array_equal(old.frames, frames)
            and old.map_scale == map_scale and old.is_fresh(root))


def _correlation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-map Pearson correlation of (F, h, w) stacks; NaN where one is constant."""
    a = a.reshape(len(a), -1) - a.reshape(len(a), -1).mean(1, keepdims=True)
    b = b.reshape(len(b), -1) - b.reshape(len(b), -1).mean(1, keepdims=True)
    den = np.sqrt((a * a).sum(1) * (b * b).sum(1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, (a * b).sum(1) / den, np.nan)


def expected_maps_of_run(root, run: int, *, draws: int, first_frame: int, step: int,
                         map_scale: float = 0.5) -> dict:
    """Draw (or find up to date) the expected maps of one run; see the module docstring.

    Args:
        root: the synthetic world's root (its ``_truth/<run>/`` must exist).
        draws: gaze draws averaged (streams 1..draws).
        first_frame, step: the frames ``first_frame, first_frame + step, ...`` of the run.
        map_scale: the stored maps' size over the roof video's (area-averaged).
    Returns: {run, draws, frames, split_half_cc, cc_half_draws, cc_all_draws, kld_half_draws,
    kld_all_draws (means over the frames; see :class:`dreyeve.data.truth.ExpectedMaps`),
    computed (False: the file was up to date), seconds}.
    """
    if draws < 2:
        raise ValueError(f"draws must be at least 2 (two halves are compared), got {draws}")
    start = time.perf_counter()
    meta = load_meta(root, run)
    n = int(meta["frames"])
    frames = np.arange(int(first_frame), n, int(step), dtype=np.int64)
    path = expected_maps_path(root, run)
    summary = {"run": int(run), "draws": int(draws), "frames": int(frames.size)}
    if _settings_match(path, root, run, draws=draws, frames=frames, map_scale=map_scale):
        old = load_expected_maps(root, run)
        return {**summary, "split_half_cc": float(np.nanmean(old.split_half_cc)),
                **_convergence_means(old.convergence), "computed": False, "seconds": time.perf_counter() - start}
    cv2.setNumThreads(1)
    seed = int(meta["seed"])
    roof_size = tuple(int(v) for v in meta["roof_size"])
    sigma = float(meta["sigma_px"])
    half = int(meta["window"]) // 2
    out_size = (max(1, round(roof_size[0] * map_scale)), max(1, round(roof_size[1] * map_scale)))
    motion = simulate_motion(run, n, seed)
    world = build_world(motion, seed)
    cams = {int(f): rig.roof_camera(motion, f / GARMIN_FPS, roof_size) for f in frames}
    eyes = eye_track(motion)
    # Draw 0 (the release's own gaze) is rendered only to measure how far the mean has settled.
    sums = np.zeros((3, frames.size, *out_size), np.float64)  # draw 0, odd draws, even draws
    counts = np.zeros((3, frames.size), np.int64)
    for draw in range(0, draws + 1):
        gaze = simulate_gaze(world, seed, roof_size, draw=draw, eyes=eyes)
        by_frame = samples_by_frame(gaze, n)
        slot = 0 if draw == 0 else 1 + draw % 2
        for i, f in enumerate(frames):
            m = fixation_map(window_points(gaze, by_frame, cams[int(f)], int(f), half), roof_size,
                             sigma)
            if m is None:
                continue
            small = cv2.resize(m.astype(np.float64), out_size[::-1], interpolation=cv2.INTER_AREA)
            sums[slot, i] += small / small.sum()
            counts[slot, i] += 1
    total = counts[1:].sum(0)
    mean = sums[1:].sum(0) / np.maximum(total, 1)[:, None, None]
    peak = mean.reshape(len(mean), -1).max(1)
    maps = np.where(peak[:, None, None] > 0, mean / np.maximum(peak, 1e-300)[:, None, None], 0.0)
    odd = sums[1] / np.maximum(counts[1], 1)[:, None, None]
    even = sums[2] / np.maximum(counts[2], 1)[:, None, None]
    split = _correlation(odd, even)
    split[(counts[1:] == 0).any(0)] = np.nan
    # Against draw 0: the odd half's mean and the full mean (CC, KLD per frame).
    seen = (counts > 0).all(0)
    convergence = np.full((2, 2, frames.size), np.nan)
    if seen.any():
        truth0 = sums[0, seen]
        for row, estimate in enumerate((odd[seen], mean[seen])):
            convergence[row, 0, seen] = metrics.cc(truth0, estimate)
            convergence[row, 1, seen] = metrics.kld(truth0, estimate)
    save_npz(path, frames=frames, maps=maps.astype(np.float32), counts=total,
             split_half_cc=split, convergence=convergence, draws=np.int64(draws),
             map_scale=np.float64(map_scale),
             source_digest=np.array(truth_source_digest(root, run)))
    return {**summary, "split_half_cc": float(np.nanmean(split)),
            **_convergence_means(convergence), "computed": True,
            "seconds": time.perf_counter() - start}


def _convergence_means(convergence: np.ndarray) -> dict:
    half, full = convergence
    return {"cc_half_draws": float(np.nanmean(half[0])), "cc_all_draws": float(np.nanmean(full[0])),
            "kld_half_draws": float(np.nanmean(half[1])),
            "kld_all_draws": float(np.nanmean(full[1]))}


def write_expected_maps(root, runs, *, draws: int, first_frame: int, step: int,
                        map_scale: float = 0.5, workers: int | None = None,
                        progress: bool = True) -> pd.DataFrame:
    """:func:`expected_maps_of_run` for every run, one task per run on the project's backend
    (:func:`dreyeve.study.parallel.map_jobs`); runs already up to date are only read.

    Returns: one row per run (sorted), the fields of :func:`expected_maps_of_run`.
    """
    root = str(root)
    jobs = [(root, int(r), int(draws), int(first_frame), int(step), float(map_scale))
            for r in runs]
    # Runs already up to date are only read, here: a rerun starts no cluster.
    fresh = [job for job in jobs if _settings_match(
        expected_maps_path(root, job[1]), root, job[1], draws=job[2],
        frames=np.arange(job[3], int(load_meta(root, job[1])["frames"]), job[4], dtype=np.int64),
        map_scale=job[5])]
    rows = [_job(*job) for job in fresh]
    todo = [job for job in jobs if job not in fresh]
    if todo:
        rows += list(map_jobs(_job, todo, workers=workers, desc="expected maps",
                              progress=progress))
    return pd.DataFrame(rows).sort_values("run").reset_index(drop=True)


def _job(root: str, run: int, draws: int, first_frame: int, step: int, map_scale: float) -> dict:
    return expected_maps_of_run(root, run, draws=draws, first_frame=first_frame, step=step,
                                map_scale=map_scale)


__all__ = ["expected_maps_of_run", "write_expected_maps"]
