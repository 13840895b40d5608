"""The evaluation protocol: frame selection, aggregation rules, bootstrap, caching."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dreyeve import data, paths
from dreyeve.evaluation import baselines, protocol


@pytest.fixture
def isolated_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    return tmp_path / "data" / "cache"


def test_protocol_frames_and_runs(release):
    ds = data.open_dataset(release)
    default = protocol.Protocol()
    assert list(default.frames(40)) == [15, 20, 25, 30, 35]
    assert list(default.frames(7500))[-1] == 7495  # the thesis's 15, 20, ..., 7495
    assert default.select_runs(ds) == [38]  # the test runs present
    assert protocol.Protocol(runs=(1, 38, 70)).select_runs(ds) == [1, 38]


def frames_table(values_by_run: dict[int, list[float]], acting: dict[int, list[bool]]):
    rows = []
    for run, values in values_by_run.items():
        for i, v in enumerate(values):
            rows.append({"run": run, "frame": i, "cc": v, "acting": acting[run][i],
                         "drift": v < 0.3})
    return pd.DataFrame(rows)


def test_test_set_is_per_frame_and_acting_is_per_run():
    table = frames_table({1: [1.0, 1.0, 1.0, 1.0], 2: [0.0, np.nan]},
                         {1: [True, True, False, False], 2: [True, True]})
    assert protocol.test_set_mean(table, "cc") == pytest.approx(4 / 5)  # NaN ignored
    # acting: run 1 -> 1.0, run 2 -> 0.0 (its NaN ignored), unweighted mean over runs = 0.5
    assert protocol.acting_mean(table, "cc") == pytest.approx(0.5)
    assert protocol.drift_mean(table, "cc") == pytest.approx(0.0)


def test_bootstrap_interval_brackets_and_is_reproducible():
    rng = np.random.default_rng(1)
    values = {r: list(rng.normal(r / 10, 0.05, size=20)) for r in range(1, 11)}
    table = frames_table(values, {r: [i % 3 == 0 for i in range(20)] for r in values})
    for statistic in ("test", "acting"):
        point = protocol.STATISTICS[statistic](table, "cc")
        lo, hi = protocol.bootstrap_ci(table, "cc", statistic, n_boot=500)
        assert lo < point < hi
        assert (lo, hi) == protocol.bootstrap_ci(table, "cc", statistic, n_boot=500)
    # runs that all agree give a degenerate interval; run-level spread widens it
    flat = frames_table({r: [0.5] * 5 for r in range(5)}, {r: [True] * 5 for r in range(5)})
    assert protocol.bootstrap_ci(flat, "cc") == pytest.approx((0.5, 0.5))
    lo, hi = protocol.bootstrap_ci(table, "cc")
    assert hi - lo > 0.05


def test_bootstrap_resamples_runs_not_frames():
    """Ten runs, each internally constant (run r's frames all equal r / 10), 50 frames each: a
    run-level bootstrap spreads like the mean of 10 draws from the run values (sd of the run
    values / sqrt(10) = 0.287 / 3.16 = 0.091, so a 95% interval about 0.36 wide), while a
    frame-level bootstrap of 500 frames would be sqrt(50) times narrower (about 0.05)."""
    values = {r: [r / 10] * 50 for r in range(1, 11)}
    table = frames_table(values, {r: [True] * 50 for r in values})
    lo, hi = protocol.bootstrap_ci(table, "cc", n_boot=4000, seed=0)
    run_values = np.arange(1, 11) / 10
    expected_width = 2 * 1.96 * run_values.std() / np.sqrt(len(run_values))
    assert hi - lo == pytest.approx(expected_width, rel=0.15)
    # the same frames spread over one run each give no run-to-run spread at all
    pooled = frames_table({1: [v for r in values for v in values[r]]}, {1: [True] * 500})
    assert protocol.bootstrap_ci(pooled, "cc", n_boot=500) == pytest.approx((0.55, 0.55))
    # the acting figure (mean of run means) resamples runs too
    lo_a, hi_a = protocol.bootstrap_ci(table, "cc", "acting", n_boot=4000, seed=0)
    assert hi_a - lo_a == pytest.approx(expected_width, rel=0.15)


def test_bootstrap_level_sets_the_coverage():
    rng = np.random.default_rng(2)
    values = {r: list(rng.normal(rng.normal(0.5, 0.2), 0.05, size=10)) for r in range(30)}
    table = frames_table(values, {r: [True] * 10 for r in values})
    widths = {}
    for level in (0.5, 0.8, 0.95):
        lo, hi = protocol.bootstrap_ci(table, "cc", n_boot=4000, seed=0, level=level)
        widths[level] = hi - lo
    # for a roughly normal statistic the width scales with the normal quantile of the level
    assert widths[0.5] < widths[0.8] < widths[0.95]
    assert widths[0.95] / widths[0.5] == pytest.approx(1.96 / 0.674, rel=0.15)


def test_evaluate_scores_the_oracle_above_the_baselines(release, isolated_cache):
    ds = data.open_dataset(release)
    mean_map = protocol.mean_of_training_release_maps(ds, progress=False)
    assert mean_map.shape == ds.run(1).saliency_frame(0).shape
    assert mean_map.sum() == pytest.approx(1.0, rel=1e-4)
    oracle = protocol.FunctionPredictor("oracle", lambda run, t: run.saliency_frame(t), "v1")
    gauss = protocol.ConstantPredictor("gaussian",
                                         baselines.centre_gaussian(*mean_map.shape))
    scores = {p.name: protocol.evaluate(ds, p, baseline_map=mean_map, progress=False)
              for p in (oracle, gauss)}
    oracle_t, gauss_t = scores["oracle"], scores["gaussian"]
    assert list(oracle_t["frame"]) == [15, 20, 25, 30, 35, 40, 45]
    assert set(protocol.METRIC_COLUMNS) <= set(oracle_t.columns)
    np.testing.assert_allclose(oracle_t["cc"], 1.0, atol=1e-5)
    assert (oracle_t["kld_double_eps"].abs() < 1e-6).all()
    assert (gauss_t["cc"] < 0.9).all() and (gauss_t["kld"] > oracle_t["kld"] + 0.1).all()
    # frames 10..19 of run 38 are `k` in the fixture: 15 is acting, 20 is not
    assert oracle_t.set_index("frame").loc[[15, 20], "acting"].tolist() == [True, False]


def test_evaluation_cache_is_keyed_by_predictor_version(release, isolated_cache):
    ds = data.open_dataset(release)
    mean_map = protocol.mean_of_training_release_maps(ds, progress=False)
    calls = []

    def predict(run, t):
        calls.append(t)
        return np.ones((10, 10), np.float32) + (t == 15)

    first = protocol.evaluate(ds, protocol.FunctionPredictor("p", predict, "v1"),
                                baseline_map=mean_map, progress=False)
    n = len(calls)
    again = protocol.evaluate(ds, protocol.FunctionPredictor("p", predict, "v1"),
                                baseline_map=mean_map, progress=False)
    assert len(calls) == n  # served from the cache
    pd.testing.assert_frame_equal(first, again)
    protocol.evaluate(ds, protocol.FunctionPredictor("p", predict, "v2"),
                        baseline_map=mean_map, progress=False)
    assert len(calls) == 2 * n  # a new version is computed again
    assert len(list((isolated_cache / "evaluation").glob("*.pkl"))) == 2
    assert not list((isolated_cache / "evaluation").glob(".*tmp"))


def test_per_condition_and_per_run_tables():
    table = pd.DataFrame({"run": [1, 1, 2], "landscape": ["Highway", "Highway", "Downtown"],
                          "time_of_day": ["Night"] * 3, "weather": ["Rainy", "Rainy", "Sunny"],
                          "driver": ["D1", "D1", "D2"], "kld": [1.0, 2.0, 4.0]})
    cond = protocol.by_condition(table, "kld")
    assert cond.loc[("weather", "Rainy"), "mean"] == pytest.approx(1.5)
    assert cond.loc[("landscape", "Downtown"), "frames"] == 1
    per_run = protocol.per_run_means(table, ["kld"])
    assert per_run.loc[2, "kld"] == 4.0 and per_run.loc[1, "weather"] == "Rainy"


def test_frames_without_ground_truth_are_not_evaluated(release, isolated_cache):
    (release / data.MISSING_GT_FILE).write_text("38\t20\n38\t21\n")
    ds = data.open_dataset(release)
    mean_map = protocol.mean_of_training_release_maps(ds, progress=False)
    table = protocol.evaluate(ds, protocol.ConstantPredictor("m", mean_map),
                                baseline_map=mean_map, progress=False)
    assert 20 not in set(table["frame"]) and 25 in set(table["frame"])
