"""The worker-scaling section of docs/performance.md: Amdahl's law against hand-worked values,
the release projection's share of the parallel part, and the table rendered from a recorded
benchmark output (and the page without one)."""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

from dreyeve import paths
from dreyeve.study import performance


def test_the_serial_fraction_solves_amdahl_at_two_workers():
    # S(2) = 1 / (f + (1 - f) / 2)  =>  f = 2 / S(2) - 1
    assert performance.serial_fraction(2.0) == 0.0
    assert performance.serial_fraction(1.0) == 1.0
    assert performance.serial_fraction(1.6) == pytest.approx(0.25)
    assert performance.serial_fraction(4 / 3) == pytest.approx(0.5)
    assert performance.serial_fraction(2.5) == 0.0  # faster than linear: noise, no serial part
    assert performance.serial_fraction(0.7) == 1.0  # slower with two: nothing divides
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="positive"):
            performance.serial_fraction(bad)


def test_the_projected_speedup_matches_hand_worked_values():
    # f = 0.25 on 8 workers dividing evenly: 1 / (0.25 + 0.75 / 8) = 1 / 0.34375
    assert performance.projected_speedup(0.25, 1 / 8) == pytest.approx(2.909091, abs=1e-6)
    # no serial part, the release's 74 runs on 8 workers: ceil(74 / 8) = 10 rounds -> 7.4x
    assert performance.projected_speedup(0.0, 10 / 74) == pytest.approx(7.4)
    # f = 0.5 on 16 workers: 5 rounds, 1 / (0.5 + 0.5 * 5 / 74) = 1.873418
    assert performance.projected_speedup(0.5, 5 / 74) == pytest.approx(1.873418, abs=1e-6)
    assert performance.projected_speedup(1.0, 1 / 74) == 1.0
    for speedup in (1.1, 1.5, 1.95):  # two workers give back the speed-up measured
        f = performance.serial_fraction(speedup)
        assert performance.projected_speedup(f, 0.5) == pytest.approx(speedup)
    with pytest.raises(ValueError, match="serial fraction"):
        performance.projected_speedup(1.5, 0.5)
    with pytest.raises(ValueError, match="parallel share"):
        performance.projected_speedup(0.5, 0.0)


def _bench_workers():
    path = paths.REPO_ROOT / performance.WORKERS_BENCHMARK
    spec = importlib.util.spec_from_file_location("bench_workers", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(spec.name, None)
    return module


def test_the_benchmark_takes_the_share_from_the_release_projection():
    shares = _bench_workers().release_shares(performance.PROJECTED_WORKERS)
    # ceil(74 / N) rounds of one run out of 74: 10, 5 and 1
    assert shares == {8: pytest.approx(10 / 74), 16: pytest.approx(5 / 74),
                      74: pytest.approx(1 / 74)}


def _stage(name, chapter, notebook, one, two, shares):
    f = performance.serial_fraction(one / two)
    return {"stage": name, "chapter": chapter, "notebook": notebook, "sample": "2 runs",
            "workers_1_s": one, "workers_2_s": two, "speedup_2": one / two,
            "serial_fraction": f, "cluster_start_s": 3.0, "cpu_1_s": one, "cpu_2_s": one + 1,
            "projected_speedup": {str(n): performance.projected_speedup(f, s)
                                  for n, s in shares.items()}}


def _recorded(tmp_path: Path, figures_line: str) -> performance.BenchmarkOutput:
    return performance.BenchmarkOutput(
        script=performance.WORKERS_BENCHMARK, command=["python", performance.WORKERS_BENCHMARK],
        git_commit="abcdef0123456789", started_at="2026-12-24T01:00:00+00:00",
        duration_s=300.0, returncode=0, cpu_count=2,
        output=f"cpus: 2\nregistration  10.0s  6.0s\n{figures_line}\n",
        path=tmp_path / "bench_workers.txt", load_average="3.10 2.50 2.00")


def test_the_scaling_table_renders_a_recorded_output(tmp_path):
    shares = {8: 10 / 74, 16: 5 / 74, 74: 1 / 74}
    figures = {"repeats": 2, "release_runs": 74, "projected_workers": [8, 16, 74],
               "load_end": "3.40 2.60 2.10", "machine_check": [1.93, 1.41], "stages": [
                   _stage("registration", 3, "02_fixation_maps", 10.0, 6.0, shares),
                   _stage("world_generator", 3, "", 20.0, 10.0, shares),
                   _stage("vehicle_world", 4, "11_vehicle_world", 4.0, 4.0, shares)]}
    bench = _recorded(tmp_path, performance.WORKERS_RESULT_MARKER + json.dumps(figures))
    reports = tmp_path / "reports"
    reports.mkdir()
    for profile, minutes in (("ci", 1.0), ("default", 10.0)):  # default's wins
        (reports / profile).mkdir()
        (reports / profile / "manifest.json").write_text(json.dumps({
            "profile": profile, "git_commit": "0123456789", "notebooks": {
                name: {"status": "ok", "started_at": "2026-12-23T10:00:00+00:00",
                       "duration_s": 60 * minutes}
                for name in ("02_fixation_maps", "07_multibranch", "11_vehicle_world")}}))
    page = performance.render(performance.read_manifests(reports), [bench], generated_at="now")
    # registration: S(2) = 10 / 6 = 1.67, f = 2 / S(2) - 1 = 0.2,
    # S(8) = 1 / (0.2 + 0.8 * 10 / 74) = 3.25, S(16) = 1 / (0.2 + 0.8 * 5 / 74) = 3.94,
    # S(74) = 1 / (0.2 + 0.8 / 74) = 4.74
    assert ("| `registration` | 3 | 2 runs | 10.0 | 6.0 | 10.0 / 11.0 | 1.67 | 0.20 | 3.25 | 3.94 | 4.74 | "
            "`02_fixation_maps` 10.00 |") in page
    # the generator: S(2) = 2, f = 0: the release's rounds, 7.4, 14.8 and 74
    assert ("| `world_generator` | 3 | 2 runs | 20.0 | 10.0 | 20.0 / 21.0 | 2.00 | 0.00 | 7.40 | 14.80 | "
            "74.00 | none (the runner, before 00) |") in page
    assert "| `vehicle_world` | 4 | 2 runs | 4.0 | 4.0 | 4.0 / 5.0 | 1.00 | 1.00 | 1.00 | 1.00 | 1.00 |" in page
    # Chapter 3 together: 30 s at 1 worker, 16 s at 2; at 8 workers 10 / 3.2456 + 20 / 7.4 =
    # 5.78 s (5.19x); at 16: 10 / 3.9362 + 20 / 14.8 = 3.89 s; at 74: 10 / 4.7436 + 20 / 74
    # = 2.38 s; the Chapter 3 notebooks of default's manifest: 02 and 07, 20 minutes
    assert ("| **Chapter 3's stages together** | 3 | the Chapter 3 rows above | 30.0 | 16.0 | 30.0 / 32.0 | 1.88 |  | "
            "5.19 | 7.71 | 12.61 | all Chapter 3 notebooks 20.00 |") in page
    assert "5.8 s at 8 workers, 3.9 s at 16 workers, 2.4 s at 74 workers" in page
    assert "load average 3.10 2.50 2.00 at the start and 3.40 2.60 2.10 at the end" in page
    assert "two pure CPU tasks on 2 processes ran 1.93x and 1.41x" in page
    assert "abcdef0123" in page and "`default` manifest" in page
    # the verbatim output below leaves the JSON line out
    assert page.count(performance.WORKERS_RESULT_MARKER) == 0
    assert "registration  10.0s  6.0s" in page


def test_without_a_recording_the_page_says_how_to_make_one(tmp_path):
    page = performance.render([], [], generated_at="now")
    assert "No worker-scaling output has been recorded here yet" in page
    assert f"--record {performance.WORKERS_BENCHMARK}" in page
    # an output without the figures' line (a failed run) is treated alike
    page = performance.render([], [_recorded(tmp_path, "Traceback: boom")], generated_at="now")
    assert "No worker-scaling output has been recorded here yet" in page
    assert "Traceback: boom" in page


def test_a_broken_figures_line_is_named(tmp_path):
    bench = _recorded(tmp_path, performance.WORKERS_RESULT_MARKER + "{not json")
    with pytest.raises(ValueError, match=r"bench_workers.txt: line 3: the figures are not JSON"):
        performance.render([], [bench], generated_at="now")
