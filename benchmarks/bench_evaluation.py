"""Benchmark of the evaluation harness and of the cache keys every stage computes (run on demand).

    .venv/bin/python benchmarks/bench_evaluation.py [--root DIR] [--predictors 6] [--repeats 2]

1. ``k`` predictors scored one by one (:func:`dreyeve.evaluation.protocol.evaluate` of each)
   against all together (:func:`~dreyeve.evaluation.protocol.evaluate_many`: one pass over the
   runs, each run's ground truth read, resized and reduced once), cache off, on the protocol's
   test frames. The predictors cost nothing to run (centre Gaussians of ``k`` sigmas), so the
   figures are the harness's own cost; the tables are asserted equal.
2. The code version of a cache key (:func:`dreyeve.study.cache.code_version` of the
   segmentation sources' modules, which every clip cache, per run, asks for): with the parsed
   imports memoised per file version, and with that memo cleared before each call (the previous
   behaviour: every source file of the closure parsed again).

Without ``--root`` a small synthetic world (runs 1, 2 and 38-40, ``--frames`` frames, scale
0.25) is generated into a temporary folder. Prints seconds and the ratios.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import pandas as pd
from timing import best_time

from dreyeve import data, paths, synth
from dreyeve.evaluation import baselines, protocol
from dreyeve.study import cache


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--root", help="dataset root (default: generate a small synthetic world)")
    p.add_argument("--frames", type=int, default=100, help="frames per run of the generated world")
    p.add_argument("--predictors", type=int, default=6, help="predictors scored")
    p.add_argument("--repeats", type=int, default=2, help="timed repeats (best kept)")
    p.add_argument("--key-calls", type=int, default=20, help="code versions timed")
    return p.parse_args(argv)


def gaussians(k: int, shape: tuple[int, int]) -> dict[str, protocol.ConstantPredictor]:
    """``k`` centre Gaussians of growing sigma: predictors that cost nothing to run."""
    return {f"gauss_{i}": protocol.ConstantPredictor(
        f"gauss_{i}", baselines.centre_gaussian(*shape, sigma_frac=0.1 + 0.05 * i))
        for i in range(k)}


def bench_harness(dataset: data.Dataset, k: int, repeats: int) -> None:
    mean_map = protocol.mean_of_training_release_maps(dataset, progress=False)
    predictors = gaussians(k, mean_map.shape)
    one_by_one: dict[str, pd.DataFrame] = {}

    def separately():
        for name, p in predictors.items():
            one_by_one[name] = protocol.evaluate(dataset, p, baseline_map=mean_map,
                                                 use_cache=False, progress=False)

    together: dict[str, pd.DataFrame] = {}

    def at_once():
        together.update(protocol.evaluate_many(dataset, predictors, baseline_map=mean_map,
                                               use_cache=False, progress=False))

    t_separate = best_time(separately, repeats)
    t_together = best_time(at_once, repeats)
    for name in predictors:
        pd.testing.assert_frame_equal(one_by_one[name], together[name])
    first = next(iter(together.values()))
    frames = len(first)
    print(f"harness: {k} predictors x {frames} frames ({len(set(first['run']))} "
          f"test runs, ground truth {dataset.run(38).saliency_frame(15).shape})")
    print(f"  one by one (evaluate)   {t_separate:8.2f} s  "
          f"{1e3 * t_separate / (k * frames):6.2f} ms per predictor-frame")
    print(f"  together (evaluate_many){t_together:8.2f} s  "
          f"{1e3 * t_together / (k * frames):6.2f} ms per predictor-frame")
    print(f"  ratio                   {t_separate / t_together:8.2f}x  (tables equal)")


def bench_keys(calls: int) -> None:
    modules = ("dreyeve.preprocess.segmentation",)
    n_files = len(cache.dependency_files(modules))

    def memoised():
        for _ in range(calls):
            cache.code_version(*modules)

    def parsed_each_time():
        for _ in range(calls):
            cache._parsed_imports.cache_clear()
            cache.code_version(*modules)

    t_memo = best_time(memoised, 2) / calls
    t_parse = best_time(parsed_each_time, 2) / calls
    print(f"cache key code version ({n_files} source files):")
    print(f"  imports parsed every call {1e3 * t_parse:7.2f} ms")
    print(f"  parsed once per file      {1e3 * t_memo:7.2f} ms")
    print(f"  ratio                     {t_parse / t_memo:7.1f}x")


def main(argv=None) -> None:
    args = parse_args(argv)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.root) if args.root else Path(tmp) / "world"
        if not args.root:
            start = time.perf_counter()
            synth.generate(root, runs=[1, 2, 38, 39, 40], frames_per_run=args.frames,
                           scale=0.25, seed=0, workers=1, progress=False)
            print(f"generated a {args.frames}-frame world of 5 runs in "
                  f"{time.perf_counter() - start:.1f} s")
        if not args.root:  # the generated world's mean map is not cached in the repository
            paths.DATA_DIR = Path(tmp) / "data"
        dataset = data.open_dataset(root)
        bench_harness(dataset, args.predictors, args.repeats)
    bench_keys(args.key_calls)


if __name__ == "__main__":
    main()
