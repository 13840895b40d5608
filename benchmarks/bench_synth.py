"""Generation speed of the synthetic world against a previous commit's, and whether its files
are byte-identical; the projected time of the default profile.

    .venv/bin/python benchmarks/bench_synth.py [--frames 300] [--workers 2] [--scale 0.25]
        [--baseline a438b8f] [--rounds 1]

Generates a sample of runs covering the three landscapes, day and night, dry and rainy, into a
temporary folder, twice in the same run: with this tree's ``lib`` and with the ``lib`` of
``--baseline`` (by default the commit before the batched box drawing, extracted with
``git archive``), each in a fresh process with the same runs, frames, scale, seed and worker
count, alternating which goes first over ``--rounds`` rounds (the best of each is kept). Prints
frames/s (garmin frames, each with its 1.2 glasses frames, labels, truth and oracle map) of
both, their ratio, the CPU time of each generation (user + system of its process and workers,
imports and cluster start included: on a machine shared with other jobs it moves less than the
wall time), and, when both write the same ``SYNTH_VERSION``, whether every file of the two
samples is byte-identical (sha256 of each file; the differing files are listed; exit status 1
if any differs). A baseline of an older version writes other files by design (the version's
notes in ``synth/writer.py`` say what changed), so only the timings compare. ``--workers 1`` generates in the measuring process itself (no
cluster, imports before the clock starts): the steady rate of the renderer. Then the projected wall time of the default profile
(74 runs x 300 frames at the same scale and worker count, the measured rate applied to the
default's frame count) and the cost of a call on the finished root (which writes nothing:
tests/test_synth_files.py checks that it changes no file), best of ``--repeats``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from timing import best_time

from dreyeve import synth
from dreyeve.synth import rig

REPO = Path(__file__).resolve().parents[1]
# Two runs of each landscape; day/night and dry/rainy mixed (01 C ev sunny, 02 H morn cloudy,
# 04 D night, 13 D night rainy, 24 C night rainy, 41 H night).
SAMPLE_RUNS = (1, 2, 4, 13, 24, 41)
BASELINE = "a438b8f"  # the last commit drawing one box and one quad at a time

_GENERATE = """
import json, sys, time
from pathlib import Path
from dreyeve import synth
a = json.loads(sys.argv[1])
t0 = time.perf_counter()
synth.generate(Path(a["root"]), runs=a["runs"], frames_per_run=a["frames"], scale=a["scale"], seed=0,
               workers=a["workers"], progress=False)
print(json.dumps({"wall": time.perf_counter() - t0, "lib": synth.__file__, "version": synth.SYNTH_VERSION}))
"""


def _cpu_of_children() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _generate(lib: Path, root: Path, runs, frames, scale, workers) -> tuple[float, float, str]:
    """Wall time (s) of generating the sample into ``root`` with the package in ``lib``, the
    CPU time (s, user + system) of the process that did it and of its workers, imports and
    cluster start included, and the generator's SYNTH_VERSION."""
    env = dict(os.environ, PYTHONPATH=str(lib))
    arg = json.dumps({"root": str(root), "runs": runs, "frames": frames, "scale": scale, "workers": workers})
    cpu0 = _cpu_of_children()
    out = subprocess.run([sys.executable, "-c", _GENERATE, arg], env=env, check=True,
                         capture_output=True, text=True).stdout
    cpu = _cpu_of_children() - cpu0
    res = json.loads(out.strip().splitlines()[-1])
    if not res["lib"].startswith(str(lib)):
        raise RuntimeError(f"bench_synth.py: the generator was imported from {res['lib']}, not {lib}")
    return res["wall"], cpu, res["version"]


def _digests(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # The default profile's frames per run: a generate call pays a fixed cost (the local
    # cluster, each worker's imports and compiled-code load, about 1.5 s), which shorter runs
    # over-weight (at 100 frames: 1.78x where 300 gave 2.07x, the same session).
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--scale", type=float, default=0.25)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--runs", default=",".join(map(str, SAMPLE_RUNS)))
    p.add_argument("--baseline", default=BASELINE, help="git revision generating the reference sample")
    p.add_argument("--rounds", type=int, default=1, help="old/new generations each (alternating order)")
    p.add_argument("--default-runs", type=int, default=74)
    p.add_argument("--default-frames", type=int, default=300)
    p.add_argument("--repeats", type=int, default=5, help="timing repeats of the up-to-date call")
    a = p.parse_args(argv)
    runs = [int(r) for r in a.runs.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="bench_synth_"))
    try:
        old_lib = tmp / "baseline"
        old_lib.mkdir()
        got = subprocess.run(["git", "-C", str(REPO), "archive", a.baseline, "lib"], capture_output=True)
        if got.returncode != 0:
            raise SystemExit(f"benchmarks/bench_synth.py: cannot extract lib/ of the baseline {a.baseline!r} "
                             f"from the git history of {REPO}: {got.stderr.decode().strip()}")
        archive = got.stdout
        subprocess.run(["tar", "-x", "-C", str(old_lib)], input=archive, check=True)
        libs = {"old": old_lib / "lib", "new": REPO / "lib"}
        walls = {"old": [], "new": []}
        cpus = {"old": [], "new": []}
        versions = {}
        for r in range(a.rounds):
            for which in (("old", "new") if r % 2 == 0 else ("new", "old")):
                root = tmp / f"{which}{r}"
                wall, cpu, versions[which] = _generate(libs[which], root, runs, a.frames, a.scale, a.workers)
                walls[which].append(wall)
                cpus[which].append(cpu)
        old_d, new_d = _digests(tmp / "old0"), _digests(tmp / "new0")
        up_to_date = best_time(lambda: synth.generate(
            tmp / "new0", runs=runs, frames_per_run=a.frames, scale=a.scale, seed=0,
            workers=a.workers, progress=False), a.repeats)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    frames = len(runs) * a.frames
    wall_old, wall_new = min(walls["old"]), min(walls["new"])
    cpu_old, cpu_new = min(cpus["old"]), min(cpus["new"])
    rate_old, rate = frames / wall_old, frames / wall_new
    default_frames = a.default_runs * a.default_frames
    roof, etg = rig.sizes(a.scale)
    differ = sorted(k for k in old_d.keys() | new_d.keys() if old_d.get(k) != new_d.get(k))
    print(f"cpus: {os.cpu_count()}  workers: {a.workers}  scale: {a.scale} (roof {roof[1]}x{roof[0]}, glasses {etg[1]}x{etg[0]})  "
          f"load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"sample: runs {runs} x {a.frames} frames = {frames} garmin frames, best of {a.rounds} round(s)")
    print(f"baseline {a.baseline}: {wall_old:.1f} s, {rate_old:.1f} frames/s")
    print(f"this tree:        {wall_new:.1f} s, {rate:.1f} frames/s "
          f"({1000 * wall_new / frames * a.workers:.1f} ms per frame per worker)")
    print(f"speed-up: {rate / rate_old:.2f}x")
    print(f"CPU time (all processes, imports and cluster start included; steadier than wall time "
          f"on a shared machine): baseline {cpu_old:.1f} s, this tree {cpu_new:.1f} s, "
          f"{cpu_old / cpu_new:.2f}x")
    same_version = versions["old"] == versions["new"]
    if not same_version:
        print(f"files: generator {versions['old']} (baseline) against {versions['new']} (this tree): a new "
              f"version changes the files by design (writer.SYNTH_VERSION's notes), so they are not compared; "
              f"{len(differ)} of {len(old_d | new_d)} differ")
    elif differ:
        print(f"files byte-identical: NO ({len(differ)} of {len(old_d | new_d)} differ: {', '.join(differ[:10])})")
    else:
        print(f"files byte-identical: yes (all {len(new_d)} files, sha256)")
    print(f"projected default profile ({a.default_runs} runs x {a.default_frames} frames = {default_frames} frames): "
          f"{default_frames / rate:.0f} s = {default_frames / rate / 60:.1f} min (baseline {default_frames / rate_old / 60:.1f} min)")
    print(f"a call on the finished root (nothing to do): {1000 * up_to_date:.1f} ms "
          f"(best of {a.repeats})")
    return 0 if not differ or not same_version else 1


if __name__ == "__main__":
    sys.exit(main())
