"""Each parallel stage's speed-up from 1 to 2 workers, and Amdahl's projection to 8, 16 and 74
workers (issue 32, item 4; run on demand).

    .venv/bin/python benchmarks/bench_workers.py [--runs 2,7,39,48] [--frames 80]
        [--repeats 2] [--stages registration,clip_caches,...]

Every stage below runs on the one parallel backend (:mod:`dreyeve.study.parallel`, one task per
run or per chunk). Each is timed on the same small workload with 1 worker and with 2 workers, in
the same run, best of ``--repeats``:

1. a small synthetic world is generated once into a temporary folder (``--runs``, ``--frames``,
   scale 0.25: the 480x270 roof camera of every profile); it is the input of every stage but
   the generator's own;
2. each (stage, worker count) runs in its own Python process, with the libraries on one thread
   (:data:`dreyeve.study.parallel.THREAD_ENV`: 1 worker is one core, 2 workers two cores); with
   2 workers the local cluster is started and the stage's modules imported on its workers
   before the clock starts (printed apart as the cluster's start: a notebook pays it once, for
   all its maps); then one untimed call warms every process up (the first use of readers,
   encoders and lookup tables in each worker; its time at 2 workers is printed apart as
   ``cold``), and the calls timed after it are the stage's steady state;
3. every timed call gets a fresh data folder (``paths.DATA_DIR``: a copy of what the untimed
   setup cached, the stage's inputs, as a notebook's earlier cells leave them) and fresh output
   folders, so nothing the stage makes is served from a cache.

Per stage it prints the seconds at 1 and 2 workers, the CPU seconds they took (this process's
and its workers': unlike the wall clock, not inflated by other jobs on the machine, so a
2-worker total above the 1-worker one is the cost of spreading the work), the speed-up S(2),
the serial fraction f it
implies by Amdahl's law, S(2) = 1 / (f + (1 - f) / 2), and the speed-up projected at 8, 16 and
74 workers: the parallel part divided as notebook 02's release projection divides the release
(:func:`dreyeve.fixmaps.projection.release_projection`: one task per run, ``ceil(74 / N)``
rounds of the 74 runs), the serial part not divided
(:func:`dreyeve.study.performance.projected_speedup`). The last line holds the figures as JSON
for ``docs/performance.md`` (:mod:`dreyeve.study.performance`).

Stages (each its own function below; the notebook whose manifest entry holds it in brackets):
the world generator (the runner, before 00), registration (02), the clip caches (05-08), the
bottom-up cue maps (08), the expected maps (09), the stimulus clips (10), Chapter 4's object
world (11: its models and their renders, two maps, grouped) and traffic sequences (11). Not
timed: notebook 02's truth validation (``truth_checks.validate`` maps with one worker per core
and takes no worker count) and the bird's-eye pairs' parts (13).

The machine is shared: read the ratios, not the absolute times, and state the load (printed at
the start and the end). A loaded machine gives pessimistic speed-ups: the machine check, at the
start and the end, runs two pure CPU tasks on two processes against one, the most any S(2) can
be right then (2.00 on two free cores).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve()

#: Worker counts timed (the serial fraction comes from these two).
TIMED_WORKERS = (1, 2)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", default="2,7,39,48",
                   help="runs of the generated world (two train, two test: the stages that read "
                        "test runs get two tasks)")
    p.add_argument("--frames", type=int, default=80, help="frames per run of the generated world")
    p.add_argument("--generator-frames", type=int, default=40,
                   help="frames per run of the generator stage's own two runs")
    p.add_argument("--stimulus-clips", type=int, default=4, help="clips of the stimulus stage")
    p.add_argument("--expected-draws", type=int, default=16, help="draws of the expected maps")
    p.add_argument("--vehicle-models", type=int, default=4, help="vehicle models per family")
    p.add_argument("--repeats", type=int, default=2, help="timed calls per (stage, workers); "
                                                          "the best is kept")
    p.add_argument("--stages", default="", help="comma-separated stage names (default: all)")
    p.add_argument("--seed", type=int, default=0)
    # internal: one (stage, workers) measurement in this process
    p.add_argument("--child", default="", help=argparse.SUPPRESS)
    p.add_argument("--workers", type=int, default=1, help=argparse.SUPPRESS)
    p.add_argument("--root", default="", help=argparse.SUPPRESS)
    p.add_argument("--scratch", default="", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def _burn(count: int) -> int:
    """Pure-Python CPU work, no memory or I/O (the machine check's task)."""
    total = 0
    for i in range(count):
        total += i
    return total


def machine_check(count: int = 10_000_000) -> float:
    """What two processes get from this machine now: the throughput of two equal CPU tasks on
    two spawned processes over one task's in this one (2.0 on two free cores; 1.0 when the
    machine gives this job one core's worth, whatever the worker count)."""
    import multiprocessing

    start = time.perf_counter()
    _burn(count)
    one = time.perf_counter() - start
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_burn, [count // 100] * 2)  # the pool started and warm
        start = time.perf_counter()
        pool.map(_burn, [count] * 2)
        two = time.perf_counter() - start
    return 2 * one / two


@dataclass(frozen=True)
class Context:
    """What a stage's setup reads: the generated world and the sample sizes."""

    root: Path
    args: argparse.Namespace

    @property
    def runs(self) -> list[int]:
        return [int(r) for r in self.args.runs.split(",") if r]


# --------------------------------------------------------------------------------------------
# the stages: each returns (modules its workers import, tasks, the timed call), after an untimed
# setup. The timed call gets the repeat's own fresh scratch folder.


def stage_world_generator(ctx: Context):
    """``dreyeve.synth.generate``: two runs of ``--generator-frames`` frames, one task per run,
    into a fresh root."""
    from dreyeve import synth

    runs = ctx.runs[:2]
    frames = ctx.args.generator_frames

    def call(workers: int, scratch: Path) -> None:
        synth.generate(scratch / "world", runs=runs, frames_per_run=frames, scale=0.25,
                       seed=ctx.args.seed, workers=workers, progress=False)

    return ["dreyeve.synth"], f"{len(runs)} runs x {frames} frames", call


def stage_registration(ctx: Context):
    """Notebook 02's registration (``pipeline.register_dataset``, the profiles' registration
    keys of base.yaml), two runs, one task per run."""
    from dreyeve import data
    from dreyeve.fixmaps import pipeline

    dataset = data.open_dataset(ctx.root)
    runs = ctx.runs[:2]
    params = pipeline.profile_gaze_params(True, 500, 190)

    def call(workers: int, scratch: Path) -> None:
        done = pipeline.register_dataset(dataset, runs, params, workers=workers, progress=False)
        assert sorted(done) == sorted(runs), done

    return ["dreyeve.fixmaps.pipeline"], f"{len(runs)} runs x {ctx.args.frames} frames", call


def stage_clip_caches(ctx: Context):
    """The clip caches (``clips.build_caches``: rgb, flow and degraded segmentation at the
    default profile's sides 64/64/32), two runs, one task per run."""
    from dreyeve.preprocess import clips

    runs = ctx.runs[:2]
    spec = clips.ClipSpec(full_size=64, precrop_size=64, stream_size=32,
                          segmentation_source="degraded", seed=ctx.args.seed)

    def call(workers: int, scratch: Path) -> None:
        report = clips.build_caches(ctx.root, spec, runs, workers=workers)
        assert all(set(r.values()) == {"built"} for r in report.values()), report

    return ["dreyeve.preprocess.clips"], f"{len(runs)} runs x {ctx.args.frames} frames", call


def stage_cue_maps(ctx: Context):
    """Notebook 08's bottom-up cue maps (``bottom_up.build_cue_maps``, DIS flow), the world's
    test runs at the protocol's frames, one task per run."""
    from dreyeve import data
    from dreyeve.competitors import bottom_up
    from dreyeve.evaluation.protocol import Protocol
    from dreyeve.preprocess.flow import FlowParams

    dataset = data.open_dataset(ctx.root)
    protocol = Protocol()
    runs = protocol.select_runs(dataset)

    def call(workers: int, scratch: Path) -> None:
        done = bottom_up.build_cue_maps(dataset, FlowParams(), protocol=protocol,
                                        workers=workers)
        assert done == sorted(runs), done

    frames = len(protocol.frames(ctx.args.frames))
    return ["dreyeve.competitors.bottom_up"], f"{len(runs)} test runs x {frames} frames", call


def stage_expected_maps(ctx: Context):
    """Notebook 09's expected maps (``synth.write_expected_maps``, ``--expected-draws`` draws),
    the world's test runs, one task per run; their files (in the world's ``_truth/``) are
    removed before each call."""
    from dreyeve import data, synth
    from dreyeve.data.truth import expected_maps_path
    from dreyeve.evaluation.protocol import Protocol

    dataset = data.open_dataset(ctx.root)
    protocol = Protocol()
    runs = protocol.select_runs(dataset)
    draws = ctx.args.expected_draws

    def call(workers: int, scratch: Path) -> None:
        for run in runs:
            expected_maps_path(ctx.root, run).unlink(missing_ok=True)
        table = synth.write_expected_maps(ctx.root, runs, draws=draws,
                                          first_frame=protocol.first_frame, step=protocol.step,
                                          workers=workers, progress=False)
        assert table["computed"].all(), table

    return ["dreyeve.synth.expected"], f"{len(runs)} test runs, {draws} draws", call


def stage_stimulus_clips(ctx: Context):
    """Notebook 10's stimulus clips (``stimuli.make_stimuli``: foveated and encoded, VP8 at
    270x480), ``--stimulus-clips`` clips of 24 frames, one task per clip; the prediction is the
    centred Gaussian stand-in and the central baseline the mean training map (made before the
    clock starts)."""
    from dreyeve import data
    from dreyeve.foveation import stimuli

    dataset = data.open_dataset(ctx.root)
    params = {"stimulus_clips": ctx.args.stimulus_clips, "stimulus_clip_frames": 24,
              "stimulus_height": 270, "stimulus_width": 480, "stimulus_codec": "vp8",
              "stimulus_map_step": 1, "stimulus_prediction": "gaussian",
              "seed": ctx.args.seed, "gaussian_sigma_frac": 0.25, "mean_map_step": 5}
    settings = stimuli.settings_from_params(params)
    prediction, central = stimuli.profile_predictors(dataset, params, progress=False)

    def call(workers: int, scratch: Path) -> None:
        made = stimuli.make_stimuli(dataset, settings, prediction=prediction, central=central,
                                    workers=workers, progress=False, folder=scratch / "stimuli")
        assert len(made.manifest) == settings.clips, len(made.manifest)

    return (["dreyeve.foveation.stimuli"], f"{settings.clips} clips x 24 frames at 270x480",
            call)


def _vehicle_models(ctx: Context):
    from vehicles.meshes import ModelSettings, Tessellation

    return ModelSettings(per_family=ctx.args.vehicle_models, seed=ctx.args.seed,
                         tessellation=Tessellation())


def stage_vehicle_world(ctx: Context):
    """Chapter 4's object world (notebook 11, ``build_world``: the models' map and the renders'
    map, grouped), ``--vehicle-models`` models per family, the ci profile's rigs (2 views of
    64 px, one turntable elevation); chunks of models, two per worker."""
    from vehicles.scenes.world import GridRig, TurntableRig, WorldSettings, build_world

    settings = WorldSettings(
        models=_vehicle_models(ctx),
        grid=GridRig(views_per_model=2, image_size=64, focal_px=35.0 * 64 / 32.0),
        turntable=TurntableRig(elevations_deg=(10.0,), distance_factors=(3.0,), image_size=64,
                               focal_px=300.0 * 64 / 128.0))

    def call(workers: int, scratch: Path) -> None:
        world = build_world(settings, workers=workers, progress=False)
        assert len(world.models) == 3 * ctx.args.vehicle_models, len(world.models)

    return (["vehicles.scenes.world"], f"{3 * ctx.args.vehicle_models} models, 2 views + "
            "12 turntable views of 64 px each", call)


def stage_traffic_sequences(ctx: Context):
    """Chapter 4's traffic sequences (notebook 11, ``traffic_world``): 2 locations x 2 cameras
    of 8 frames at 320x180, one task per sequence."""
    from vehicles.scenes.traffic import TrafficSettings
    from vehicles.scenes.world import traffic_world

    settings = TrafficSettings(models=_vehicle_models(ctx), locations=2, cameras_per_location=2,
                               fleet=2, distractors_per_location=1, frames=8, width=320,
                               height=180, focal_px=0.8 * 320, seed=ctx.args.seed)

    def call(workers: int, scratch: Path) -> None:
        root, identities = traffic_world(settings, workers=workers)
        assert len(identities), root

    return ["vehicles.scenes.traffic"], "4 sequences x 8 frames at 320x180", call


#: name -> (stage function, chapter, notebook whose manifest entry holds the stage ("": none)).
STAGES = {
    "world_generator": (stage_world_generator, 3, ""),
    "registration": (stage_registration, 3, "02_fixation_maps"),
    "clip_caches": (stage_clip_caches, 3, "07_multibranch"),
    "cue_maps": (stage_cue_maps, 3, "08_competitors_and_ablation"),
    "expected_maps": (stage_expected_maps, 3, "09_model_analysis"),
    "stimulus_clips": (stage_stimulus_clips, 3, "10_perceptual_experiment"),
    "vehicle_world": (stage_vehicle_world, 4, "11_vehicle_world"),
    "traffic_sequences": (stage_traffic_sequences, 4, "11_vehicle_world"),
}


# --------------------------------------------------------------------------------------------
# one measurement, in its own process


def _import_modules(names: list[str]) -> None:
    """Run on every worker before the clock starts: the stage's imports."""
    import importlib

    for name in names:
        importlib.import_module(name)


def child(args: argparse.Namespace) -> int:
    from dreyeve import paths
    from dreyeve.study import parallel

    parallel.limit_library_threads()
    fn = STAGES[args.child][0]
    scratch = Path(args.scratch)
    paths.DATA_DIR = scratch / "data-setup"
    os.environ["DREYEVE_DATA_DIR"] = str(paths.DATA_DIR)
    modules, sample, call = fn(Context(Path(args.root), args))
    cluster_s = 0.0
    if args.workers > 1:
        start = time.perf_counter()
        client = parallel.client(args.workers, announce=False)
        client.wait_for_workers(args.workers)
        client.run(_import_modules, modules)
        cluster_s = time.perf_counter() - start
    else:
        client = None

    def cpu_seconds() -> float:  # this process's and, with a cluster, its workers' CPU time
        workers_cpu = sum(client.run(time.process_time).values()) if client is not None else 0.0
        return time.process_time() + workers_cpu

    setup_data = paths.DATA_DIR
    times, cpu = [], []
    for repeat in range(args.repeats + 1):  # call 0 warms up: the first use in each process
        folder = scratch / f"repeat-{repeat}"
        paths.DATA_DIR = folder / "data"
        if setup_data.is_dir():  # what the setup cached (the stage's inputs), never its output
            shutil.copytree(setup_data, paths.DATA_DIR)
        os.environ["DREYEVE_DATA_DIR"] = str(paths.DATA_DIR)
        cpu_start = cpu_seconds()
        start = time.perf_counter()
        call(args.workers, folder)
        times.append(time.perf_counter() - start)
        cpu.append(cpu_seconds() - cpu_start)
        shutil.rmtree(folder, ignore_errors=True)
    best = 1 + min(range(args.repeats), key=lambda i: times[1 + i])
    print(json.dumps({"times": times[1:], "cpu_s": cpu[best], "cold_s": times[0],
                      "cluster_s": cluster_s,
                      "sample": sample}))
    return 0


def measure(name: str, workers: int, root: Path, scratch: Path, args) -> dict:
    """One (stage, workers) measurement in a fresh process; its JSON line."""
    from dreyeve.study.parallel import THREAD_ENV

    folder = scratch / f"{name}-{workers}"
    folder.mkdir(parents=True)
    command = [sys.executable, str(HERE), "--child", name, "--workers", str(workers),
               "--root", str(root), "--scratch", str(folder), "--repeats", str(args.repeats),
               "--runs", args.runs, "--frames", str(args.frames),
               "--generator-frames", str(args.generator_frames),
               "--stimulus-clips", str(args.stimulus_clips),
               "--expected-draws", str(args.expected_draws),
               "--vehicle-models", str(args.vehicle_models), "--seed", str(args.seed)]
    env = dict(os.environ, **THREAD_ENV)
    result = subprocess.run(command, env=env, capture_output=True, text=True)
    if result.returncode != 0:
        sys.stderr.write(result.stdout + result.stderr)
        raise RuntimeError(f"{HERE.name}: stage {name} with {workers} worker(s) failed "
                           f"(exit {result.returncode})")
    shutil.rmtree(folder, ignore_errors=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def release_shares(workers: tuple[int, ...]) -> dict[int, float]:
    """The parallel part's time at N workers over its time at 1, as notebook 02's release
    projection counts it (one unit cost through
    :func:`dreyeve.fixmaps.projection.release_projection`: ``ceil(74 / N) / 74``)."""
    import pandas as pd

    from dreyeve.fixmaps.projection import release_projection

    unit = pd.DataFrame({"seconds_per_frame": [1.0], "bytes_per_frame": [0.0],
                         "product": [""]}, index=pd.Index(["unit"], name="stage"))
    table = release_projection(unit, workers=workers, machine_cores=1)
    one = float(table.at["unit", "hours_1_machine"])
    return {n: float(table.at["unit", f"hours_{n}_workers"]) / one for n in workers}


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.child:
        return child(args)
    from dreyeve.fixmaps.projection import RELEASE_RUNS
    from dreyeve.study import performance

    names = [s for s in args.stages.split(",") if s] or list(STAGES)
    unknown = sorted(set(names) - set(STAGES))
    if unknown:
        raise SystemExit(f"{HERE.name}: unknown stage(s) {unknown}; choose from {list(STAGES)}")
    projected = performance.PROJECTED_WORKERS
    shares = release_shares(projected)
    check_start = machine_check()
    print(f"cpus: {os.cpu_count()}  load average at the start: {load()}")
    print(f"machine check: two CPU tasks on 2 processes ran {check_start:.2f}x one task's "
          "throughput (2.00 on two free cores; no stage's S(2) can exceed it)")
    print(f"timed: {', '.join(map(str, TIMED_WORKERS))} worker(s), one thread each, best of "
          f"{args.repeats}; projection to {', '.join(map(str, projected))} workers over the "
          f"release's {RELEASE_RUNS} runs (parallel share at N = ceil({RELEASE_RUNS} / N) / "
          f"{RELEASE_RUNS})")
    scratch_holder = tempfile.TemporaryDirectory(prefix="bench_workers_")
    scratch = Path(scratch_holder.name)
    root = scratch / "world"
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dreyeve.synth", "--root", str(root), "--runs",
                    args.runs, "--frames", str(args.frames), "--scale", "0.25", "--seed",
                    str(args.seed), "--no-progress"], check=True, stdout=subprocess.DEVNULL)
    print(f"input world: runs {args.runs} x {args.frames} frames at scale 0.25 "
          f"(generated in {time.perf_counter() - start:.1f} s)\n")
    header = (f"{'stage':18s} {'1 worker':>9s} {'2 workers':>9s} {'S(2)':>5s} {'f':>5s} "
              + " ".join(f"{'S(' + str(n) + ')':>6s}" for n in projected)
              + f" {'CPU 1':>7s} {'CPU 2':>7s} {'cluster':>8s} {'cold':>6s}  sample")
    print(header)
    rows = []
    for name in names:
        fn, chapter, notebook = STAGES[name]
        timed = {w: measure(name, w, root, scratch, args) for w in TIMED_WORKERS}
        one, two = min(timed[1]["times"]), min(timed[2]["times"])
        speedup = one / two
        serial = performance.serial_fraction(speedup)
        at = {n: performance.projected_speedup(serial, shares[n]) for n in projected}
        rows.append({"stage": name, "chapter": chapter, "notebook": notebook,
                     "sample": timed[1]["sample"], "workers_1_s": round(one, 3),
                     "workers_2_s": round(two, 3), "speedup_2": round(speedup, 4),
                     "serial_fraction": round(serial, 4),
                     "projected_speedup": {str(n): round(at[n], 3) for n in projected},
                     "cpu_1_s": round(timed[1]["cpu_s"], 3),
                     "cpu_2_s": round(timed[2]["cpu_s"], 3),
                     "cluster_start_s": round(timed[2]["cluster_s"], 2),
                     "cold_2_s": round(timed[2]["cold_s"], 2)})
        print(f"{name:18s} {one:8.1f}s {two:8.1f}s {speedup:5.2f} {serial:5.2f} "
              + " ".join(f"{at[n]:6.2f}" for n in projected)
              + f" {timed[1]['cpu_s']:6.1f}s {timed[2]['cpu_s']:6.1f}s"
              f" {timed[2]['cluster_s']:7.1f}s {timed[2]['cold_s']:5.1f}s  "
              f"{timed[1]['sample']}", flush=True)
    chapter3 = [r for r in rows if r["chapter"] == 3]
    if chapter3:
        one = sum(r["workers_1_s"] for r in chapter3)
        at = {n: sum(r["workers_1_s"] / r["projected_speedup"][str(n)] for r in chapter3)
              for n in projected}
        print(f"\nChapter 3's stages together: {one:.1f} s at 1 worker; projected "
              + ", ".join(f"{at[n]:.1f} s at {n} ({one / at[n]:.2f}x)" for n in projected))
    print("CPU 1, CPU 2: CPU seconds of the best timed call, this process's and its workers' "
          "(load-proof: more at 2 workers is the cost of spreading the work, not of a busy "
          "machine)")
    print("cluster: seconds to start the 2-worker local cluster and import the stage on it; "
          "cold: the untimed first call at 2 workers (neither is in the times; a notebook pays "
          "both once per process)")
    end_load = load()
    check_end = machine_check()
    print(f"load average at the end: {end_load}; machine check at the end: {check_end:.2f}x")
    print(performance.WORKERS_RESULT_MARKER + json.dumps({
        "cpus": os.cpu_count(), "repeats": args.repeats, "runs": args.runs,
        "frames": args.frames, "release_runs": RELEASE_RUNS,
        "projected_workers": list(projected),
        "parallel_share": {str(n): shares[n] for n in projected},
        "load_end": end_load, "machine_check": [round(check_start, 3), round(check_end, 3)],
        "stages": rows}, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
