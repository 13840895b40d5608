"""Benchmark of dreyeve.foveation.foveate against the straightforward reference of the tests on
540x960 RGB frames with 25 fixations (run on demand).

    .venv/bin/python benchmarks/bench_foveation.py [--frames 8] [--repeats 5] [--ref-frames 2]

Frames are smooth random textures (Gaussian-blurred noise plus a gradient). Two fixation sets
per frame: "attention", the ``top_fixations`` (25, MATLAB conventions) of a max-of-Gaussians
attention map (how the experiment took them: clustered), and "scattered", 25 uniform random
pixels. For each build (the 1.0.5 build: 5 levels, its expand; the later source: 8 levels, its
expand) and blending (blocks, dense) it times the fast path (best of ``--repeats`` passes over
``--frames`` frames) and the reference (best of 2 passes over ``--ref-frames`` frames), checks
that both give the same pixels, and prints frames/s, the ratio and whether the fast path meets
100 frames/s. For the 1.0.5 build it also times, in the same run, the previous default
(``expand="symmetric"``, the earlier reading of the build's expand), alternating the two
passes, and prints the new/old speed ratio. Thread counts are left as they are (OpenCV's pool; NumPy single-threaded).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import cv2
import numpy as np
from timing import best_time

from dreyeve.foveation import foveate, top_fixations

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from foveation_reference import foveate_ref  # noqa: E402

H, W = 540, 960
TARGET_FPS = 100.0
BUILDS = {"1.0.5 (5 levels)": dict(levels=5, expand="1.0.5"),
          "source (8 levels)": dict(levels=8, expand="source")}


def make_frames(n: int, seed: int = 0):
    """``n`` (frame, attention fixations, scattered fixations) triples."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    out = []
    for _ in range(n):
        noise = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        frame = cv2.GaussianBlur(noise, (0, 0), 1.2).astype(np.float32)
        frame = 0.7 * frame + 0.3 * (255 * xx / W)[..., None]
        frame = np.clip(frame, 0, 255).astype(np.uint8)
        att = np.zeros((H, W), np.float32)
        for cy, cx in zip(rng.normal(0.45 * H, 30, 3), rng.normal(0.5 * W, 80, 3), strict=True):
            np.maximum(att, np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * 31.6 ** 2)), out=att)
        scattered = np.c_[rng.integers(0, W, 25), rng.integers(0, H, 25)]
        out.append((frame, top_fixations(att), scattered))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ref-frames", type=int, default=2)
    args = ap.parse_args()
    frames = make_frames(max(args.frames, args.ref_frames))
    print(f"python {platform.python_version()}, numpy {np.__version__}, opencv {cv2.__version__}"
          f" (threads {cv2.getNumThreads()}), cpus {os.cpu_count()}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print(f"{H}x{W} RGB, 25 fixations; fast: best of {args.repeats} x {args.frames} frames, "
          f"reference: best of 2 x {args.ref_frames} frames")
    print(f"{'build':18s} {'fixations':10s} {'blending':8s} {'fast fps':>9s} {'ref fps':>8s} "
          f"{'ratio':>6s}  same  >= {TARGET_FPS:.0f} fps")
    for build, opts in BUILDS.items():
        for which in ("attention", "scattered"):
            col = 1 if which == "attention" else 2
            for blending in ("blocks", "dense"):
                kw = dict(opts, blending=blending)
                fast = best_time(lambda kw=kw, col=col: [foveate(f[0], f[col], **kw)
                                                         for f in frames[:args.frames]],
                                 args.repeats) / args.frames
                ref = best_time(lambda kw=kw, col=col: [foveate_ref(f[0], f[col], **kw)
                                                        for f in frames[:args.ref_frames]],
                                2) / args.ref_frames
                same = all(np.array_equal(foveate(f[0], f[col], **kw),
                                          foveate_ref(f[0], f[col], **kw))
                           for f in frames[:args.ref_frames])
                print(f"{build:18s} {which:10s} {blending:8s} {1 / fast:9.1f} {1 / ref:8.2f} "
                      f"{ref / fast:6.0f}  {'yes' if same else 'NO ':4s}  "
                      f"{'yes' if 1 / fast >= TARGET_FPS else 'no'}")
                if opts["expand"] == "1.0.5":  # new and old alternately, best of each
                    new, old = float("inf"), float("inf")
                    for _ in range(args.repeats):
                        new = min(new, best_time(lambda kw=kw, col=col: [
                            foveate(f[0], f[col], **kw) for f in frames[:args.frames]], 1))
                        old = min(old, best_time(lambda kw=kw, col=col: [
                            foveate(f[0], f[col], **dict(kw, expand="symmetric"))
                            for f in frames[:args.frames]], 1))
                    print(f"{'  previous default':18s} {which:10s} {blending:8s} "
                          f"{args.frames / old:9.1f} {'':8s} {'':6s}  new/old speed "
                          f"{old / new:.2f} (new {args.frames / new:.1f} fps, timed alternately)")


if __name__ == "__main__":
    main()
