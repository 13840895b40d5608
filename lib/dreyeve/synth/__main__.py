"""CLI: ``python -m dreyeve.synth --root DIR --runs 1,2,38 --frames 80 --scale 0.25 --seed 0``."""

from __future__ import annotations

import argparse
import time

from . import generate


def _runs(text: str) -> list[int]:
    if text == "all":
        return list(range(1, 75))
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-")
            out += list(range(int(a), int(b) + 1))
        elif part:
            out.append(int(part))
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m dreyeve.synth", description="Generate the synthetic DR(eye)VE world.")
    p.add_argument("--root", required=True, help="dataset root to write")
    p.add_argument("--runs", default="all", help="runs, e.g. 1,2,38 or 1-74 or all")
    p.add_argument("--frames", type=int, default=300, help="garmin frames per run")
    p.add_argument("--scale", type=float, default=0.25, help="resolution scale (1.0 = 1920x1080)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    t0 = time.time()
    root = generate(a.root, runs=_runs(a.runs), frames_per_run=a.frames, scale=a.scale, seed=a.seed,
                    workers=a.workers, progress=not a.no_progress)
    print(f"{root}: done in {time.time() - t0:.1f} s")


if __name__ == "__main__":
    main()
