"""The thesis's evaluation protocol (Secs. 3.2.3, 3.3.3; dreyeve-dataset-and-protocol.md, section 4).

* Test runs (split ``test``: 38-74), every 5th frame starting at 15 (15, 20, ..., the last
  frame): the prediction for the 16-frame clip ending at frame ``t`` is compared with the ground
  truth of frame ``t``, the release's ``video_saliency.avi``.
* Frames listed in ``missing_gt.txt`` (no fixation map could be computed) are not evaluated.
* Metrics at the ground truth's resolution, predictions bilinearly resized to it
  (``Protocol.resolution`` sets a documented working resolution instead, both maps resized).
* Figures: the test-set figure is the per-frame mean over every evaluated frame; the *acting*
  figure is the nan-mean over frames inside ``k`` sub-sequences within each run, then the
  unweighted mean over runs; the *drift* subset of thesis Table 3.6 holds the frames whose ground
  truth correlates with the run's mean ground truth by CC below
  :data:`DRIFT_CC_THRESHOLD` (0.3; per-frame mean over them).
* 95% confidence intervals by bootstrap over runs (runs drawn with replacement, the statistic
  recomputed on their frames).

A predictor is anything with ``name``, ``version`` and ``predict(run, frame) -> (h, w) map``
(any resolution; it is resized): :class:`ConstantPredictor` wraps a fixed map (the baselines),
:class:`FunctionPredictor` a callable or a store of predicted maps. Per-frame tables are cached
under ``data/cache/evaluation/`` keyed by the dataset, the predictor, the protocol and the code
(this module and everything it imports).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Protocol as TypingProtocol

import cv2
import numpy as np
import pandas as pd

from .. import data, thesis
from ..data import subsequence_mask
from ..data.protocol import Protocol
from ..study import cache, statements
from ..study.progress import progress_bar
from . import baselines, metrics

#: A frame whose ground truth correlates with its run's mean ground truth by CC below this is a
#: drift (thesis Sec. 3.1.2): Table 3.6's drift subset, and the candidates of
#: :mod:`dreyeve.fixmaps.drifts`.
DRIFT_CC_THRESHOLD = 0.3

#: Columns of the per-frame table that hold metric values.
METRIC_COLUMNS = ("cc", "kld", "ig", "kld_double_eps", "ig_weighted", "nss", "sim")


class Predictor(TypingProtocol):
    name: str
    version: str

    def predict(self, run: data.Run, frame: int) -> np.ndarray: ...


def _resize_map(m: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    m = np.asarray(m, dtype=np.float32)
    if m.shape == tuple(size):
        return m
    return cv2.resize(m, (size[1], size[0]), interpolation=cv2.INTER_LINEAR)


#: The harness's map resizing (bilinear, float32), for other rooms that compare maps as it does.
resize_map = _resize_map


@dataclass
class ConstantPredictor:
    """The same map for every frame (centre Gaussian, mean training map)."""

    name: str
    saliency: np.ndarray
    version: str = field(init=False)

    def __post_init__(self) -> None:
        self.saliency = np.asarray(self.saliency, dtype=np.float32)
        self.version = cache.array_digest(self.saliency)

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        return self.saliency


@dataclass
class FunctionPredictor:
    """Predictions from a callable ``fn(run, frame) -> map`` (a model, or a store on disk).

    ``version`` must change whenever the predictions do (it keys the cache).
    """

    name: str
    fn: Callable[[data.Run, int], np.ndarray]
    version: str

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        return self.fn(run, frame)


def mean_of_training_release_maps(dataset: data.Dataset, *, size: tuple[int, int] | None = None,
                                  step: int = 5, runs: Iterable[int] | None = None,
                                  progress: bool = True) -> np.ndarray:
    """Mean of the released fixation maps (``video_saliency.avi``) of the training runs: the
    baseline BM and IG's bias map. Its counterpart on the pipeline's own maps is
    :func:`dreyeve.fixmaps.pipeline.mean_of_training_pipeline_maps`.

    Args:
        size: (height, width) of the result; None = the maps' own.
        step: every ``step``-th frame of each run is used.
        runs: training runs to average; None = every training run present.
    Returns:
        float32 (H, W), sum 1. Cached under ``data/cache/mean_map/``.
    """
    chosen = sorted(runs) if runs is not None else [
        r for r in dataset.runs if dataset.run(r).design.split == "train"]
    if not chosen:
        raise ValueError(f"{dataset.root}: no training runs to average")
    key = cache.make_key(dataset=dataset.identity(), size=size, step=step, runs=chosen,
                         code=(sys.modules[__name__],))

    def compute() -> np.ndarray:
        def stream():
            for number in progress_bar(chosen, desc="mean training map", enabled=progress):
                run = dataset.run(number)
                for _, m in run.saliency_frames(0, None, step, size):
                    yield m
                run.close()

        return baselines.mean_map(stream())

    if size is None:
        maps = dataset.run(chosen[0]).video(data.SALIENCY_VIDEO)
        shape = (maps.height, maps.width)
    else:
        shape = tuple(size)
    return cache.cached_array("mean_map", key, compute, shape=shape, dtype=np.float32,
                              finite=True)


def _frame_table(dataset: data.Dataset, number: int, frames: np.ndarray) -> pd.DataFrame:
    run = dataset.run(number)
    d = run.design
    frame_arr = np.asarray(frames, dtype=np.int64)
    acting = subsequence_mask(run.subsequences(), run.n_frames, ("k",))[frame_arr]
    return pd.DataFrame({
        "run": number, "frame": frame_arr, "landscape": d.landscape,
        "time_of_day": d.time_of_day, "weather": d.weather, "driver": d.driver,
        "acting": acting,
    })


#: Per-frame column beside the metrics: KLD between the baseline map B (in the ground truth's
#: place) and the prediction, ``metrics.kld(B, prediction)``; thesis Sec. 3.3.3 measures how close
#: a model's predictions sit to the mean training map this way.
KLD_TO_BASELINE = "kld_to_baseline"
#: Every column of a per-frame evaluation table.
TABLE_COLUMNS = ("run", "frame", "landscape", "time_of_day", "weather", "driver", "acting",
                 "cc_to_run_mean", "drift", *METRIC_COLUMNS, KLD_TO_BASELINE)


#: Every score column :func:`evaluate` can compute (its ``metrics`` argument picks among them).
SCORE_COLUMNS = (*METRIC_COLUMNS, KLD_TO_BASELINE)


def evaluate(dataset: data.Dataset, predictor: Predictor, *, baseline_map: np.ndarray,
             protocol: Protocol = Protocol(), metrics: Sequence[str] | None = None,
             use_cache: bool = True, progress: bool = True) -> pd.DataFrame:
    """Score ``predictor`` on the protocol's frames (:func:`evaluate_many` of one predictor).

    Args:
        baseline_map: the bias map B of the information gain (the mean training map), any size.
        metrics: the score columns to compute (of :data:`SCORE_COLUMNS`; default: all); the
            others are NaN.
    Returns:
        One row per evaluated frame: ``run, frame, landscape, time_of_day, weather, driver,
        acting`` (inside a ``k`` sub-sequence), ``cc_to_run_mean``, ``drift``
        (``cc_to_run_mean`` below :data:`DRIFT_CC_THRESHOLD`), the metrics of
        :data:`METRIC_COLUMNS` and :data:`KLD_TO_BASELINE`.
    """
    return evaluate_many(dataset, {predictor.name: predictor}, baseline_map=baseline_map,
                         protocol=protocol, metrics=metrics, use_cache=use_cache,
                         progress=progress)[predictor.name]


def _chosen_scores(metrics: Sequence[str] | None) -> tuple[str, ...]:
    """The score columns of ``metrics`` in :data:`SCORE_COLUMNS`' order (None: all)."""
    if metrics is None:
        return SCORE_COLUMNS
    unknown = sorted(set(metrics) - set(SCORE_COLUMNS))
    if unknown:
        raise ValueError(f"unknown metric(s) {', '.join(unknown)}; known: "
                         f"{', '.join(SCORE_COLUMNS)}")
    return tuple(c for c in SCORE_COLUMNS if c in set(metrics))


def evaluate_many(dataset: data.Dataset, predictors: Mapping[str, Predictor], *,
                  baseline_map: np.ndarray, protocol: Protocol = Protocol(),
                  metrics: Sequence[str] | None = None, use_cache: bool = True,
                  progress: bool = True) -> dict[str, pd.DataFrame]:
    """:func:`evaluate` of each of ``predictors`` (keyed by the name the result takes; each
    table is cached under its predictor's own ``name`` and ``version``, and the metrics
    computed).

    The predictors whose tables are not cached are scored together, in one pass over the runs:
    each run's ground truth is read, resized and reduced (fixations, run mean) once for all of
    them. The tables are the same as :func:`evaluate` of each alone. With ``metrics`` (a subset
    of :data:`SCORE_COLUMNS`) only those are computed (the others NaN), unless a table with
    every metric is cached already: that one is served.
    """
    runs = protocol.select_runs(dataset)
    if not runs:
        raise ValueError(f"{dataset.root}: none of the protocol's runs is present")
    scores = _chosen_scores(metrics)
    base_digest = cache.array_digest(np.asarray(baseline_map, np.float32))

    def key(p: Predictor, chosen: tuple[str, ...]) -> str:
        return cache.make_key(dataset=dataset.identity(), predictor=p.name, version=p.version,
                              protocol=asdict(protocol), baseline=base_digest,
                              metrics=None if chosen == SCORE_COLUMNS else list(chosen),
                              code=(sys.modules[__name__],))

    def stored(k: str) -> bool:
        return cache.entry_file("evaluation", k, cache.TABLE_CODEC).exists()

    keys = {}
    for name, p in predictors.items():
        complete = key(p, SCORE_COLUMNS)
        keys[name] = complete if scores == SCORE_COLUMNS or stored(complete) else key(p, scores)

    def together(names: Sequence[str]) -> dict[str, pd.DataFrame]:
        chosen = {n: predictors[n] for n in names}
        label = ", ".join(p.name for p in chosen.values())
        parts: dict[str, list[pd.DataFrame]] = {n: [] for n in chosen}
        for number in progress_bar(runs, desc=f"evaluating {label}", enabled=progress):
            for n, table in _evaluate_run(dataset, number, chosen, baseline_map,
                                          protocol, scores).items():
                parts[n].append(table)
        return {n: pd.concat(tables, ignore_index=True) for n, tables in parts.items()}

    if not use_cache:
        return together(list(predictors))
    missing = [n for n in predictors if not stored(keys[n])]
    computed = together(missing) if missing else {}
    # an entry that exists but does not read back intact is computed again on its own
    return {n: cache.cached_table("evaluation", keys[n],
                                  lambda n=n: computed.pop(n) if n in computed
                                  else together([n])[n], columns=TABLE_COLUMNS)
            for n in predictors}


def _evaluate_run(dataset: data.Dataset, number: int, predictors: Mapping[str, Predictor],
                  baseline_map: np.ndarray, protocol: Protocol,
                  scores: Sequence[str] = SCORE_COLUMNS) -> dict[str, pd.DataFrame]:
    """One run's per-frame table of each predictor, the ground truth read once; the score
    columns not in ``scores`` are NaN."""
    run = dataset.run(number)
    missing = dataset.missing_gt()
    missing = set(missing.loc[missing["run"] == number, "frame"].tolist())
    frames = protocol.frames(run.n_frames)
    kept = np.array([t for t in frames if t not in missing], dtype=np.int64)
    gts = []
    for t, gt in run.saliency_frames(frames.start, frames.stop, frames.step):
        if t in missing:
            continue
        gts.append(_resize_map(gt, protocol.resolution or gt.shape))
    gt_stack = np.stack(gts)
    size = gt_stack.shape[1:]
    base = _resize_map(baseline_map, size)
    run_mean = _resize_map(run.mean_gt(), size)
    fixations = (metrics.fixations_from_dense(gt_stack, method="max") if "nss" in scores
                 else None)
    common = _frame_table(dataset, number, kept)
    common["cc_to_run_mean"] = metrics.cc(gt_stack, np.broadcast_to(run_mean, gt_stack.shape))
    common["drift"] = common["cc_to_run_mean"] < DRIFT_CC_THRESHOLD
    score = {
        "cc": lambda p: metrics.cc(gt_stack, p),
        "kld": lambda p: metrics.kld(gt_stack, p),
        "ig": lambda p: metrics.ig(gt_stack, p, base),
        "kld_double_eps": lambda p: metrics.kld_double_eps(gt_stack, p),
        "ig_weighted": lambda p: metrics.ig_weighted(gt_stack, p, base, normalise="weights"),
        "nss": lambda p: metrics.nss(fixations, p),
        "sim": lambda p: metrics.sim(gt_stack, p),
        KLD_TO_BASELINE: lambda p: metrics.kld(np.broadcast_to(base, p.shape), p),
    }
    out = {}
    for name, predictor in predictors.items():
        pred_stack = np.stack([_resize_map(predictor.predict(run, int(t)), size) for t in kept])
        table = common.copy()
        for column in SCORE_COLUMNS:
            table[column] = score[column](pred_stack) if column in scores else np.nan
        out[name] = table
    run.close()
    return out


# --------------------------------------------------------------------------------------------
# aggregation


def test_set_mean(table: pd.DataFrame, metric: str) -> float:
    """The test-set figure: per-frame mean over every evaluated frame."""
    return float(np.nanmean(table[metric].to_numpy()))


def acting_mean(table: pd.DataFrame, metric: str) -> float:
    """The acting figure: nan-mean over ``k`` frames within each run, then mean over runs."""
    acting = table[table["acting"]]
    if acting.empty:
        return float("nan")
    per_run = acting.groupby("run")[metric].apply(lambda s: np.nanmean(s.to_numpy()))
    return float(per_run.mean())


def drift_mean(table: pd.DataFrame, metric: str) -> float:
    """Per-frame mean over the CC(GT, run mean) < 0.3 subset (thesis Table 3.6)."""
    subset = table[table["drift"]]
    return float(np.nanmean(subset[metric].to_numpy())) if len(subset) else float("nan")


STATISTICS: dict[str, Callable[[pd.DataFrame, str], float]] = {
    "test": test_set_mean, "acting": acting_mean, "drift": drift_mean,
}


def _per_run_sums(table: pd.DataFrame, metric: str, subset: str
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs, and per run the sum and count of the finite ``metric`` values in ``subset``."""
    runs = np.array(sorted(table["run"].unique()))
    rows = table if subset == "test" else table[table[subset]]
    values = rows[metric].to_numpy(dtype=np.float64)
    finite = np.isfinite(values)
    index = np.searchsorted(runs, rows["run"].to_numpy())
    sums = np.bincount(index[finite], weights=values[finite], minlength=len(runs))
    counts = np.bincount(index[finite], minlength=len(runs)).astype(np.float64)
    return runs, sums, counts


def bootstrap_ci(table: pd.DataFrame, metric: str, statistic: str = "test", *,
                 n_boot: int = 1000, seed: int = 0, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of a statistic, resampling runs with replacement.

    Works on per-run sums and counts, so each of the ``n_boot`` draws costs O(runs): the
    test-set and drift figures are pooled per-frame means of the drawn runs, the acting figure
    the mean of the drawn runs' acting means.
    """
    if statistic not in STATISTICS:
        raise ValueError(f"unknown statistic {statistic!r}")
    runs, sums, counts = _per_run_sums(table, metric, statistic)
    draws = np.random.default_rng(seed).integers(0, len(runs), size=(n_boot, len(runs)))
    with np.errstate(invalid="ignore", divide="ignore"):
        if statistic == "acting":
            run_means = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
            drawn = run_means[draws]
            ok = np.isfinite(drawn)
            values = np.where(ok, drawn, 0).sum(axis=1) / ok.sum(axis=1)
        else:
            values = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return float("nan"), float("nan")
    alpha = (1 - level) / 2
    return float(np.quantile(values, alpha)), float(np.quantile(values, 1 - alpha))


def summary_row(table: pd.DataFrame, metrics_and_subsets: Iterable[tuple[str, str]], *,
                n_boot: int = 1000, seed: int = 0) -> dict[str, float]:
    """One results row: for each (metric, subset) the value and its ``_lo``/``_hi`` interval.

    Column names: ``<metric>`` for the test set, ``<metric>_acting``, ``<metric>_drift``.
    """
    row: dict[str, float] = {}
    for metric, subset in metrics_and_subsets:
        name = metric if subset == "test" else f"{metric}_{subset}"
        row[name] = STATISTICS[subset](table, metric)
        row[f"{name}_lo"], row[f"{name}_hi"] = bootstrap_ci(table, metric, subset,
                                                            n_boot=n_boot, seed=seed)
    return row


def per_run_means(table: pd.DataFrame, metrics_: Iterable[str] = METRIC_COLUMNS) -> pd.DataFrame:
    """Per-run nan-means of the metrics, with the run's conditions."""
    conditions = table.groupby("run")[["landscape", "time_of_day", "weather", "driver"]].first()
    means = table.groupby("run")[list(metrics_)].agg(lambda s: np.nanmean(s.to_numpy()))
    return conditions.join(means)


def by_condition(table: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Per-frame mean of ``metric`` per landscape, time of day and weather (thesis Fig. 3.21):
    ``mean, std, frames`` and ``runs`` (the test runs behind each value)."""
    parts = []
    for column in ("landscape", "time_of_day", "weather"):
        groups = table.groupby(column)
        grouped = groups[metric].agg(["mean", "std", "size"]).join(
            groups["run"].nunique().rename("runs"))
        grouped.index = pd.MultiIndex.from_product([[column], grouped.index],
                                                   names=["condition", "value"])
        parts.append(grouped)
    return pd.concat(parts).rename(columns={"size": "frames"})


# --------------------------------------------------------------------------------------------
# the baselines' rows of thesis Tables 3.6 and 3.8

#: (metric, subset) pairs of each table's columns.
TABLE_3_6_COLUMNS = (("cc", "test"), ("kld", "test"), ("ig", "test"),
                     ("cc", "drift"), ("kld", "drift"))
TABLE_3_8_COLUMNS = (("cc", "test"), ("kld", "test"), ("ig", "test"),
                     ("cc", "acting"), ("kld", "acting"), ("ig", "acting"))


def baseline_predictors(dataset: data.Dataset, *, sigma_frac: float = 0.25,
                        mean_map_step: int = 5, progress: bool = True
                        ) -> tuple[dict[str, ConstantPredictor], np.ndarray]:
    """The two baselines at the ground truth's resolution, and the mean training map (B)."""
    mean_map = mean_of_training_release_maps(dataset, step=mean_map_step, progress=progress)
    gaussian = baselines.centre_gaussian(*mean_map.shape, sigma_frac=sigma_frac)
    return ({"gaussian": ConstantPredictor("gaussian", gaussian),
             "mean_train_gt": ConstantPredictor("mean_train_gt", mean_map)}, mean_map)


def results_table(per_frame: dict[str, pd.DataFrame], columns: Iterable[tuple[str, str]], *,
                  n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """One row per predictor: each column's value with its 95% ``_lo``/``_hi`` interval."""
    rows = {name: summary_row(table, columns, n_boot=n_boot, seed=seed)
            for name, table in per_frame.items()}
    frame = pd.DataFrame.from_dict(rows, orient="index")
    frame.index.name = "baseline"
    return frame


def beside_reference(ours: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    """Our values next to the thesis's, column by column (``<col>`` and ``<col>_thesis``)."""
    parts = {}
    for column in reference.columns:
        if column.endswith("_sd"):
            continue
        if column in ours:
            parts[column] = ours[column]
        parts[f"{column}_thesis"] = reference[column]
    return pd.DataFrame(parts).reindex(ours.index)


def with_thesis_columns(ours: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    """``ours`` unchanged, followed by the thesis's value of each of its columns that the thesis
    reports, as ``<col>_thesis`` (references beside the results, never mixed into them)."""
    extra = {f"{c}_thesis": reference[c] for c in reference.columns
             if not c.endswith("_sd") and c in ours.columns}
    return ours.join(pd.DataFrame(extra), how="left")


def kld_comparison(per_frame: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """The original (float32 eps) and the double-eps KLD on the same predictions, per predictor:
    their means, the mean difference and the largest per-frame difference (nats)."""
    rows = {}
    for name, table in per_frame.items():
        diff = table["kld"] - table["kld_double_eps"]
        rows[name] = {"kld_original": table["kld"].mean(),
                      "kld_double_eps": table["kld_double_eps"].mean(),
                      "mean_difference": diff.mean(), "max_abs_difference": diff.abs().max()}
    return pd.DataFrame(rows).T


def baseline_statements(table_3_8: pd.DataFrame) -> pd.DataFrame:
    """The thesis's statements about the two baselines (Table 3.8) against this run's rows
    (:func:`results_table` with :data:`TABLE_3_8_COLUMNS`, rows ``gaussian``, ``mean_train_gt``).

    Decidable (:mod:`dreyeve.study.statements`) where the compared values' 95% bootstrap
    intervals are disjoint: for the acting claim, each baseline's acting and test intervals.

    Returns: DataFrame ``claim, thesis, ours, holds, decidable, reason`` (the results page's
    convention).
    """
    ref = thesis.TABLE_3_8_BASELINES
    g, m = table_3_8.loc["gaussian"], table_3_8.loc["mean_train_gt"]

    def apart(row_a: str, col_a: str, row_b: str, col_b: str) -> tuple[bool, str]:
        return statements.intervals_decide(
            statements.table_interval(table_3_8, row_a, col_a),
            statements.table_interval(table_3_8, row_b, col_b),
            f"{row_a} {col_a} vs {row_b} {col_b}")

    rows = [
        ("the mean training map correlates better with the ground truth than a centred "
         "Gaussian (Table 3.8, CC)",
         f"CC {ref.at['mean_train_gt', 'cc']:.2f} vs {ref.at['gaussian', 'cc']:.2f}",
         f"CC {m['cc']:.2f} vs {g['cc']:.2f}", bool(m["cc"] > g["cc"]),
         apart("mean_train_gt", "cc", "gaussian", "cc")),
        ("the mean training map diverges less from the ground truth than a centred Gaussian "
         "(Table 3.8, KLD)",
         f"KLD {ref.at['mean_train_gt', 'kld']:.2f} vs {ref.at['gaussian', 'kld']:.2f}",
         f"KLD {m['kld']:.2f} vs {g['kld']:.2f}", bool(m["kld"] < g["kld"]),
         apart("mean_train_gt", "kld", "gaussian", "kld")),
        ("both baselines correlate worse on acting sub-sequences than on the whole test set "
         "(Table 3.8)",
         f"CC {ref.at['mean_train_gt', 'cc_acting']:.2f} / {ref.at['gaussian', 'cc_acting']:.2f}"
         f" acting vs {ref.at['mean_train_gt', 'cc']:.2f} / {ref.at['gaussian', 'cc']:.2f}",
         f"CC {m['cc_acting']:.2f} / {g['cc_acting']:.2f} acting vs {m['cc']:.2f} / "
         f"{g['cc']:.2f}",
         bool(m["cc_acting"] < m["cc"] and g["cc_acting"] < g["cc"]),
         statements.all_decide([apart(b, "cc_acting", b, "cc")
                                for b in ("mean_train_gt", "gaussian")])),
    ]
    return statements.statements_table(rows)
