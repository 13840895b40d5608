"""Speed of the segmentation sources and of the clip caches they feed, the old path beside the new
one in the same run (run on demand).

    .venv/bin/python benchmarks/bench_segmentation.py [--root DIR] [--runs 2,7] [--frames 60]
        [--sizes 64,32] [--repeats 3] [--cache-runs 2] [--workers 1]

1. Without ``--root``, generates a small synthetic world into a temporary folder (``--runs``,
   ``--frames``, scale 0.25: the 480x270 roof camera of every profile).
2. Per frame, on that world's truth labels, best of ``--repeats`` passes over ``--frames-timed``
   frames: the ``degraded`` source (degradation at the roof resolution, then the resize to each
   clip size of ``--sizes``) and the ``oracle`` source (the one-hot truth resized), each by the
   path first written (``tests/segmentation_reference.py``: one dense pass per step, the
   channels resized four at a time) and by the library's (the sources' paths); the largest
   difference between them.
3. The clip caches of ``--cache-runs`` runs (every modality, full size the first of
   ``--sizes``) built from nothing with each path's ``degraded`` source, into two temporary
   data folders, in ``--workers`` processes; the time per modality and the ratio
   (``--cache-runs 0``: skipped).

Prints milliseconds per frame, times and old / new ratios. The machine is shared: read the
ratios, not the absolute times, and state the load (printed at the start and the end).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))  # the reference implementation


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", help="dataset root (default: generate a small synthetic world)")
    p.add_argument("--runs", default="2,7", help="runs of the generated world")
    p.add_argument("--frames", type=int, default=60, help="frames per run of the generated world")
    p.add_argument("--frames-timed", type=int, default=20, help="frames per timed pass")
    p.add_argument("--sizes", default="64,32", help="clip full sizes (px) the maps are resized to")
    p.add_argument("--repeats", type=int, default=3, help="timed passes (best kept)")
    p.add_argument("--cache-runs", type=int, default=2, help="runs whose clip caches are built")
    p.add_argument("--workers", type=int, default=1, help="processes building the caches")
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args(argv)


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def best_ms_per_frame(fn, frames: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return 1000 * best / frames


def main(argv=None) -> int:
    args = parse_args(argv)
    scratch = tempfile.TemporaryDirectory(prefix="bench_segmentation_")
    scratch_dir = Path(scratch.name)
    os.environ["DREYEVE_DATA_DIR"] = str(scratch_dir / "data-new")  # before dreyeve.paths
    import numpy as np
    import segmentation_reference as reference

    from dreyeve import data
    from dreyeve.data import truth
    from dreyeve.preprocess import clips
    from dreyeve.preprocess import segmentation as seg

    print(f"cpus: {os.cpu_count()}  load average at the start: {load()}")
    if args.root:
        root = Path(args.root).resolve()
    else:
        root = scratch_dir / "world"
        subprocess.run([sys.executable, "-m", "dreyeve.synth", "--root", str(root), "--runs",
                        args.runs, "--frames", str(args.frames), "--scale", "0.25", "--seed",
                        str(args.seed), "--no-progress"], check=True)
    dataset = data.open_dataset(root)
    run = dataset.runs[0]
    labels = truth.load_labels(root, run)[:args.frames_timed]
    frames = len(labels)
    sizes = [int(s) for s in args.sizes.split(",") if s]
    settings = seg.Degradation(seed=args.seed)
    print(f"truth labels of run {run:02d}: {frames} frames of {labels.shape[1:]} (height, width)")

    print(f"\nper frame (best of {args.repeats} passes), old path / new path:")
    for size in sizes:
        out = (size, size)
        worst = max(float(np.abs(seg.resize_probabilities(
            seg.degrade(f, settings, run=run, frame=i), out) - reference.resize_probabilities(
            reference.degrade(f, settings, run=run, frame=i), out)).max())
            for i, f in enumerate(labels))
        old = best_ms_per_frame(lambda out=out: [reference.resize_probabilities(
            reference.degrade(f, settings, run=run, frame=i), out)
            for i, f in enumerate(labels)], frames, args.repeats)
        new = best_ms_per_frame(lambda out=out: [seg.resize_probabilities(
            seg.degrade(f, settings, run=run, frame=i), out)
            for i, f in enumerate(labels)], frames, args.repeats)
        print(f"  degraded at {size}x{size}: {old:7.1f} ms -> {new:6.1f} ms  "
              f"({old / new:.1f}x; largest difference {worst:.1e})")
        worst = max(float(np.abs(seg.one_hot_resized(f, out) - reference.resize_probabilities(
            reference.one_hot(f), out)).max()) for f in labels)
        old = best_ms_per_frame(lambda out=out: [reference.resize_probabilities(
            reference.one_hot(f), out) for f in labels], frames, args.repeats)
        new = best_ms_per_frame(lambda out=out: [seg.one_hot_resized(f, out) for f in labels],
                                frames, args.repeats)
        print(f"  oracle   at {size}x{size}: {old:7.1f} ms -> {new:6.1f} ms  "
              f"({old / new:.1f}x; largest difference {worst:.1e})")
    degrade_only_old = best_ms_per_frame(lambda: [reference.degrade(f, settings, run=run,
                                                                    frame=i)
                                                  for i, f in enumerate(labels)],
                                         frames, args.repeats)
    degrade_only_new = best_ms_per_frame(lambda: [seg.degrade(f, settings, run=run, frame=i)
                                                  for i, f in enumerate(labels)],
                                         frames, args.repeats)
    print(f"  degradation alone at {labels.shape[1]}x{labels.shape[2]}: "
          f"{degrade_only_old:.1f} ms -> {degrade_only_new:.1f} ms "
          f"({degrade_only_old / degrade_only_new:.1f}x)")

    if args.cache_runs < 1:
        print(f"\nload average at the end: {load()}")
        return 0
    print(f"\nclip caches of {args.cache_runs} run(s), full size {sizes[0]}, "
          f"{args.workers} process(es):")
    spec = clips.ClipSpec(full_size=sizes[0], precrop_size=sizes[0], stream_size=sizes[0] // 2,
                          segmentation_source="degraded", seed=args.seed)
    runs = dataset.runs[:args.cache_runs]
    times = {}
    for label, folder in (("old", "data-old"), ("new", "data-new")):
        env = dict(os.environ, DREYEVE_DATA_DIR=str(scratch_dir / folder))
        code = (f"import sys, time, json; sys.path.insert(0, {str(HERE.parent / 'tests')!r})\n"
                f"from dreyeve.preprocess import clips\n"
                f"from dreyeve.preprocess import segmentation as seg\n"
                f"from dataclasses import replace\n"
                f"import segmentation_reference as reference\n"
                f"from bench_segmentation import ReferenceDegraded\n"
                f"spec = clips.ClipSpec(full_size={spec.full_size}, "
                f"precrop_size={spec.precrop_size}, stream_size={spec.stream_size}, "
                f"segmentation_source='degraded', seed={args.seed})\n"
                f"root = {str(root)!r}\n"
                f"source = (ReferenceDegraded(root, seg.Degradation(seed={args.seed})) "
                f"if {label!r} == 'old' else None)\n"
                f"out = {{}}\n"
                f"for modalities in (('rgb',), ('rgb', 'flow'), ('rgb', 'flow', 'seg')):\n"
                f"    s = replace(spec, modalities=modalities)\n"
                f"    t = time.perf_counter()\n"
                f"    clips.build_caches(root, s, {list(runs)!r}, workers={args.workers}, "
                f"segmentation=source if 'seg' in modalities else None)\n"
                f"    out[modalities[-1]] = time.perf_counter() - t\n"
                f"print(json.dumps(out))\n")
        result = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                capture_output=True, text=True, cwd=HERE)
        times[label] = __import__("json").loads(result.stdout.strip().splitlines()[-1])
    for modality in ("rgb", "flow", "seg"):
        old, new = times["old"][modality], times["new"][modality]
        note = " (target included)" if modality == "rgb" else ""
        print(f"  {modality:5s}{note:20s} old {old:6.1f} s  new {new:6.1f} s  ({old / new:.1f}x)")
    old_total, new_total = sum(times["old"].values()), sum(times["new"].values())
    print(f"  all modalities:            old {old_total:6.1f} s  new {new_total:6.1f} s  "
          f"({old_total / new_total:.1f}x)")
    print(f"\nload average at the end: {load()}")
    return 0


class ReferenceDegraded:
    """The ``degraded`` source by the path first written: the reference degradation and
    resize (for the cache build of the old path; name and version its own)."""

    name = "degraded"

    def __init__(self, root, settings):
        from dreyeve.preprocess import segmentation as seg

        self.library = seg.DegradedSource(root, settings)
        self.settings = settings
        self.version = "reference-" + self.library.version

    def probabilities(self, run, frames, size):
        import numpy as np
        import segmentation_reference as reference

        from dreyeve.preprocess.segmentation import run_number

        number = run_number(run)
        frames = [int(f) for f in frames]
        labels = self.library.oracle.truth_labels(number, frames)
        return np.stack([reference.resize_probabilities(
            reference.degrade(f, self.settings, run=number, frame=frame), size)
            for frame, f in zip(frames, labels, strict=True)])

    def labels(self, run, frames, size):
        return self.probabilities(run, frames, size).argmax(axis=1).astype("uint8")


if __name__ == "__main__":
    sys.exit(main())
