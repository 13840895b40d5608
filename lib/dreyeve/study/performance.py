"""``docs/performance.md``, generated: how long the notebooks and the benchmarks took.

No timing is typed by hand anywhere in the house. The figures come from two kinds of record:

* the runs' manifests, ``reports/<profile>/manifest.json`` (the runner writes each notebook's
  ``status``, ``started_at`` and ``duration_s`` in seconds, and the run's git commit);
* the benchmarks' outputs, ``reports/benchmarks/<script>.txt`` with a ``.json`` beside it
  (command, commit, start, wall time in seconds, exit status, the machine's cores), written by
  :func:`record_benchmark` (``make benchmark`` runs every script through it).

``python -m dreyeve.study.performance`` (``make performance``) renders both into
``docs/performance.md``; ``--record benchmarks/bench_x.py [args]`` runs one benchmark and keeps its
output. Every figure in the page names the file it came from.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .. import paths
from .atomic import atomic_write_text

#: Where :func:`record_benchmark` keeps the benchmarks' outputs.
BENCHMARK_OUTPUTS = paths.REPORTS_DIR / "benchmarks"
#: The generated page.
PERFORMANCE_PAGE = paths.REPO_ROOT / "docs" / "performance.md"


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


def read_manifests(reports_dir: Path = paths.REPORTS_DIR) -> list[NotebookRun]:
    """Every notebook entry of every ``<reports_dir>/<profile>/manifest.json``, by profile then
    notebook. A manifest that is not JSON raises naming the file."""
    runs = []
    for manifest in sorted(reports_dir.glob("*/manifest.json")):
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
            path=text_path))
    return found


def record_benchmark(script: str | Path, args: list[str] | None = None, *,
                     outputs_dir: Path = BENCHMARK_OUTPUTS) -> BenchmarkOutput:
    """Run ``python script args`` (output shown as it comes) and keep what it printed in
    ``<outputs_dir>/<stem>.txt`` with its provenance in ``<stem>.json`` (both written whole,
    atomically). Returns the record; a failing script is recorded with its exit status."""
    script = Path(script)
    command = [sys.executable, str(script), *(args or [])]
    started = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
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
        path=outputs_dir / f"{script.stem}.txt")
    outputs_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(record.path, record.output)
    meta = {k: getattr(record, k) for k in ("script", "command", "git_commit", "started_at",
                                             "duration_s", "returncode", "cpu_count")}
    meta["machine"] = f"{platform.machine()} {platform.processor()}".strip()
    atomic_write_text(record.path.with_suffix(".json"), json.dumps(meta, indent=2) + "\n")
    return record


def _minutes(seconds: float | None) -> str:
    return "" if seconds is None else f"{seconds / 60:.2f}"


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
    for profile in sorted({r.profile for r in runs}):
        rows = [r for r in runs if r.profile == profile]
        commits = sorted({r.git_commit[:10] for r in rows if r.git_commit})
        total = sum(r.duration_s or 0.0 for r in rows)
        out += [f"### `{profile}`", "",
                f"From `{_relative(rows[0].manifest)}` (code at commit "
                f"{', '.join(commits) or 'unknown'}; each notebook's last run).", "",
                "| notebook | status | started (UTC) | minutes |", "|---|---|---|---|"]
        out += [f"| `{r.notebook}` | {r.status} | {r.started_at[:19].replace('T', ' ')} | "
                f"{_minutes(r.duration_s)} |" for r in rows]
        out += [f"| **all notebooks** | | | **{_minutes(total)}** |", ""]
    out += ["## Benchmarks, from their recorded outputs", ""]
    if not benchmarks:
        out += ["No benchmark output has been recorded here yet (`make benchmark`).", ""]
    for bench in benchmarks:
        status = "ok" if bench.returncode == 0 else f"failed (exit {bench.returncode})"
        out += [f"### `{bench.script}`", "",
                f"`{' '.join(bench.command)}`, started {bench.started_at} at commit "
                f"{bench.git_commit[:10] or 'unknown'} on {bench.cpu_count} cores: {status}, "
                f"{bench.duration_s:.0f} s in all. Output as printed "
                f"(`{_relative(bench.path)}`):", "", "```text", bench.output.rstrip("\n"), "```",
                ""]
    return "\n".join(out)


def write_page(page: Path = PERFORMANCE_PAGE, *, reports_dir: Path = paths.REPORTS_DIR,
               outputs_dir: Path = BENCHMARK_OUTPUTS) -> Path:
    """Render the records under ``reports_dir`` and ``outputs_dir`` into ``page`` (atomically)."""
    generated = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    text = render(read_manifests(reports_dir), read_benchmarks(outputs_dir),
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
    args, rest = parser.parse_known_args(argv)
    if args.record:
        return record_benchmark(args.record, rest).returncode
    if rest:
        parser.error(f"unexpected arguments: {' '.join(rest)}")
    print(f"wrote {_relative(write_page(args.page))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
