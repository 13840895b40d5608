"""Speed of the segmentation sources, the flow and the clip caches they feed, the old paths beside
the new ones in the same run (run on demand).

    .venv/bin/python benchmarks/bench_segmentation.py [--root DIR] [--runs 2,7] [--frames 60]
        [--sizes 64,32] [--repeats 3] [--cache-runs 2] [--cache-rounds 2] [--workers 1]
        [--quality-step 4]

1. Without ``--root``, generates a small synthetic world into a temporary folder (``--runs``,
   ``--frames``, scale 0.25: the 480x270 roof camera of every profile).
2. Per frame, on that world's truth labels, best of ``--repeats`` passes over ``--frames-timed``
   frames, for each clip full size of ``--sizes``: the ``degraded`` source by the path first
   written (``tests/segmentation_reference.py``: the degradation at the roof resolution, one
   dense pass per step, the channels resized four at a time), by the library at the roof
   resolution (``working_scale=0``; the largest difference to the first path) and by the
   library at the clip size's working resolution (:mod:`dreyeve.preprocess.working`, what the
   caches use; its mean difference and argmax agreement with the roof path); the ``oracle``
   (the one-hot truth resized) by both paths.
3. The mIoU at each clip size of the reference path's and of the working resolution's maps
   (argmax), over every ``--quality-step``-th frame of every run of the world, against the
   truth labels resized to it by nearest neighbour and against the class holding the largest
   share of each clip pixel (the oracle's maps); also at strength 0 (no degradation: what the
   resizing alone loses).
4. The flow at each clip size: DIS at the roof resolution then resized (the old path) and at the
   working resolution, milliseconds per frame over the first ``--frames-timed`` frames of the
   first ``--cache-runs`` runs, and the end-point error (px of the roof video) of the new path's
   clip-size vectors against the old path's, and of both against the world's true motion
   field resized to the clip size (its exact pixels).
5. The clip caches of ``--cache-runs`` runs (every modality, full size the first of
   ``--sizes``) built from nothing into temporary data folders, in ``--workers`` processes: by
   the old path (the reference ``degraded`` source, flow at the roof resolution:
   ``ClipSpec(working_scale=0)``), by the library at the roof resolution, and by the library
   as the notebooks run it, in ``--cache-rounds`` alternating rounds; the best time per
   modality and the ratios (``--cache-runs 0``: skipped).

Prints milliseconds per frame, times, errors and old / new ratios. The machine is shared: read
the ratios, not the absolute times, and state the load (printed at the start and the end).
"""

from __future__ import annotations

import argparse
import os
import shutil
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
    p.add_argument("--quality-step", type=int, default=4,
                   help="every n-th frame of every run enters the mIoU (0: skipped)")
    p.add_argument("--cache-runs", type=int, default=2, help="runs whose clip caches are built")
    p.add_argument("--cache-rounds", type=int, default=2,
                   help="alternating rounds of the three cache builds (best kept per modality)")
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


def per_frame(labels, run: int, sizes: list[int], settings, repeats: int) -> None:
    """Section 2: milliseconds per frame of each path, and how far apart their maps are."""
    import numpy as np
    import segmentation_reference as reference

    from dreyeve.preprocess import segmentation as seg
    from dreyeve.preprocess.working import WORKING_SCALE, working_size

    frames = len(labels)

    def reference_path(out):
        return [reference.resize_probabilities(reference.degrade(f, settings, run=run, frame=i),
                                               out) for i, f in enumerate(labels)]

    def library_path(out, scale):
        working = working_size(labels.shape[1:], out, scale)
        return [seg.resize_probabilities(seg.degrade(seg.sample_labels(f, working), settings,
                                                     run=run, frame=i), out)
                for i, f in enumerate(labels)]

    print(f"\nper frame (best of {repeats} passes): old path / library at the roof resolution"
          f" / library at the working resolution ({WORKING_SCALE} x the clip size):")
    for size in sizes:
        out = (size, size)
        working = working_size(labels.shape[1:], out)
        old_maps, roof_maps = np.stack(reference_path(out)), np.stack(library_path(out, 0))
        new_maps = np.stack(library_path(out, WORKING_SCALE))
        worst = float(np.abs(roof_maps - old_maps).max())
        mean_change = float(np.abs(new_maps - old_maps).mean())
        agree = float((new_maps.argmax(axis=1) == old_maps.argmax(axis=1)).mean())
        old = best_ms_per_frame(lambda out=out: reference_path(out), frames, repeats)
        roof = best_ms_per_frame(lambda out=out: library_path(out, 0), frames, repeats)
        new = best_ms_per_frame(lambda out=out: library_path(out, WORKING_SCALE), frames,
                                repeats)
        print(f"  degraded at {size}x{size}: {old:6.1f} ms -> roof {roof:5.1f} ms ({old / roof:.1f}x;"
              f" largest difference {worst:.1e}) -> working {working[0]}x{working[1]} "
              f"{new:5.1f} ms ({old / new:.1f}x; mean difference {mean_change:.4f} per class, "
              f"argmax agreeing on {100 * agree:.1f}% of the pixels)")
        worst = max(float(np.abs(seg.one_hot_resized(f, out) - reference.resize_probabilities(
            reference.one_hot(f), out)).max()) for f in labels)
        old = best_ms_per_frame(lambda out=out: [reference.resize_probabilities(
            reference.one_hot(f), out) for f in labels], frames, repeats)
        new = best_ms_per_frame(lambda out=out: [seg.one_hot_resized(f, out) for f in labels],
                                frames, repeats)
        print(f"  oracle   at {size}x{size}: {old:6.1f} ms -> {new:5.1f} ms  "
              f"({old / new:.1f}x; largest difference {worst:.1e})")
    old = best_ms_per_frame(lambda: [reference.degrade(f, settings, run=run, frame=i)
                                     for i, f in enumerate(labels)], frames, repeats)
    new = best_ms_per_frame(lambda: [seg.degrade(f, settings, run=run, frame=i)
                                     for i, f in enumerate(labels)], frames, repeats)
    print(f"  degradation alone at {labels.shape[1]}x{labels.shape[2]}: {old:.1f} ms -> "
          f"{new:.1f} ms ({old / new:.1f}x)")


def quality(root, runs, sizes: list[int], settings, step: int) -> None:
    """Section 3: the mIoU at each clip size of the old and the new maps, against two truths."""
    import numpy as np
    import segmentation_reference as reference

    from dreyeve.data import truth
    from dreyeve.preprocess import segmentation as seg
    from dreyeve.preprocess.working import WORKING_SCALE

    print(f"\nmIoU against the truth at the clip size (every {step}th frame of runs "
          f"{', '.join(f'{r:02d}' for r in runs)}): the truth resized by nearest neighbour, "
          f"and the class with the largest share of each clip pixel (the oracle's maps); at "
          f"strength 0 what the resizing alone costs")
    for size in sizes:
        out = (size, size)
        nearest, majority, labels_of = [], [], []
        for run in runs:
            labels = truth.load_labels(root, run)
            frames = list(range(0, len(labels), step))
            nearest.extend(seg.resize_labels(labels[f], out) for f in frames)
            majority.extend(seg.one_hot_resized(labels[f], out).argmax(axis=0) for f in frames)
            labels_of.append((run, labels, frames))
        nearest, majority = np.stack(nearest), np.stack(majority)
        for name, degradation in (("", settings),
                                  (" strength 0", seg.Degradation(seed=settings.seed,
                                                                  strength=0.0))):
            source = seg.DegradedSource(root, degradation, working_scale=WORKING_SCALE)
            old = np.stack([reference.resize_probabilities(reference.degrade(
                labels[f], degradation, run=run, frame=f), out).argmax(axis=0)
                for run, labels, frames in labels_of for f in frames])
            new = np.concatenate([source.probabilities(run, frames, out).argmax(axis=1)
                                  for run, _, frames in labels_of])
            parts = [f"{truth_name} old {seg.miou(old, true)[0]:.4f}, new "
                     f"{seg.miou(new, true)[0]:.4f}"
                     for truth_name, true in (("nearest", nearest), ("largest share", majority))]
            print(f"  {size}x{size}{name}: {'; '.join(parts)} ({len(old)} frames)")


def flow_section(dataset, runs, sizes: list[int], frames_timed: int) -> None:
    """Section 4: the flow at the roof and at the working resolution, time and end-point error."""
    import cv2
    import numpy as np

    from dreyeve import data
    from dreyeve.data import truth
    from dreyeve.preprocess import flow as F
    from dreyeve.preprocess.working import working_size

    print(f"\nflow at the clip size (DIS {F.FlowParams().dis_preset}; px of the roof video):")
    for size in sizes:
        out = (size, size)
        times = {"old": 0.0, "new": 0.0}
        vectors: dict[str, list] = {"old": [], "new": []}
        true_errors: dict[str, list] = {"old": [], "new": []}
        counted = 0
        for number in runs:
            run = dataset.run(number)
            video = run.video(data.GARMIN_VIDEO)
            native = (video.height, video.width)
            scale = np.array([video.width / size, video.height / size], np.float32)
            frames = list(range(1, min(run.n_frames, frames_timed + 1)))
            try:
                fields = truth.load_true_flow(dataset.root, number)
            except FileNotFoundError:
                fields = None
            truth_frames = [] if fields is None else [int(f) for f in fields["frames"]]
            for label, working in (("old", native), ("new", working_size(native, out))):
                start = time.perf_counter()
                got = F.run_flow(run, out, frames=frames, working=working) * scale
                times[label] += time.perf_counter() - start
                vectors[label].append(got)
                for k, frame in enumerate(truth_frames):
                    estimate = F.run_flow(run, out, frames=[frame], working=working)[0] * scale
                    exact = fields["valid"][k]
                    true = np.where(exact[..., None], fields["flow"][k].astype(np.float32), 0)
                    true = F.resize_flow(true, out) * scale
                    valid = cv2.resize(exact.astype(np.float32), out,
                                       interpolation=cv2.INTER_AREA) > 0.999
                    true_errors[label].append(F.endpoint_error(estimate, true)[valid])
            counted += len(frames)
            run.close()
        old, new = np.concatenate(vectors["old"]), np.concatenate(vectors["new"])
        error = F.endpoint_error(new, old)
        magnitude = np.linalg.norm(old, axis=-1)
        working = working_size(native, out)
        print(f"  {size}x{size}: roof {1000 * times['old'] / counted:5.1f} ms -> working "
              f"{working[0]}x{working[1]} {1000 * times['new'] / counted:5.1f} ms per frame "
              f"({times['old'] / times['new']:.1f}x); new against old: EPE median "
              f"{np.median(error):.2f}, mean {error.mean():.2f}, 95th percentile "
              f"{np.percentile(error, 95):.2f} (the old vectors' median magnitude "
              f"{np.median(magnitude):.2f}, mean {magnitude.mean():.2f}; {counted} frames)")
        if true_errors["old"]:
            parts = [f"{label} median {np.median(np.concatenate(e)):.2f}, mean "
                     f"{np.concatenate(e).mean():.2f}" for label, e in true_errors.items()]
            print(f"    against the true motion field ({len(true_errors['old'])} frames): "
                  f"{'; '.join(parts)}")


_CACHE_BUILD = """
import sys, time, json
sys.path.insert(0, {tests!r})
from dataclasses import replace
from dreyeve import data
from dreyeve.preprocess import clips
from dreyeve.preprocess import segmentation as seg
from bench_segmentation import ReferenceDegraded
spec = clips.ClipSpec(full_size={full}, precrop_size={full}, stream_size={stream},
                      segmentation_source='degraded', seed={seed}, working_scale={scale})
root = {root!r}
source = (ReferenceDegraded(root, seg.Degradation(seed={seed})) if {reference}
          else clips.default_segmentation(data.open_dataset(root), spec))
# every path computes its keys' code and source versions before the timing
source.version, clips.cache_code_version()
out = {{}}
for modalities in (('rgb',), ('rgb', 'flow'), ('rgb', 'flow', 'seg')):
    s = replace(spec, modalities=modalities)
    t = time.perf_counter()
    clips.build_caches(root, s, {runs!r}, workers={workers},
                       segmentation=source if 'seg' in modalities else None)
    out[modalities[-1]] = time.perf_counter() - t
print(json.dumps(out))
"""


def caches(root, runs, full: int, args, scratch_dir) -> None:
    """Section 5: the clip caches built from nothing by each path."""
    import json

    from dreyeve.preprocess.working import WORKING_SCALE

    print(f"\nclip caches of {len(runs)} run(s), full size {full}, {args.workers} process(es):")
    paths = {"old": (True, 0), "roof": (False, 0), "new": (False, WORKING_SCALE)}
    times: dict[str, dict[str, float]] = {}
    for round_ in range(max(args.cache_rounds, 1)):
        for label, (reference, scale) in paths.items():
            folder = scratch_dir / f"caches-{label}-{round_}"  # every build from nothing
            env = dict(os.environ, DREYEVE_DATA_DIR=str(folder))
            code = _CACHE_BUILD.format(tests=str(HERE.parent / "tests"), full=full,
                                       stream=full // 2, seed=args.seed, scale=scale,
                                       root=str(root), reference=reference, runs=list(runs),
                                       workers=args.workers)
            result = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                    capture_output=True, text=True, cwd=HERE)
            measured = json.loads(result.stdout.strip().splitlines()[-1])
            best = times.setdefault(label, measured)
            for modality, seconds in measured.items():
                best[modality] = min(best[modality], seconds)
            shutil.rmtree(folder, ignore_errors=True)
    print(f"  (best of {max(args.cache_rounds, 1)} alternating round(s) per modality; old: the "
          f"reference degradation and the flow at the roof resolution; roof: the library at "
          f"the roof resolution; new: the library at the working resolution)")
    for modality in ("rgb", "flow", "seg"):
        old, roof, new = (times[k][modality] for k in ("old", "roof", "new"))
        note = " (target included)" if modality == "rgb" else ""
        print(f"  {modality:5s}{note:20s} old {old:6.1f} s  roof {roof:6.1f} s  new {new:6.1f} s"
              f"  ({old / new:.1f}x)")
    old, roof, new = (sum(times[k].values()) for k in ("old", "roof", "new"))
    print(f"  all modalities:            old {old:6.1f} s  roof {roof:6.1f} s  new {new:6.1f} s"
          f"  ({old / new:.1f}x; roof / new {roof / new:.1f}x)")


def main(argv=None) -> int:
    args = parse_args(argv)
    scratch = tempfile.TemporaryDirectory(prefix="bench_segmentation_")
    scratch_dir = Path(scratch.name)
    os.environ["DREYEVE_DATA_DIR"] = str(scratch_dir / "data-new")  # before dreyeve.paths
    from dreyeve import data
    from dreyeve.data import truth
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
    sizes = [int(s) for s in args.sizes.split(",") if s]
    settings = seg.Degradation(seed=args.seed)
    print(f"truth labels of run {run:02d}: {len(labels)} frames of {labels.shape[1:]} "
          f"(height, width)")
    per_frame(labels, run, sizes, settings, args.repeats)
    if args.quality_step > 0:
        quality(root, dataset.runs, sizes, settings, args.quality_step)
    cache_runs = dataset.runs[:max(args.cache_runs, 1)]
    flow_section(dataset, cache_runs, sizes, args.frames_timed)
    if args.cache_runs >= 1:
        caches(root, dataset.runs[:args.cache_runs], sizes[0], args, scratch_dir)
    print(f"\nload average at the end: {load()}")
    scratch.cleanup()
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
