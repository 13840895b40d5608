"""The evaluation protocol: frame selection, aggregation rules, bootstrap, caching."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pandas as pd
import pytest

from dreyeve import data, paths
from dreyeve.data import fixture
from dreyeve.evaluation import baselines, metrics, protocol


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


def test_the_frame_rule_lives_in_data_and_is_the_harness_own():
    """The clips (preprocess) read the rule from data; the harness's name is the same class."""
    from dreyeve.data.protocol import Protocol
    from dreyeve.fixmaps import drifts
    from dreyeve.preprocess.clips import splits

    assert protocol.Protocol is Protocol and splits.Protocol is Protocol
    assert drifts.DRIFT_CC_THRESHOLD is protocol.DRIFT_CC_THRESHOLD == 0.3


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
    # the mean of training runs 1 and 2's maps, every 5th frame, as decoded, sum 1
    assert np.isfinite(mean_map).all() and mean_map.min() >= 0
    np.testing.assert_allclose(mean_map, _decoded_mean(ds, [1, 2], 5, None), rtol=1e-5,
                               atol=1e-9)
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


def test_evaluate_many_scores_each_predictor_as_evaluate_does_and_caches_each(release,
                                                                                isolated_cache):
    ds = data.open_dataset(release)
    mean_map = protocol.mean_of_training_release_maps(ds, progress=False)
    calls = {"a": 0, "b": 0}

    def counting(name, offset):
        def predict(run, t):
            calls[name] += 1
            return run.saliency_frame(t).astype(np.float32) + offset
        return protocol.FunctionPredictor(name, predict, "v1")

    a, b = counting("a", 0.001), counting("b", 0.01)
    alone = {p.name: protocol.evaluate(ds, p, baseline_map=mean_map, use_cache=False,
                                       progress=False) for p in (a, b)}
    gauss = protocol.ConstantPredictor("gaussian", baselines.centre_gaussian(*mean_map.shape))
    cached_first = protocol.evaluate(ds, gauss, baseline_map=mean_map, progress=False)
    calls.update(a=0, b=0)
    together = protocol.evaluate_many(ds, {"A": a, "gauss": gauss, "B": b},
                                      baseline_map=mean_map, progress=False)
    assert list(together) == ["A", "gauss", "B"]
    pd.testing.assert_frame_equal(together["A"], alone["a"])
    pd.testing.assert_frame_equal(together["B"], alone["b"])
    pd.testing.assert_frame_equal(together["gauss"], cached_first)
    frames = len(alone["a"])
    assert calls == {"a": frames, "b": frames}
    # the KLD with the baseline map in the ground truth's place, per frame
    size = ds.run(38).saliency_frame(15).shape
    first = together["A"].iloc[0]
    prediction = protocol.resize_map(a.predict(ds.run(int(first["run"])), int(first["frame"])),
                                     size)
    assert first[protocol.KLD_TO_BASELINE] == pytest.approx(float(metrics.kld(
        protocol.resize_map(mean_map, size), prediction)), rel=1e-6)
    # each table was cached under its own predictor: served again without predicting
    calls.update(a=0, b=0)
    again = protocol.evaluate_many(ds, {"A": a, "B": b}, baseline_map=mean_map, progress=False)
    assert calls == {"a": 0, "b": 0}
    pd.testing.assert_frame_equal(again["B"], alone["b"])


def test_a_subset_of_metrics_is_computed_alone_and_a_complete_table_serves_it(release,
                                                                             isolated_cache):
    ds = data.open_dataset(release)
    mean_map = protocol.mean_of_training_release_maps(ds, progress=False)
    calls = {"n": 0}

    def predict(run, t):
        calls["n"] += 1
        return run.saliency_frame(t).astype(np.float32) + 0.002

    shifted = protocol.FunctionPredictor("shifted", predict, "v1")
    complete = protocol.evaluate(ds, shifted, baseline_map=mean_map, use_cache=False,
                                 progress=False)
    subset = protocol.evaluate(ds, shifted, baseline_map=mean_map, metrics=("kld", "cc"),
                               progress=False)
    assert list(subset.columns) == list(complete.columns)
    pd.testing.assert_frame_equal(subset[["cc", "kld"]], complete[["cc", "kld"]])
    others = [c for c in protocol.SCORE_COLUMNS if c not in ("cc", "kld")]
    assert subset[others].isna().all().all()
    # the subset's table is cached under its own key: the complete one is computed anew
    calls["n"] = 0
    stored = protocol.evaluate(ds, shifted, baseline_map=mean_map, progress=False)
    assert calls["n"] == len(complete)
    pd.testing.assert_frame_equal(stored, complete)
    # ... and from then on serves any subset without predicting
    calls["n"] = 0
    served = protocol.evaluate(ds, shifted, baseline_map=mean_map, metrics=("ig",),
                               progress=False)
    assert calls["n"] == 0
    pd.testing.assert_frame_equal(served, complete)
    with pytest.raises(ValueError, match="unknown metric"):
        protocol.evaluate(ds, shifted, baseline_map=mean_map, metrics=("auc",), progress=False)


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


# --------------------------------------------------------------------------------------------
# the mean training map (baseline BM and IG's bias map) by value, on constructed maps

PEAK_A, PEAK_B = (20, 120), (60, 40)  # (row, column) of the two blobs written below


def _write_saliency(path, peaks) -> None:
    """A 90x160 ``video_saliency.avi`` (MJPG, as the release) whose frame i is a Gaussian blob
    (sigma 4 px, peak 255) at ``peaks[i]``."""
    yy, xx = np.mgrid[0:90, 0:160]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (160, 90))
    assert writer.isOpened()
    for row, col in peaks:
        blob = np.exp(-((yy - row) ** 2 + (xx - col) ** 2) / (2 * 4.0**2))
        writer.write(cv2.cvtColor(np.rint(255 * blob).astype(np.uint8), cv2.COLOR_GRAY2BGR))
    writer.release()


@pytest.fixture
def constructed(release):
    """Training runs 1 and 2 with constructed maps: run 1 has blob A in every frame, run 2 blob
    A in every 5th frame (0, 5, ...) and blob B in the others."""
    _write_saliency(release / "01" / data.SALIENCY_VIDEO, [PEAK_A] * 50)
    _write_saliency(release / "02" / data.SALIENCY_VIDEO,
                    [PEAK_A if i % 5 == 0 else PEAK_B for i in range(50)])
    return release


def _decoded_mean(ds, runs, step, size):
    maps = [m.astype(np.float64) for r in runs for _, m in ds.run(r).saliency_frames(
        0, None, step, size)]
    mean = np.mean(maps, axis=0)
    return mean / mean.sum()


@pytest.mark.parametrize("step, runs, share_a", [
    (5, None, 1.0),  # every 5th frame: blob A only
    (1, None, 0.6),  # every frame: A in 50 + 10 of 100 frames, B in 40
    (1, [2], 0.2),  # run 2 alone: A in 10 of 50 frames, B in 40
])
def test_mean_training_map_by_value(constructed, isolated_cache, step, runs, share_a):
    ds = data.open_dataset(constructed)
    mean = protocol.mean_of_training_release_maps(ds, step=step, runs=runs, progress=False)
    assert mean.shape == (90, 160) and mean.dtype == np.float32
    assert np.isfinite(mean).all() and mean.min() >= 0
    assert mean.sum(dtype=np.float64) == pytest.approx(1.0, abs=1e-5)
    # the mean of the maps averaged (as decoded, as given: each 8-bit map has maximum 255),
    # normalised to sum 1
    np.testing.assert_allclose(mean, _decoded_mean(ds, runs or [1, 2], step, None),
                               rtol=1e-5, atol=1e-9)
    # its peaks are where the constructed maps put them, in the constructed proportion
    # (both blobs decode to 252 at their centres: measured shares 1.0, 0.6, 0.2)
    a, b = mean[PEAK_A], mean[PEAK_B]
    assert a / (a + b) == pytest.approx(share_a, abs=0.02)
    top = PEAK_A if share_a > 0.5 else PEAK_B
    assert np.unravel_index(np.argmax(mean), mean.shape) == top
    # at a working size: the same map, the peak scaled with it
    small = protocol.mean_of_training_release_maps(ds, size=(45, 80), step=step, runs=runs,
                                                   progress=False)
    np.testing.assert_allclose(small, _decoded_mean(ds, runs or [1, 2], step, (45, 80)),
                               rtol=1e-5, atol=1e-9)
    row, col = np.unravel_index(np.argmax(small), small.shape)
    assert abs(row - top[0] / 2) <= 1 and abs(col - top[1] / 2) <= 1


# --------------------------------------------------------------------------------------------
# evaluate on a constructed release: every frame's range, flags and resize known in advance

GT_SIZE = (90, 160)  # (rows, columns) of the constructed fixation maps
BLOB_NEAR, BLOB_FAR = (45, 80), (15, 20)  # (row, column): the run mean's blob, and one far off
#: Per test run, the frames whose map shows the far blob: CC with the run mean -0.03 (measured),
#: under the 0.3 of a drift; every other map shows the run mean's blob (CC about 1).
FAR_FRAMES = {38: {20, 35}, 40: {15, 40}}
#: subsequences.txt, 0-based inclusive (the file is 1-based): k frames are acting, i are not.
SUBSEQUENCES = [(38, 14, 21, "k"), (38, 28, 36, "i"), (40, 13, 22, "i"), (40, 24, 27, "u"),
                (40, 33, 40, "k")]
ACTING = {38: {15, 20}, 40: {35, 40}}  # the evaluated frames inside the k rows above
MISSING = {38: {25}}  # missing_gt.txt
#: The protocol's frames, by hand: 15, 20, ... up to and including the last frame (40 of 41).
EXPECTED_FRAMES = {38: [15, 20, 30, 35, 40], 40: [15, 20, 25, 30, 35, 40]}


def _blob(centre, size=GT_SIZE, sigma=6.0) -> np.ndarray:
    yy, xx = np.mgrid[0:size[0], 0:size[1]]
    return np.exp(-((yy - centre[0]) ** 2 + (xx - centre[1]) ** 2) / (2 * sigma**2))


def _bilinear(m: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Bilinear resizing written out: output pixel j samples input coordinate
    (j + 0.5) * n_in / n_out - 0.5 (pixel centres aligned), clamped to the border."""
    def axis(n_in: int, n_out: int):
        u = np.clip((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0, n_in - 1)
        lo = np.floor(u).astype(int)
        return lo, np.minimum(lo + 1, n_in - 1), u - lo

    r0, r1, wr = axis(m.shape[0], size[0])
    c0, c1, wc = axis(m.shape[1], size[1])
    m = m.astype(np.float64)
    rows = m[r0] * (1 - wr)[:, None] + m[r1] * wr[:, None]
    return rows[:, c0] * (1 - wc)[None, :] + rows[:, c1] * wc[None, :]


def _prediction(run, t: int) -> np.ndarray:
    """A half-resolution (45x80) prediction, different per run and frame: the near blob plus
    pixel noise, which bilinear and area resizing treat differently."""
    rng = np.random.default_rng([run.number, t])
    half = _blob((BLOB_NEAR[0] / 2, BLOB_NEAR[1] / 2), (45, 80), sigma=3.0)
    return (half + rng.uniform(0, 0.5, half.shape)).astype(np.float32)


@pytest.fixture
def known_frames(tmp_path):
    """Test runs 38 and 40 of 41 frames (the last, 40, on the protocol's grid), with the
    constructed maps, sub-sequences and missing frames above."""
    root = fixture.write_fixture(tmp_path / "known", fixture.FixtureSpec(runs=(38, 40),
                                                                         n_frames=41))
    near, far = (np.rint(255 * _blob(c)).astype(np.uint8) for c in (BLOB_NEAR, BLOB_FAR))
    for run, far_frames in FAR_FRAMES.items():
        writer = cv2.VideoWriter(str(root / f"{run:02d}" / data.SALIENCY_VIDEO),
                                 cv2.VideoWriter_fourcc(*"MJPG"), 25, GT_SIZE[::-1])
        for t in range(41):
            writer.write(cv2.cvtColor(far if t in far_frames else near, cv2.COLOR_GRAY2BGR))
        writer.release()
        cv2.imwrite(str(root / f"{run:02d}" / "mean_gt.png"), near)
    (root / "subsequences.txt").write_text("".join(
        f"{run}\t{start + 1}\t{end + 1}\t{kind}\n" for run, start, end, kind in SUBSEQUENCES))
    (root / data.MISSING_GT_FILE).write_text("".join(
        f"{run}\t{t}\n" for run, frames in MISSING.items() for t in sorted(frames)))
    return root


def test_evaluate_on_known_frames_flags_and_resizing(known_frames, isolated_cache):
    """evaluate on a release where each frame's fate is known: the frames are 15, 20, ...
    through the last frame of the run (40 of 41) less the missing ones; ``acting`` holds
    exactly inside the ``k`` sub-sequences (not the ``i`` or ``u`` ones); ``drift`` exactly
    where the map's CC with the run mean (computed here with numpy) is under 0.3, which the
    constructed maps put at the far-blob frames; and CC is the one of the half-resolution
    prediction resized bilinearly (written out above) to the ground truth's 90x160. Pins a
    range end one frame short, acting as ``k or i``, the drift comparison reversed and area
    instead of bilinear resizing."""
    ds = data.open_dataset(known_frames)
    table = protocol.evaluate(ds, protocol.FunctionPredictor("half", _prediction, "v1"),
                              baseline_map=np.ones(GT_SIZE, np.float32), use_cache=False,
                              progress=False)
    assert {r: list(g["frame"]) for r, g in table.groupby("run")} == EXPECTED_FRAMES
    for row in table.itertuples():
        run = ds.run(row.run)
        assert row.acting == (row.frame in ACTING[row.run]), (row.run, row.frame)
        gt = run.saliency_frame(row.frame).astype(np.float64)
        to_mean = np.corrcoef(gt.ravel(), run.mean_gt().astype(np.float64).ravel())[0, 1]
        assert row.cc_to_run_mean == pytest.approx(to_mean, abs=1e-5)
        assert row.drift == (to_mean < 0.3) == (row.frame in FAR_FRAMES[row.run])
        resized = _bilinear(_prediction(run, row.frame), GT_SIZE)
        assert row.cc == pytest.approx(np.corrcoef(gt.ravel(), resized.ravel())[0, 1], abs=1e-5)
    assert table["drift"].sum() == 4 and table["acting"].sum() == 4
    # a protocol frame grid that ends before the last frame is not a clipped run: 15 .. 35
    assert list(protocol.Protocol().frames(40)) == [15, 20, 25, 30, 35]
    assert list(protocol.Protocol().frames(41)) == [15, 20, 25, 30, 35, 40]


def _exact_bootstrap(per_run: list[list[float]], statistic: str, level: float):
    """The bootstrap interval by enumeration: every one of the 3^3 equally likely ordered
    draws of three runs with replacement, the statistic of the drawn runs' frames (test: the
    pooled per-frame mean; acting: the mean of the drawn runs' means), and the quantiles of
    that exact distribution. Also returns how far each quantile's level sits from the nearest
    jump of the distribution function, which sampling must not cross."""
    values = []
    for draw in itertools.product(range(len(per_run)), repeat=len(per_run)):
        if statistic == "test":
            frames = [v for r in draw for v in per_run[r]]
            values.append(sum(frames) / len(frames))
        else:
            values.append(sum(sum(per_run[r]) / len(per_run[r]) for r in draw) / len(draw))
    values = np.sort(values)
    alpha = (1 - level) / 2
    cdf = np.arange(1, len(values) + 1) / len(values)
    out, margin = [], 1.0
    for q in (alpha, 1 - alpha):
        out.append(float(values[np.searchsorted(cdf, q)]))  # smallest v with CDF(v) >= q
        jumps = cdf[np.r_[values[1:] != values[:-1], True]]
        margin = min(margin, float(np.abs(jumps - q).min()))
    return tuple(out), margin


@pytest.mark.parametrize("statistic", ["test", "acting"])
@pytest.mark.parametrize("level", [0.95, 0.6])
def test_bootstrap_interval_is_the_exact_enumeration_on_three_runs(statistic, level):
    """Three runs with 2, 1 and 3 frames (run 3 holds the largest values): the bootstrap's
    interval equals the quantiles of the exact distribution over all 27 equally likely draws
    of three runs (enumerated above), at levels whose quantiles lie at least a percent away
    from a jump of that distribution, so that 20000 resamples land on the same values. A
    bootstrap that never draws the last run (or the first) has another distribution, and the
    pooled versus run-mean rules of the two statistics give different intervals."""
    per_run = [[0.0, 0.5], [1.0], [9.0, 10.0, 11.0]]
    table = pd.DataFrame([{"run": r, "frame": i, "cc": v, "acting": True, "drift": False}
                          for r, values in zip((3, 7, 12), per_run, strict=True)
                          for i, v in enumerate(values)])
    expected, margin = _exact_bootstrap(per_run, statistic, level)
    assert margin > 0.01
    got = protocol.bootstrap_ci(table, "cc", statistic, n_boot=20000, seed=0, level=level)
    assert got == pytest.approx(expected, abs=1e-12)
