"""Generation speed of the synthetic world, and the projected time of the default profile.

    .venv/bin/python benchmarks/bench_synth.py [--frames 100] [--workers 2] [--scale 0.25]

Generates a sample of runs covering the three landscapes, day and night, dry and rainy, into a
temporary folder with the process pool, and prints frames/s (garmin frames, each with its 1.2
glasses frames, labels, truth and oracle map) and the projected wall time of the default profile
(74 runs x 300 frames at the same scale and worker count). Measured, not assumed: the projection
is the measured pool rate applied to the default's frame count. Then the cost of a call on the
finished root (which writes nothing: tests/test_synth_files.py checks that it changes no file),
best of ``--repeats``: what every notebook pays when it asks for a world that is already there.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from timing import best_time

from dreyeve import synth
from dreyeve.synth import rig

# Two runs of each landscape; day/night and dry/rainy mixed (01 C ev sunny, 02 H morn cloudy,
# 04 D night, 13 D night rainy, 24 C night rainy, 41 H night).
SAMPLE_RUNS = (1, 2, 4, 13, 24, 41)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--scale", type=float, default=0.25)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--runs", default=",".join(map(str, SAMPLE_RUNS)))
    p.add_argument("--default-runs", type=int, default=74)
    p.add_argument("--default-frames", type=int, default=300)
    p.add_argument("--repeats", type=int, default=5, help="timing repeats of the up-to-date call")
    a = p.parse_args(argv)
    runs = [int(r) for r in a.runs.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="bench_synth_"))
    try:
        t0 = time.perf_counter()
        synth.generate(tmp / "data", runs=runs, frames_per_run=a.frames, scale=a.scale, seed=0,
                       workers=a.workers, progress=False)
        wall = time.perf_counter() - t0
        up_to_date = best_time(lambda: synth.generate(
            tmp / "data", runs=runs, frames_per_run=a.frames, scale=a.scale, seed=0,
            workers=a.workers, progress=False), a.repeats)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    frames = len(runs) * a.frames
    rate = frames / wall
    default_frames = a.default_runs * a.default_frames
    roof, etg = rig.sizes(a.scale)
    print(f"cpus: {os.cpu_count()}  workers: {a.workers}  scale: {a.scale} (roof {roof[1]}x{roof[0]}, glasses {etg[1]}x{etg[0]})")
    print(f"generated {len(runs)} runs x {a.frames} frames = {frames} garmin frames in {wall:.1f} s")
    print(f"rate: {rate:.1f} frames/s ({1000 * wall / frames * a.workers:.1f} ms per frame per worker)")
    print(f"projected default profile ({a.default_runs} runs x {a.default_frames} frames = {default_frames} frames): "
          f"{default_frames / rate:.0f} s = {default_frames / rate / 60:.1f} min")
    print(f"a call on the finished root (nothing to do): {1000 * up_to_date:.1f} ms "
          f"(best of {a.repeats})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
