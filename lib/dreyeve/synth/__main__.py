"""CLI: ``python -m dreyeve.synth --root DIR --runs 1,2,38 --frames 80 --scale 0.25 --seed 0``."""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

from ..data import TRUTH_DIR, parse_runs
from . import generate


def drop_other_runs(root: Path, runs: list[int]) -> list[int]:
    """Remove the run folders (and their truth) of ``root`` that are not in ``runs``."""
    dropped = []
    for folder in sorted(root.glob("[0-9][0-9]")) if root.is_dir() else []:
        if folder.is_dir() and int(folder.name) not in runs:
            shutil.rmtree(folder)
            shutil.rmtree(root / TRUTH_DIR / folder.name, ignore_errors=True)
            dropped.append(int(folder.name))
    if dropped:  # the root files are rewritten from the runs left
        (root / "subsequences.txt").unlink(missing_ok=True)
        print(f"{root}: removed runs {dropped} (not in this profile)", flush=True)
    return dropped


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m dreyeve.synth",
                                description="Generate the synthetic DR(eye)VE world.")
    p.add_argument("--root", required=True, help="dataset root to write")
    p.add_argument("--runs", default="all", help="runs, e.g. 1,2,38 or 1-74 or all")
    p.add_argument("--frames", type=int, default=300, help="garmin frames per run")
    p.add_argument("--scale", type=float, default=0.25, help="resolution scale (1.0 = 1920x1080)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=0, help="processes; 0: one per CPU core")
    p.add_argument("--replace-stale", action="store_true",
                   help="delete and regenerate a root made with other settings or generator, "
                        "and remove the runs not asked for")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    settings = dict(runs=parse_runs(a.runs), frames_per_run=a.frames, scale=a.scale, seed=a.seed,
                    workers=a.workers or None, progress=not a.no_progress)
    t0 = time.time()
    if a.replace_stale:  # a derived world holds exactly the runs asked for
        drop_other_runs(Path(a.root), settings["runs"])
    try:
        root = generate(a.root, **settings)
    except ValueError as exc:
        if not a.replace_stale:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"{exc}\n-> regenerating {a.root}", flush=True)
        shutil.rmtree(a.root)
        root = generate(a.root, **settings)
    print(f"{root}: done in {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
