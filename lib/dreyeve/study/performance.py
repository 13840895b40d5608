"""``docs/performance.md``, generated: how long the notebooks and the benchmarks took.

No timing is typed by hand anywhere in the house. The figures come from two kinds of record:

* the runs' manifests, ``reports/<profile>/manifest.json`` (the runner writes each notebook's
  ``status``, ``started_at`` and ``duration_s`` in seconds, and the run's git commit);
* the benchmarks' outputs, ``reports/benchmarks/<script>.txt`` with a ``.json`` beside it
  (command, commit, start, wall time in seconds, exit status, the machine's cores and its load
  average at the start), written by :func:`record_benchmark` (``make benchmark`` runs every
  script through it).

``benchmarks/bench_workers.py``'s output also becomes a table: each parallel stage's speed-up
from 1 to 2 workers, the serial fraction it implies by Amdahl's law (:func:`serial_fraction`)
and the speed-up projected to :data:`PROJECTED_WORKERS` (:func:`projected_speedup`, with the
parallel part divided as notebook 02's release projection divides the release's runs; the
benchmark computes that share through :func:`dreyeve.fixmaps.projection.release_projection`,
a room this one may not import, and records it), beside the time of the stage's notebook in
the last ``default`` (else ``ci``) manifest.

``python -m dreyeve.study.performance`` (``make performance``) renders both into
``docs/performance.md``; ``--record benchmarks/bench_x.py [args]`` runs one benchmark and keeps its
output. Every figure in the page names the file it came from.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .. import paths
from .atomic import atomic_write_text
from .results import chapter_of

#: Where :func:`record_benchmark` keeps the benchmarks' outputs.
BENCHMARK_OUTPUTS = paths.REPORTS_DIR / "benchmarks"
#: The generated page.
PERFORMANCE_PAGE = paths.REPO_ROOT / "docs" / "performance.md"
#: The worker-scaling benchmark whose output the page renders as a table.
WORKERS_BENCHMARK = "benchmarks/bench_workers.py"
#: Worker counts the scaling table projects to (issue 32: 8, 16 and the release's 74 runs).
PROJECTED_WORKERS: tuple[int, ...] = (8, 16, 74)
#: Prefix of the line of the worker-scaling benchmark's output that holds its figures as JSON.
WORKERS_RESULT_MARKER = "bench_workers result: "
#: Manifests whose notebook times stand beside the scaling table, the first present wins.
SCALING_PROFILES = ("default", "ci")


@dataclass(frozen=True)
class NotebookRun:
    """One notebook's entry of a run's manifest. ``duration_s``: wall time in seconds."""

    profile: str
    notebook: str
    status: str
    started_at: str
    duration_s: float | None
    git_commit: str
    manifest: Path


@dataclass(frozen=True)
class BenchmarkOutput:
    """One benchmark's recorded run: what it printed and when, on what."""

    script: str
    command: list[str]
    git_commit: str
    started_at: str
    duration_s: float
    returncode: int
    cpu_count: int
    output: str
    path: Path
    load_average: str = ""  # the machine's 1, 5 and 15-minute load averages at the start


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=paths.REPO_ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return ""


def _relative(path: Path) -> str:
    try:
        return path.resolve().relative_to(paths.REPO_ROOT.resolve()).as_posix()
    except ValueError:
        return str(path)


def read_manifests(reports_dir: Path = paths.REPORTS_DIR,
                   files: list[Path] | None = None) -> list[NotebookRun]:
    """Every notebook entry of every ``<reports_dir>/<profile>/manifest.json`` (or of the
    manifest ``files`` given), by profile then notebook. A manifest that is not JSON raises
    naming the file."""
    runs = []
    for manifest in sorted(files) if files else sorted(reports_dir.glob("*/manifest.json")):
        try:
            record = json.loads(manifest.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{manifest}: line {exc.lineno}: not JSON ({exc.msg})") from None
        for name, entry in sorted(record.get("notebooks", {}).items()):
            runs.append(NotebookRun(
                profile=str(record.get("profile", manifest.parent.name)), notebook=name,
                status=str(entry.get("status", "")), started_at=str(entry.get("started_at", "")),
                duration_s=entry.get("duration_s"), git_commit=str(record.get("git_commit", "")),
                manifest=manifest))
    return runs


def read_benchmarks(outputs_dir: Path = BENCHMARK_OUTPUTS) -> list[BenchmarkOutput]:
    """Every benchmark output recorded under ``outputs_dir``, by script name."""
    found = []
    for meta_path in sorted(outputs_dir.glob("*.json")):
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        text_path = meta_path.with_suffix(".txt")
        found.append(BenchmarkOutput(
            script=meta["script"], command=list(meta["command"]), git_commit=meta["git_commit"],
            started_at=meta["started_at"], duration_s=float(meta["duration_s"]),
            returncode=int(meta["returncode"]), cpu_count=int(meta["cpu_count"]),
            output=text_path.read_text(encoding="utf-8") if text_path.exists() else "",
            path=text_path, load_average=str(meta.get("load_average", ""))))
    return found


def record_benchmark(script: str | Path, args: list[str] | None = None, *,
                     outputs_dir: Path = BENCHMARK_OUTPUTS) -> BenchmarkOutput:
    """Run ``python script args`` (output shown as it comes) and keep what it printed in
    ``<outputs_dir>/<stem>.txt`` with its provenance in ``<stem>.json`` (both written whole,
    atomically). Returns the record; a failing script is recorded with its exit status."""
    script = Path(script)
    command = [sys.executable, str(script), *(args or [])]
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    load_average = " ".join(f"{x:.2f}" for x in os.getloadavg())
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=paths.REPO_ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    lines = []
    assert process.stdout is not None
    for line in process.stdout:
        sys.stdout.write(line)
        lines.append(line)
    returncode = process.wait()
    record = BenchmarkOutput(
        script=_relative(script) if script.is_absolute() else script.as_posix(),
        command=["python", *command[1:]], git_commit=_git_commit(), started_at=started,
        duration_s=round(time.perf_counter() - start, 2), returncode=returncode,
        cpu_count=os.cpu_count() or 0, output="".join(lines),
        path=outputs_dir / f"{script.stem}.txt", load_average=load_average)
    outputs_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(record.path, record.output)
    meta = {k: getattr(record, k) for k in ("script", "command", "git_commit", "started_at",
                                             "duration_s", "returncode", "cpu_count",
                                             "load_average")}
    meta["machine"] = f"{platform.machine()} {platform.processor()}".strip()
    atomic_write_text(record.path.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")
    return record


def _minutes(seconds: float | None) -> str:
    return "" if seconds is None else f"{seconds / 60:.2f}"


# --------------------------------------------------------------------------------------------
# worker scaling: Amdahl's law and the benchmark's table


def serial_fraction(speedup_2: float) -> float:
    """Amdahl's serial fraction f implied by the speed-up S(2) from 1 to 2 workers, solving
    S(2) = 1 / (f + (1 - f) / 2): f = 2 / S(2) - 1, clipped to [0, 1] (S(2) above 2, timing
    noise, reads as no serial part; below 1, overheads, as no parallel part).

    Returns:
        f, the share of the 1-worker time that more workers do not divide.
    """
    speedup_2 = float(speedup_2)
    if not math.isfinite(speedup_2) or speedup_2 <= 0:
        raise ValueError(f"a speed-up must be a positive number, got {speedup_2}")
    return min(1.0, max(0.0, 2.0 / speedup_2 - 1.0))


def projected_speedup(serial: float, parallel_share: float) -> float:
    """Amdahl's speed-up 1 / (f + (1 - f) * share): ``serial`` f stays as it is, the parallel
    part takes ``parallel_share`` of its 1-worker time (1 / N on N workers for work that divides
    evenly; ``ceil(74 / N) / 74`` for the release's 74 equal runs, one task each, as notebook
    02's release projection counts it).

    Returns:
        The projected speed-up over 1 worker (1: none).
    """
    if not 0.0 <= serial <= 1.0:
        raise ValueError(f"a serial fraction lies in [0, 1], got {serial}")
    if not 0.0 < parallel_share <= 1.0:
        raise ValueError(f"a parallel share lies in (0, 1], got {parallel_share}")
    return 1.0 / (serial + (1.0 - serial) * parallel_share)


def workers_result(bench: BenchmarkOutput) -> dict | None:
    """The figures the worker-scaling benchmark printed on its :data:`WORKERS_RESULT_MARKER`
    line (the last one; None when it printed none). A line that is not JSON raises naming the
    file and the line."""
    found = None
    for number, line in enumerate(bench.output.splitlines(), start=1):
        if line.startswith(WORKERS_RESULT_MARKER):
            try:
                found = json.loads(line[len(WORKERS_RESULT_MARKER):])
            except json.JSONDecodeError as exc:
                raise ValueError(f"{bench.path}: line {number}: the figures are not JSON "
                                 f"({exc.msg})") from None
    return found


def _scaling_manifest(runs: list[NotebookRun]) -> tuple[str, dict[str, NotebookRun]]:
    for profile in SCALING_PROFILES:
        rows = {r.notebook: r for r in runs if r.profile == profile}
        if rows:
            return profile, rows
    return "", {}


def _seconds(value: float) -> str:
    return f"{value:.1f}"


def scaling_lines(bench: BenchmarkOutput | None, runs: list[NotebookRun]) -> list[str]:
    """The page's worker-scaling section: the recorded :data:`WORKERS_BENCHMARK` output as a
    table (seconds at 1 and 2 workers, S(2), the serial fraction, the speed-up projected to each
    of the recorded worker counts), each stage beside its notebook's minutes in the last
    ``default`` (else ``ci``) manifest, and Chapter 3's stages together projected; without a
    recording, how to make one."""
    out = ["## Worker scaling, from `" + WORKERS_BENCHMARK + "`", ""]
    result = workers_result(bench) if bench is not None else None
    if result is None:
        out += ["No worker-scaling output has been recorded here yet: "
                f"`python -m dreyeve.study.performance --record {WORKERS_BENCHMARK}` "
                "(`make benchmark BENCH=bench_workers`) times each parallel stage with 1 and 2 "
                "workers; then `make performance`.", ""]
        return out
    assert bench is not None
    workers = [int(n) for n in result["projected_workers"]]
    profile, notebooks = _scaling_manifest(runs)
    check = result.get("machine_check") or []
    out += [f"`{' '.join(bench.command)}`, started {bench.started_at} at commit "
            f"{bench.git_commit[:10] or 'unknown'} on {bench.cpu_count} cores, load average "
            f"{bench.load_average or 'not recorded'} at the start and "
            f"{result.get('load_end', 'not recorded')} at the end (`{_relative(bench.path)}`); "
            + (f"two pure CPU tasks on 2 processes ran {check[0]:.2f}x and {check[1]:.2f}x "
               "one task's throughput then (2.00 on two free cores: the most any S(2) could "
               "reach). " if check else "no machine check recorded. ") +
            "Each stage on the same small workload with 1 and with 2 workers (one thread "
            "each, fresh data folders, after an untimed warm-up call, best of "
            f"{result['repeats']}; the cluster's start is not included). CPU s: the CPU "
            "seconds of the best call, the benchmark's process and its workers together (a "
            "busy machine does not inflate them: more at 2 workers is the cost of spreading "
            "the work). S(2): the speed-up; f: "
            "the serial fraction it implies by Amdahl's law, S(2) = 1 / (f + (1 - f) / 2); "
            "S(N): the speed-up projected to N workers, f undivided and the rest divided as "
            f"notebook 02's release projection divides the release's {result['release_runs']} "
            f"runs (share ceil({result['release_runs']} / N) / {result['release_runs']}). "
            "A loaded machine makes S(2), and all that follows from it, pessimistic. On the "
            "synthetic world these validate the code, not the real release's costs.", ""]
    head = ["stage", "ch.", "sample", "1 worker s", "2 workers s", "CPU s, 1 / 2", "S(2)", "f",
            *(f"S({n})" for n in workers),
            f"its notebook, `{profile}` manifest (min)" if profile else "its notebook (min)"]
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in result["stages"]:
        notebook = row.get("notebook") or ""
        entry = notebooks.get(notebook)
        where = (f"`{notebook}` {_minutes(entry.duration_s)}" if entry is not None
                 else f"`{notebook}` (not in the manifest)" if notebook
                 else "none (the runner, before 00)")
        out.append("| " + " | ".join([
            f"`{row['stage']}`", str(row["chapter"]), row["sample"],
            _seconds(row["workers_1_s"]), _seconds(row["workers_2_s"]),
            (f"{_seconds(row['cpu_1_s'])} / {_seconds(row['cpu_2_s'])}" if "cpu_1_s" in row
             else ""),
            f"{row['speedup_2']:.2f}", f"{row['serial_fraction']:.2f}",
            *(f"{row['projected_speedup'][str(n)]:.2f}" for n in workers), where]) + " |")
    chapter3 = [r for r in result["stages"] if r["chapter"] == 3]
    if chapter3:
        one = sum(r["workers_1_s"] for r in chapter3)
        two = sum(r["workers_2_s"] for r in chapter3)
        at = {n: sum(r["workers_1_s"] / r["projected_speedup"][str(n)] for r in chapter3)
              for n in workers}
        cpu = (f"{_seconds(sum(r['cpu_1_s'] for r in chapter3))} / "
               f"{_seconds(sum(r['cpu_2_s'] for r in chapter3))}"
               if all("cpu_1_s" in r for r in chapter3) else "")
        chapter3_notebooks = [r for name, r in notebooks.items() if chapter_of(name) == 3]
        total = (f"all Chapter 3 notebooks "
                 f"{_minutes(sum(r.duration_s or 0.0 for r in chapter3_notebooks))}"
                 if chapter3_notebooks else "")
        out.append("| " + " | ".join([
            "**Chapter 3's stages together**", "3", "the Chapter 3 rows above", _seconds(one),
            _seconds(two), cpu, f"{one / two:.2f}", "", *(f"{one / at[n]:.2f}" for n in workers),
            total]) + " |")
        out += ["", "Chapter 3's stages together, projected: "
                + ", ".join(f"{at[n]:.1f} s at {n} workers" for n in workers)
                + f" (against {one:.1f} s at 1 and {two:.1f} s measured at 2). A manifest "
                "holds notebooks' times, not stages': the last column is the whole notebook "
                "the stage runs in (its other cells included), for scale."]
    out += [""]
    return out


def render(runs: list[NotebookRun], benchmarks: list[BenchmarkOutput], *,
           generated_at: str) -> str:
    """The page's Markdown. Durations in minutes (2 decimals) from each manifest's
    ``duration_s``; a benchmark's output verbatim under its provenance line."""
    out = ["# Performance", "",
           f"*Generated by `make performance` (`python -m dreyeve.study.performance`) on "
           f"{generated_at}; do not edit by hand.* Every figure below is read from the file "
           "named above it; nothing is typed in. Timings on a shared machine drift from hour to "
           "hour: compare figures of one run, or ratios a benchmark measured in one run.", ""]
    out += ["## Notebooks, from the runs' manifests", ""]
    if not runs:
        out += ["No run has been recorded here yet (`make reproduce` writes "
                "`reports/<profile>/manifest.json`).", ""]
    # one table per manifest: a profile may show a run from nothing beside a cached rerun
    sections = sorted({(r.profile, r.manifest) for r in runs},
                      key=lambda pm: (pm[0], str(pm[1])))
    for profile, manifest in sections:
        rows = [r for r in runs if r.profile == profile and r.manifest == manifest]
        commits = sorted({r.git_commit[:10] for r in rows if r.git_commit})
        total = sum(r.duration_s or 0.0 for r in rows)
        several = sum(1 for p, _ in sections if p == profile) > 1
        out += [f"### `{profile}`" + (f", `{manifest.name}`" if several else ""), "",
                f"From `{_relative(manifest)}` (code at commit "
                f"{', '.join(commits) or 'unknown'}; each notebook's last run).", "",
                "| notebook | status | started (UTC) | minutes |", "|---|---|---|---|"]
        out += [f"| `{r.notebook}` | {r.status} | {r.started_at[:19].replace('T', ' ')} | "
                f"{_minutes(r.duration_s)} |" for r in rows]
        out += [f"| **all notebooks** | | | **{_minutes(total)}** |", ""]
    out += scaling_lines(next((b for b in benchmarks if b.script == WORKERS_BENCHMARK), None),
                         runs)
    out += ["## Benchmarks, from their recorded outputs", ""]
    if not benchmarks:
        out += ["No benchmark output has been recorded here yet (`make benchmark`).", ""]
    for bench in benchmarks:
        status = "ok" if bench.returncode == 0 else f"failed (exit {bench.returncode})"
        shown = [line for line in bench.output.splitlines()
                 if not line.startswith(WORKERS_RESULT_MARKER)]
        hidden = len(shown) < len(bench.output.splitlines())
        out += [f"### `{bench.script}`", "",
                f"`{' '.join(bench.command)}`, started {bench.started_at} at commit "
                f"{bench.git_commit[:10] or 'unknown'} on {bench.cpu_count} cores: {status}, "
                f"{bench.duration_s:.0f} s in all. Output as printed "
                f"(`{_relative(bench.path)}`{'; its JSON line left out' if hidden else ''}):",
                "", "```text", "\n".join(shown).rstrip("\n"), "```", ""]
    return "\n".join(out)


def write_page(page: Path = PERFORMANCE_PAGE, *, reports_dir: Path = paths.REPORTS_DIR,
               outputs_dir: Path = BENCHMARK_OUTPUTS,
               manifests: list[Path] | None = None) -> Path:
    """Render the records under ``reports_dir`` (or the ``manifests`` given) and
    ``outputs_dir`` into ``page`` (atomically)."""
    generated = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    text = render(read_manifests(reports_dir, manifests), read_benchmarks(outputs_dir),
                  generated_at=generated)
    page.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(page, text + "\n")
    return page


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dreyeve.study.performance",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--record", metavar="SCRIPT",
                        help="run one benchmark script and keep its output (extra arguments "
                             "after the script are passed to it)")
    parser.add_argument("--page", type=Path, default=PERFORMANCE_PAGE,
                        help="the page to write (default: docs/performance.md)")
    parser.add_argument("--manifest", type=Path, action="append", metavar="PATH",
                        help="a run's manifest to show (repeatable; default: every "
                             "reports/<profile>/manifest.json), e.g. a copy kept of a run "
                             "from nothing")
    args, rest = parser.parse_known_args(argv)
    if args.record:
        return record_benchmark(args.record, rest).returncode
    if rest:
        parser.error(f"unexpected arguments: {' '.join(rest)}")
    print(f"wrote {_relative(write_page(args.page, manifests=args.manifest))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
