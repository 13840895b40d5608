"""Benchmark: Eq. 3.1 fixation maps per second at full 1080p, ours against the original
procedure, measured in the same run; and registration frames per second.

    .venv/bin/python benchmarks/bench_fixation_maps.py [--frames 16] [--dataset-root DIR]

* ours: :func:`dreyeve.render.render.render_maps` (truncated Gaussians, one scatter-max for a batch);
* reference: a straightforward implementation of the original procedure: for each point a
  Gaussian pdf evaluated on a 1/5-scale grid (variance 40), pixel-wise max, bicubic upscale to
  1080x1920, normalise to max 1, cut below 1e-4.
Both get the same points (60 per map, about a 25-frame window of 2.4 samples per frame).
Registration: ETG -> roof plus roof -> roof SIFT/RANSAC per garmin frame, on the dataset's first
run when ``--dataset-root`` is given, else on a synthetic texture pair at 270x480.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from dreyeve.data import MAP_CUTOFF
from dreyeve.fixmaps import homography, render

FULL = (1080, 1920)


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


def bench_maps(n_frames: int) -> None:
    rng = np.random.default_rng(0)
    points = [np.column_stack([rng.normal(960, 150, 60), rng.normal(500, 60, 60)])
              for _ in range(n_frames)]
    render.render_maps(points[:2], FULL, sigma=render.sigma_at(FULL))  # warm up
    start = time.perf_counter()
    ours = render.render_maps(points, FULL, sigma=render.sigma_at(FULL))
    t_ours = time.perf_counter() - start
    start = time.perf_counter()
    ref = reference_maps(points)
    t_ref = time.perf_counter() - start
    start = time.perf_counter()
    reference_maps(points, scipy_pdf=False)
    t_fast_ref = time.perf_counter() - start
    cc = np.corrcoef(ours.reshape(-1), ref.reshape(-1))[0, 1]
    print(f"fixation maps at 1080x1920, {n_frames} maps of 60 points:")
    print(f"  ours (exact at full resolution, scatter-max): {n_frames / t_ours:7.2f} maps/s")
    print(f"  original procedure, scipy pdf per point:      {n_frames / t_ref:7.2f} maps/s"
          f"   -> ours {t_ref / t_ours:.1f}x faster")
    print(f"  original procedure, numpy pdf per point:      {n_frames / t_fast_ref:7.2f} maps/s"
          f"   -> ours {t_fast_ref / t_ours:.1f}x faster")
    print(f"  CC between ours and the original procedure's output: {cc:.4f}")


def bench_registration(dataset_root: str | None, n_frames: int) -> None:
    if dataset_root:
        from dreyeve import data
        from dreyeve.fixmaps import pipeline, registration

        run = data.open_dataset(dataset_root).run(data.open_dataset(dataset_root).runs[0])
        index = run.etg_indices()
        pairs = [(run.etg_frame(int(index[t])), run.garmin_frame(t))
                 for t in range(min(n_frames, run.n_frames))]
        where = f"run {run.number:02d} of {dataset_root}"
    else:
        rng = np.random.default_rng(1)
        noise = cv2.GaussianBlur(rng.uniform(0, 255, (270, 480)).astype(np.float32), (0, 0), 2)
        roof = cv2.cvtColor(np.clip((noise - 128) * 6 + 128, 0, 255).astype(np.uint8),
                            cv2.COLOR_GRAY2RGB)
        H = np.array([[0.6, 0.02, 60], [0.01, 0.6, 40], [0, 0, 1.0]])
        etg = cv2.resize(cv2.warpPerspective(roof, H, (480, 270)), (240, 180))
        pairs = [(etg, roof)] * n_frames
        where = "a synthetic texture pair (270x480 roof, 180x240 glasses)"
    start = time.perf_counter()
    previous = None
    ok = 0
    for glasses, roof in pairs:
        roof_f = homography.detect(roof)
        ok += homography.register(homography.detect(glasses), roof_f).ok
        if previous is not None:
            homography.register(previous, roof_f)
        previous = roof_f
    elapsed = time.perf_counter() - start
    print(f"registration on {where}: {len(pairs) / elapsed:.2f} garmin frames/s "
          f"(ETG->roof and roof->roof per frame; {ok}/{len(pairs)} ETG frames registered)")
    if dataset_root:
        for mode in ("composed", "binary", "direct"):
            params = pipeline.GazeParams(roof_homographies=mode,
                                     registration=homography.RegistrationParams(equalise=True))
            start = time.perf_counter()
            reg = registration.register_run(
                run, params.registration,
                pipeline.direct_offsets(mode, params.half_window))
            elapsed = time.perf_counter() - start
            print(f"  whole run {run.number:02d} ({reg.n_frames} frames, CLAHE, roof mode "
                  f"{mode!r}): {reg.n_frames / elapsed:.2f} garmin frames/s in one process")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--dataset-root", default=None)
    args = parser.parse_args()
    bench_maps(args.frames)
    bench_registration(args.dataset_root, args.frames * 2)


if __name__ == "__main__":
    main()
