"""Benchmark: Eq. 3.1 fixation maps per second at full 1080p, and gaze registration frames per
second, the current code against the code it replaced, measured in the same run (on demand).

    .venv/bin/python benchmarks/bench_fixation_maps.py [--frames 16] [--repeats 3]
        [--dataset-root DIR] [--runs 4] [--reg-frames 60] [--max-height 190]
        [--skip-registration]

Maps (every variant gets the same points: 60 per map, about a 25-frame window of 2.4 samples
per frame):

* ours: :func:`dreyeve.fixmaps.render.render_maps` (per point the outer product of two 1-D
  Gaussians max-ed into the map in place), with its default threads and with one thread;
* previous: the renderer it replaced (every patch of a batch computed at once and reduced with
  one ``torch.scatter_reduce(..., "amax")``), kept below as :func:`previous_render_maps`; its
  maps must equal ours exactly (checked, bit for bit);
* the original procedure: for each point a Gaussian pdf on a 1/5-scale grid (variance 40),
  pixel-wise max, bicubic upscale to 1080x1920, normalise to max 1, cut below 1e-4; with
  ``scipy.stats.multivariate_normal`` (the straightforward way, the baseline of the speed-up) and
  with a hand-vectorised NumPy pdf (a faster variant of the same procedure).

Registration (on ``--runs`` runs of ``--dataset-root``, default the ``default`` synthetic world
when it exists, else the ``ci`` one; the first ``--reg-frames`` garmin frames of each, the
profile's settings: CLAHE on, binary roof homographies): frames per second of

* the previous configuration: SIFT per frame, OpenCV's brute-force ``knnMatch`` per pair,
  OpenCV's default thread count in every process and, in Dask workers, distributed's default
  allocator setting (``MALLOC_TRIM_THRESHOLD_``, which :mod:`dreyeve.study.parallel` now drops),
  as before;
* the new one: the same SIFT features, every pair of a garmin frame matched in one product
  (:func:`dreyeve.fixmaps.homography.match_many`), one OpenCV thread per process;
* the new one with SIFT capped at ``--features`` keypoints per frame (the ``default`` and ``ci``
  profiles' ``registration_features``);
* that one with frames shrunk to at most ``--max-height`` rows before SIFT (the profiles'
  ``registration_max_height``: the 270-row roof frame to 190 rows, the 180-row glasses frame
  as it is);

each with one worker (this process) and with two (``dreyeve.study.parallel.map_jobs`` on a
local Dask cluster started before the clock runs). The previous and the new configuration must
give identical registrations (checked); the capped one differs (fewer keypoints) by design.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import torch
from timing import best_time

from dreyeve import data, paths
from dreyeve.data import MAP_CUTOFF
from dreyeve.fixmaps import homography, pipeline, registration, render
from dreyeve.study import parallel

FULL = (1080, 1920)


# --------------------------------------------------------------------------------------- maps


def reference_maps(points: list[np.ndarray], *, scipy_pdf: bool = True) -> np.ndarray:
    """The original procedure: pdf per point on a 1/5 grid, max, bicubic upscale.

    ``scipy_pdf``: evaluate each Gaussian with ``scipy.stats.multivariate_normal`` (the
    straightforward way); otherwise with a hand-vectorised numpy expression (a faster variant of
    the same procedure, reported for transparency).
    """
    from scipy.stats import multivariate_normal

    h5, w5 = FULL[0] // 5, FULL[1] // 5
    yy, xx = np.mgrid[0:h5, 0:w5].astype(np.float64)
    grid = np.dstack([xx, yy])
    var = 40.0
    out = np.empty((len(points), *FULL), np.float32)
    for i, pts in enumerate(points):
        small = np.zeros((h5, w5))
        for x, y in pts / 5.0:
            if scipy_pdf:
                pdf = multivariate_normal(mean=(x, y), cov=var * np.eye(2)).pdf(grid)
            else:
                pdf = np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * var)) / (2 * np.pi * var)
            np.maximum(small, pdf, out=small)
        big = cv2.resize(small.astype(np.float32), (FULL[1], FULL[0]),
                         interpolation=cv2.INTER_CUBIC)
        big /= big.max()
        big[big < MAP_CUTOFF] = 0
        out[i] = big
    return out


def previous_render_maps(points: list[np.ndarray], size: tuple[int, int], *,
                         sigma: tuple[float, float], cutoff: float = MAP_CUTOFF,
                         max_patch_elements: int = 16_000_000) -> np.ndarray:
    """The renderer :func:`render.render_maps` replaced (normalised maps): the patches of all
    points of a group of frames as one (P, 2ry+1, 2rx+1) tensor, reduced into the maps with one
    ``scatter_reduce(..., "amax")`` over int64 pixel indices."""
    reach = math.sqrt(2 * math.log(1 / cutoff)) + 0.05
    patch = (2 * math.ceil(reach * sigma[0]) + 1) * (2 * math.ceil(reach * sigma[1]) + 1)
    per_group = max(1, max_patch_elements // patch)
    maps = np.zeros((len(points), *size), np.float32)
    first, load = 0, 0
    for i, p in enumerate(points):
        if i > first and load + len(p) > per_group:
            _previous_group(points[first:i], maps[first:i], sigma, reach)
            first, load = i, 0
        load += len(p)
    _previous_group(points[first:], maps[first:], sigma, reach)
    peaks = np.array([render._peak(p, size, sigma) for p in points])
    for i in np.flatnonzero((peaks > 0) & (peaks < 0.99)):
        wide = math.sqrt(2 * math.log(1 / (cutoff * peaks[i]))) + 0.05
        maps[i] = 0
        _previous_group([points[i]], maps[i:i + 1], sigma, wide)
    view = torch.from_numpy(maps)
    peak = view.amax(dim=(1, 2), keepdim=True)
    view.div_(torch.where(peak > 0, peak, torch.ones_like(peak)))
    view.masked_fill_(view < cutoff, 0.0)
    return maps


def _previous_group(points, out, sigma, reach) -> None:
    n, height, width = out.shape
    counts = [len(p) for p in points]
    if sum(counts) == 0:
        return
    target = torch.from_numpy(out).view(-1)
    pts = torch.from_numpy(np.concatenate([np.asarray(p, np.float64).reshape(-1, 2)
                                           for p in points]))
    frame_of = torch.repeat_interleave(torch.arange(n), torch.tensor(counts))
    sy, sx = sigma
    ry, rx = int(math.ceil(reach * sy)), int(math.ceil(reach * sx))
    cx = torch.round(pts[:, 0]).long()
    cy = torch.round(pts[:, 1]).long()
    xs = cx[:, None] + torch.arange(-rx, rx + 1)[None, :]
    ys = cy[:, None] + torch.arange(-ry, ry + 1)[None, :]
    gx = torch.exp(-0.5 * ((xs - pts[:, :1]) / sx) ** 2).float()
    gy = torch.exp(-0.5 * ((ys - pts[:, 1:]) / sy) ** 2).float()
    gx *= (xs >= 0) & (xs < width)
    gy *= (ys >= 0) & (ys < height)
    values = gy[:, :, None] * gx[:, None, :]
    flat = ((frame_of * (height * width))[:, None, None]
            + (ys.clamp(0, height - 1) * width)[:, :, None]
            + xs.clamp(0, width - 1)[:, None, :])
    target.scatter_reduce_(0, flat.reshape(-1), values.reshape(-1), reduce="amax")


def bench_maps(n_frames: int, repeats: int) -> None:
    rng = np.random.default_rng(0)
    points = [np.column_stack([rng.normal(960, 150, 60), rng.normal(500, 60, 60)])
              for _ in range(n_frames)]
    points.append(np.array([[-40.0, 300.0], [1990.0, 700.0]]))  # a map with only off-image points
    n = len(points)
    sigma = render.sigma_at(FULL)
    threads = render._threads(n)
    ours = render.render_maps(points, FULL, sigma=sigma)
    previous = previous_render_maps(points, FULL, sigma=sigma)
    saved = render.MAX_THREADS
    render.MAX_THREADS = 1
    try:
        ours_one = render.render_maps(points, FULL, sigma=sigma)
        t_one = best_time(lambda: render.render_maps(points, FULL, sigma=sigma), repeats)
    finally:
        render.MAX_THREADS = saved
    t_ours = best_time(lambda: render.render_maps(points, FULL, sigma=sigma), repeats)
    t_prev = best_time(lambda: previous_render_maps(points, FULL, sigma=sigma), repeats)
    start = time.perf_counter()
    ref = reference_maps(points)
    t_ref = time.perf_counter() - start
    start = time.perf_counter()
    reference_maps(points, scipy_pdf=False)
    t_fast_ref = time.perf_counter() - start
    exact = np.array_equal(ours, previous) and np.array_equal(ours_one, previous)
    cc = np.corrcoef(ours.reshape(-1), ref.reshape(-1))[0, 1]
    print(f"fixation maps at 1080x1920, {n} maps ({n_frames} of 60 points, 1 of 2 off-image "
          f"points), best of {repeats}; torch {torch.get_num_threads()} threads:")
    rows = [(f"ours, {threads} threads", t_ours), ("ours, 1 thread", t_one),
            ("previous (torch scatter-max)", t_prev),
            ("original procedure, scipy pdf per point", t_ref),
            ("original procedure, numpy pdf per point", t_fast_ref)]
    for name, t in rows:
        print(f"  {name:<42}{n / t:9.2f} maps/s  {1e3 * t / n:8.2f} ms/map")
    print(f"  speed-up over the original procedure (scipy): {t_ref / t_ours:.1f}x "
          f"({threads} threads) / {t_ref / t_one:.1f}x (1 thread); over its numpy variant: "
          f"{t_fast_ref / t_ours:.1f}x / {t_fast_ref / t_one:.1f}x; over the previous "
          f"renderer: {t_prev / t_ours:.1f}x / {t_prev / t_one:.1f}x")
    print(f"  ours == previous renderer, bit for bit (both thread counts): {exact}")
    print(f"  CC between ours and the original procedure's output: {cc:.4f}")
    if not exact:
        raise SystemExit("the maps differ from the previous renderer's")


# ------------------------------------------------------------------------------- registration


def previous_register_run(run: data.Run, rp: homography.RegistrationParams,
                          offsets: tuple[int, ...], frames: int) -> registration.RunRegistration:
    """The registration loop before :func:`homography.match_many`: the same SIFT features,
    one OpenCV brute-force ``knnMatch(k=2)`` and ratio test per pair."""
    n = min(frames, run.n_frames)
    etg_index = run.etg_indices()[:n]
    H_etg = np.full((n, 3, 3), np.nan)
    H_next = np.full((max(n - 1, 0), 3, 3), np.nan)
    etg_matches, etg_inliers = np.zeros(n, np.int32), np.zeros(n, np.int32)
    next_inliers = np.zeros(max(n - 1, 0), np.int32)
    offsets = tuple(sorted(set(offsets) | {1}))
    k = max(offsets)
    H_back = np.full((n, k, 3, 3), np.nan)
    recent: list[homography.Features] = []
    etg_video = run.video(data.ETG_VIDEO)

    def register(a, b):
        return homography.estimate(*homography._match_bf(a, b, rp.ratio), rp) if (
            a.descriptors is not None and b.descriptors is not None and len(a.points) >= 2
            and len(b.points) >= 2) else homography.estimate(*homography._NO_MATCH, rp)

    for t, roof in run.garmin_frames(0, n):
        roof_features = homography.detect(roof, rp)
        est = register(homography.detect(etg_video.read(int(etg_index[t])), rp), roof_features)
        etg_matches[t], etg_inliers[t] = est.matches, est.inliers
        if est.ok:
            H_etg[t] = est.H
        for i, earlier in enumerate(recent, start=1):
            if i not in offsets:
                continue
            step = register(earlier, roof_features)
            if i == 1:
                next_inliers[t - 1] = step.inliers
                if step.ok:
                    H_next[t - 1] = step.H
            if step.ok:
                H_back[t, i - 1] = step.H
        recent = [roof_features, *recent][:k]
    video = run.video(data.GARMIN_VIDEO)
    return registration.RunRegistration(
        run=run.number, etg_index=etg_index, H_etg2roof=H_etg, etg_matches=etg_matches,
        etg_inliers=etg_inliers, H_next=H_next, next_inliers=next_inliers,
        roof_size=(video.height, video.width), etg_size=(etg_video.height, etg_video.width),
        H_back=H_back)


def registration_job(root: str, number: int, frames: int, matcher: str,
                     params: pipeline.GazeParams) -> registration.RunRegistration:
    """One run's registration with ``matcher`` ("previous": brute force per pair and OpenCV's
    default thread count; "new": one product per garmin frame, one OpenCV thread), the thread
    count restored afterwards."""
    from threadpoolctl import threadpool_limits

    saved = cv2.getNumThreads()
    if matcher == "previous" and parallel._in_task():  # a Dask worker
        dask_worker_malloc()
    run = data.open_dataset(root).run(number)
    offsets = pipeline.direct_offsets(params.roof_homographies, params.half_window)
    if matcher == "previous":
        cv2.setNumThreads(os.cpu_count() or 1)
        try:
            return previous_register_run(run, params.registration, offsets, frames)
        finally:
            cv2.setNumThreads(saved)
    cv2.setNumThreads(1)
    try:
        with threadpool_limits(1):  # the matching product's BLAS too
            return registration.register_run(run, params.registration, offsets, frames=frames)
    finally:
        cv2.setNumThreads(saved)


def dask_worker_malloc() -> None:
    """What the previous configuration's Dask workers had: distributed's nanny exported
    ``MALLOC_TRIM_THRESHOLD_=65536``, i.e. ``mallopt(M_TRIM_THRESHOLD, 65536)``, which also ends
    glibc's adaptive mmap threshold (irreversibly: run it last in a worker)."""
    import ctypes

    m_trim_threshold = -1  # glibc <malloc.h>
    ctypes.CDLL("libc.so.6").mallopt(m_trim_threshold, 65536)


def _warm_up(_: int) -> int:
    return os.getpid()


def same_registration(a: registration.RunRegistration, b: registration.RunRegistration) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True) for f in (
        "etg_index", "H_etg2roof", "etg_matches", "etg_inliers", "H_next", "next_inliers",
        "H_back"))


def bench_registration(root: Path, n_runs: int, frames: int, features: int,
                       max_height: int) -> None:
    dataset = data.open_dataset(root)
    runs = list(dataset.runs)[:n_runs]
    params = pipeline.GazeParams(registration=homography.RegistrationParams(equalise=True))
    capped = replace(params, registration=replace(params.registration, sift_features=features))
    shrunk = replace(capped, registration=replace(capped.registration, max_height=max_height))
    # the previous configuration last: its worker allocator setting cannot be undone
    configs = [("new", "new", params), (f"new, {features} features", "new", capped),
               (f"new, {features} f., {max_height} rows", "new", shrunk),
               ("previous", "previous", params)]
    total = sum(min(frames, dataset.run(r).n_frames) for r in runs)
    print(f"\nregistration: runs {runs} of {root}, first {frames} garmin frames each ({total} "
          f"frames), CLAHE, roof mode {params.roof_homographies!r}; {os.cpu_count()} CPUs")
    list(parallel.map_jobs(_warm_up, [(i,) for i in range(2)], workers=2, progress=False))
    rate: dict[tuple[str, int], float] = {}
    outputs: dict[str, list[registration.RunRegistration]] = {}
    for workers in (1, 2):
        for label, matcher, settings in configs:
            jobs = [(str(dataset.root), r, frames, matcher, settings) for r in runs]
            start = time.perf_counter()
            regs = list(parallel.map_jobs(registration_job, jobs, workers=workers,
                                          progress=False))
            rate[label, workers] = total / (time.perf_counter() - start)
            outputs.setdefault(label, sorted(regs, key=lambda reg: reg.run))
            print(f"  {label:<26} {workers} worker{'s' if workers > 1 else ' '}: "
                  f"{rate[label, workers]:7.2f} frames/s", flush=True)
    for label, _, _ in configs[:-1]:
        print(f"  {label} / previous: {rate[label, 1] / rate['previous', 1]:.2f}x with 1 "
              f"worker, {rate[label, 2] / rate['previous', 2]:.2f}x with 2; two workers / one: "
              f"{rate[label, 2] / rate[label, 1]:.2f}x (previous "
              f"{rate['previous', 2] / rate['previous', 1]:.2f}x)")
    identical = all(same_registration(a, b)
                    for a, b in zip(outputs["previous"], outputs["new"], strict=True))
    print(f"  identical registrations, previous vs new (every homography and count): "
          f"{identical}")
    if not identical:
        raise SystemExit("the new registration differs from the previous one")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=16, help="maps per batch")
    parser.add_argument("--repeats", type=int, default=3, help="timing repeats (best kept)")
    parser.add_argument("--dataset-root", default=None)
    parser.add_argument("--runs", type=int, default=4, help="runs registered")
    parser.add_argument("--reg-frames", type=int, default=60, help="garmin frames per run")
    parser.add_argument("--features", type=int, default=500,
                        help="SIFT keypoints kept per frame in the capped configuration")
    parser.add_argument("--max-height", type=int, default=190,
                        help="SIFT frame height (rows) of the shrunk configuration")
    parser.add_argument("--skip-registration", action="store_true")
    args = parser.parse_args()
    bench_maps(args.frames, args.repeats)
    if args.skip_registration:
        return
    root = Path(args.dataset_root).resolve() if args.dataset_root else next(
        (p for p in (paths.DATA_DIR / "synthetic" / "default", paths.DATA_DIR / "synthetic" / "ci")
         if (p / data.DESIGN_FILE).is_file()), None)
    if root is None:
        raise SystemExit("no dataset for the registration benchmark: pass --dataset-root or "
                         "make data PROFILE=ci")
    bench_registration(root, args.runs, args.reg_frames, args.features, args.max_height)


if __name__ == "__main__":
    main()
