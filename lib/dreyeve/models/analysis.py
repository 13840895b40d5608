"""What the models learned (thesis Secs. 3.3.3-3.3.4, Table 3.8, Figs. 3.21, 3.23, 3.24) and the
truth checks only a synthetic world allows.

* Table 3.8 (:func:`table_3_8`): every predictor's CC / KLD / IG on the test frames and the
  acting sub-sequences, what kind of row it is, and the thesis's values of the row it stands
  for (:data:`TABLE_3_8_ROWS`).
* Fig. 3.21 (:func:`kld_by_condition`): the KLD of each branch per landscape, time of day and
  weather, and the mean baseline's per weather (thesis: rainy 1.53 < cloudy 1.61 < sunny 1.75).
* Fig. 3.23 (:func:`semantic_pass`, :func:`semantic_histograms`): the predicted and the ground
  truth maps, each normalised to maximum 1 and thresholded at the nine levels of Fig. 3.9,
  mask the frame's semantic labels; per level a histogram of the classes over every evaluated
  test frame (class shares); the nine averaged; Kendall's tau-b between the two bar series
  (thesis 0.51) and, on the synthetic world, each series against the classes under the true
  gaze points.
* Fig. 3.24 (:func:`clip_actions`, :func:`action_svm`): a linear SVM (C = 1) on the
  multi-branch model's last-layer activations (:meth:`dreyeve.models.MultiBranch.features`,
  unrolled), classifying the action of each clip: STILL where the car's trajectory label
  (:func:`dreyeve.analysis.trajectory.trajectory_labels`: speed below 5 km/h) is ``still`` on
  most of the clip's frames, LEFT / RIGHT where it is ``curving`` (smoothed course rate above
  5 deg/s) on most frames and the course changes by less / more than 0 degrees over the clip
  (course clockwise from North: a right turn raises it), STRAIGHT otherwise. Clips from the
  test runs, class-balanced, scored by cross-validation grouped by run (no run in both the
  training and the scoring folds); accuracy and the row-normalised confusion matrix.
* Truth checks: per driver, the share of the predicted / ground-truth map's mass and of the
  true gaze samples on each class group (:func:`driver_preferences`); the ceiling
  (:class:`ExpectedMapPredictor`) and each model's share of the gap it closes between the mean
  baseline and that ceiling (:func:`gap_to_ceiling`).

The ceiling is the world's own attention density: for each evaluated frame, the expected Eq. 3.1
map of the synthetic driver model, the mean of the oracle maps of many other draws of the same
driver's gaze in the same world (written by :func:`dreyeve.synth.write_expected_maps` into
``_truth/expected_maps/``; the file format is :func:`load_expected_maps`'s).
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from scipy import stats as sps

from .. import data, thesis
from ..analysis import attention
from ..analysis.segmentation import SegmentationSource
from ..analysis.trajectory import run_trajectories
from ..data import CITYSCAPES_CLASSES, truth
from ..evaluation import protocol as protocol_module
from ..preprocess.clips import ClipDataset
from ..study import cache
from ..study.progress import progress_bar
from .bottom_up import STAND_INS
from .training import collate_samples

# --------------------------------------------------------------------------------------------
# Table 3.8

#: Our predictor names -> (kind of row, the Table 3.8 row of the thesis it stands for).
TABLE_3_8_ROWS: dict[str, tuple[str, str]] = {
    "gaussian": ("baseline", "gaussian"),
    "mean_train_gt": ("baseline", "mean_train_gt"),
    **{name: ("unsupervised bottom-up stand-in (not the cited method)", row)
       for name, row in STAND_INS.items()},
    "mlnet": ("re-implementation: MLNet-like (idea of the paper, small)", "mlnet"),
    "rmdn": ("re-implementation: RMDN-like (idea of the paper, small)", "rmdn"),
    "palazzi_2017": ("this project's Sec. 3.2 model (notebook 06)", "palazzi_2017"),
    "multi_branch": ("this project's multi-branch model (notebook 07)", "multi_branch"),
    "expected_map": ("ceiling: the synthetic driver model's expected map", ""),
}


def table_3_8(per_frame: Mapping[str, pd.DataFrame], *, n_boot: int, seed: int) -> pd.DataFrame:
    """Table 3.8: one row per predictor (in the order of :data:`TABLE_3_8_ROWS`, others after),
    CC / KLD / IG on the test frames and the acting sub-sequences with 95% bootstrap intervals,
    ``kind``, ``thesis_row`` and the thesis's values of that row as ``<col>_thesis``."""
    order = [n for n in TABLE_3_8_ROWS if n in per_frame] + \
        [n for n in per_frame if n not in TABLE_3_8_ROWS]
    table = protocol_module.results_table({n: per_frame[n] for n in order},
                                          protocol_module.TABLE_3_8_COLUMNS, n_boot=n_boot,
                                          seed=seed)
    table.index.name = "model"
    table.insert(0, "kind", [TABLE_3_8_ROWS.get(n, ("beyond the thesis", ""))[0] for n in order])
    rows = [TABLE_3_8_ROWS.get(n, ("", ""))[1] for n in order]
    table.insert(1, "thesis_row", rows)
    for column in thesis.TABLE_3_8.columns:
        table[f"{column}_thesis"] = [thesis.TABLE_3_8.at[r, column]
                                     if r in thesis.TABLE_3_8.index else math.nan for r in rows]
    return table


def _better(column: str, a: float, b: float) -> bool:
    return bool(a < b) if column.startswith("kld") else bool(a > b)


def competitor_statements(table: pd.DataFrame, near_mean: pd.DataFrame | None = None, *,
                          model: str = "multi_branch") -> pd.DataFrame:
    """Sec. 3.3.3's claims about Table 3.8 against ``table`` (:func:`table_3_8`) and the RMDN
    check ``near_mean`` (:func:`dreyeve.models.rmdn.kld_to_reference`).

    Rules: "best on all test sequences" / "on acting": ``model`` better than every other row in
    each of CC, KLD, IG; "RMDN beats MLNet in KLD and IG"; "RMDN close to the mean": its mean
    KLD to the mean training map below its KLD to the ground truth; "bottom-up far behind":
    every stand-in's CC below the learned models' (MLNet, RMDN, ``model``).

    Returns: DataFrame ``claim, thesis, ours, holds``.
    """
    ref = thesis.TABLE_3_8
    rows = []
    others = [n for n in table.index if n != model]
    for subset in ("", "_acting"):
        for metric in ("cc", "kld", "ig"):
            column = f"{metric}{subset}"
            values = table[column].drop(index=model).dropna()
            if values.empty:
                continue
            best = values.idxmin() if metric == "kld" else values.idxmax()
            label = "acting sub-sequences" if subset else "test sequences"
            rest = ref[column].drop(index="multi_branch")
            next_best = rest.min() if metric == "kld" else rest.max()
            rows.append((f"multi-branch is the best model on the {label} in {metric.upper()} "
                         f"(Table 3.8)",
                         f"{ref.at['multi_branch', column]:.2f} (next best {next_best:.2f})",
                         f"{table.at[model, column]:.3f} vs {best} {values[best]:.3f}",
                         all(_better(column, table.at[model, column], table.at[o, column])
                             for o in others if np.isfinite(table.at[o, column]))))
    if {"rmdn", "mlnet"} <= set(table.index):
        for metric in ("kld", "ig"):
            rows.append((f"RMDN outperforms MLNet in {metric.upper()} (Table 3.8)",
                         f"{ref.at['rmdn', metric]:.2f} vs {ref.at['mlnet', metric]:.2f}",
                         f"{table.at['rmdn', metric]:.3f} vs {table.at['mlnet', metric]:.3f}",
                         _better(metric, table.at["rmdn", metric], table.at["mlnet", metric])))
    if near_mean is not None and "rmdn" in near_mean.index:
        r = near_mean.loc["rmdn"]
        rows.append(("RMDN's predictions sit closer to the mean training map than to the ground "
                     "truth (mean KLD, Sec. 3.3.3)",
                     f"KLD to the mean {thesis.RMDN_KLD_TO_MEAN:.2f} vs to the GT "
                     f"{ref.at['rmdn', 'kld']:.2f}",
                     f"{r['kld_to_mean']:.3f} vs {r['kld_to_ground_truth']:.3f}",
                     bool(r["closer_to_mean"])))
    stand_ins = [n for n in STAND_INS if n in table.index]
    learned = [n for n in ("mlnet", "rmdn", model) if n in table.index]
    if stand_ins and learned:
        top = max(table.at[n, "cc"] for n in stand_ins)
        low = min(table.at[n, "cc"] for n in learned)
        rows.append(("the bottom-up approaches are far behind the learned models (CC, Table 3.8)",
                     f"CC at most {ref.loc[list(STAND_INS.values()), 'cc'].max():.2f} vs at "
                     f"least {ref.loc[['mlnet', 'rmdn', 'multi_branch'], 'cc'].min():.2f}",
                     f"CC at most {top:.3f} (stand-ins) vs at least {low:.3f}",
                     bool(top < low)))
    return pd.DataFrame(rows, columns=["claim", "thesis", "ours", "holds"])


# --------------------------------------------------------------------------------------------
# Fig. 3.21


def kld_by_condition(per_frame: Mapping[str, pd.DataFrame], metric: str = "kld") -> pd.DataFrame:
    """Fig. 3.21's numbers: per predictor (e.g. the branches I, F, S, I+F+S and the mean
    baseline) the per-frame mean of ``metric`` per landscape, time of day and weather
    (:func:`dreyeve.evaluation.protocol.by_condition`), long: ``model, condition, value, mean,
    std, frames``, and the thesis's mean-baseline KLD per weather beside
    (``thesis_mean_baseline``)."""
    parts = []
    for name, table in per_frame.items():
        part = protocol_module.by_condition(table, metric).reset_index()
        part.insert(0, "model", name)
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    out["thesis_mean_baseline"] = [
        thesis.KLD_BY_WEATHER.get(v, math.nan) if c == "weather" else math.nan
        for c, v in zip(out["condition"], out["value"], strict=True)]
    return out


def _condition_value(table: pd.DataFrame, model: str, condition: str, value: str) -> float:
    hit = table[(table["model"] == model) & (table["condition"] == condition)
                & (table["value"] == value)]
    return float(hit["mean"].iloc[0]) if len(hit) else math.nan


# --------------------------------------------------------------------------------------------
# Fig. 3.23 and the per-driver truth check

#: Class groups of the per-driver check (the synthetic drivers' individual weights: vehicles,
#: people, traffic lights, traffic signs), and the road.
CLASS_GROUPS: dict[str, tuple[str, ...]] = {
    "vehicles": ("car", "truck", "bus", "train", "motorcycle", "bicycle"),
    "people": ("person", "rider"),
    "traffic light": ("traffic light",),
    "traffic sign": ("traffic sign",),
    "road": ("road",),
}


def _group_index() -> dict[str, np.ndarray]:
    return {g: np.array([CITYSCAPES_CLASSES.index(c) for c in names])
            for g, names in CLASS_GROUPS.items()}


@dataclass
class SemanticPass:
    """What :func:`semantic_pass` gathers over the evaluated test frames.

    prediction, ground_truth: (T, C) class pixel counts inside the thresholded maps (T = the
    nine thresholds). true_gaze: (C,) counts of the classes under the true gaze samples (None
    off the synthetic world). drivers: per driver and source (``prediction``,
    ``ground_truth``, ``true_gaze``) the mean share of map mass (or of samples) on each class
    group of :data:`CLASS_GROUPS`, with the frames (or samples) behind it.
    """

    prediction: np.ndarray
    ground_truth: np.ndarray
    true_gaze: np.ndarray | None
    drivers: pd.DataFrame
    frames: int
    thresholds: tuple[float, ...] = attention.THRESHOLDS


def _true_gaze_labels(root, number: int, frames: set[int]) -> np.ndarray:
    """Class ids under the true gaze samples of ``frames`` of a run (roof px of their frame)."""
    gaze = truth.true_gaze(root, number)
    labels = truth.load_labels(root, number)
    keep = gaze["frame_gar"].isin(frames) & np.isfinite(gaze["x"]) & np.isfinite(gaze["y"])
    g = gaze[keep]
    h, w = labels.shape[1:]
    x = np.round(g["x"].to_numpy()).astype(np.int64)
    y = np.round(g["y"].to_numpy()).astype(np.int64)
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    return labels[g["frame_gar"].to_numpy()[inside], y[inside], x[inside]].astype(np.int64)


def semantic_pass(dataset: data.Dataset, predictor, segmentation: SegmentationSource, *,
                  size: tuple[int, int], frame_step: int = 1,
                  test_protocol: protocol_module.Protocol = protocol_module.Protocol(),
                  with_truth: bool | None = None, progress: bool = False) -> SemanticPass:
    """One pass over the protocol's test frames (every ``frame_step``-th of each run's): the
    class histograms of the predicted and of the ground-truth map (:func:`dreyeve.analysis.
    attention.class_histograms` on the labels of ``segmentation`` at ``size``), the per-driver
    class-group shares and, on the synthetic world (``with_truth``: default when ``_truth/``
    exists), the classes under the true gaze samples of the same frames."""
    with_truth = truth.truth_available(dataset.root) if with_truth is None else with_truth
    n_classes = len(CITYSCAPES_CLASSES)
    counts = {"prediction": np.zeros((len(attention.THRESHOLDS), n_classes), np.int64),
              "ground_truth": np.zeros((len(attention.THRESHOLDS), n_classes), np.int64)}
    gaze_counts = np.zeros(n_classes, np.int64) if with_truth else None
    groups = _group_index()
    rows, n_frames = [], 0
    missing = dataset.missing_gt()
    for number in progress_bar(test_protocol.select_runs(dataset), desc="semantic histograms",
                               enabled=progress):
        run = dataset.run(number)
        bad = set(missing.loc[missing["run"] == number, "frame"].tolist())
        frames = [f for f in list(test_protocol.frames(run.n_frames))[::frame_step]
                  if f not in bad]
        if not frames:
            continue
        wanted = set(frames)
        for f, gt in run.saliency_frames(frames[0], frames[-1] + 1,
                                         test_protocol.step * frame_step, size):
            if f not in wanted or not np.any(gt):
                continue
            labels = segmentation.labels(number, f, size)
            pred = protocol_module.resize_map(predictor.predict(run, f), size)
            for source, m in (("prediction", pred), ("ground_truth", gt)):
                counts[source] += attention.class_histograms(labels, m)
                p = attention.normalise_sum(m)
                mass = np.bincount(labels.ravel().astype(np.int64), weights=p.ravel(),
                                   minlength=256)[:n_classes]
                rows.append({"driver": run.design.driver, "source": source,
                             **{g: float(mass[idx].sum()) for g, idx in groups.items()}})
            n_frames += 1
        if with_truth:
            ids = _true_gaze_labels(dataset.root, number, wanted)
            ids = ids[(ids >= 0) & (ids < n_classes)]
            gaze_counts += np.bincount(ids, minlength=n_classes)
            shares = {g: float(np.isin(ids, idx).mean()) if ids.size else math.nan
                      for g, idx in groups.items()}
            rows.append({"driver": run.design.driver, "source": "true_gaze", "weight": ids.size,
                         **shares})
        run.close()
    table = pd.DataFrame(rows)
    if "weight" not in table:
        table["weight"] = np.nan
    table["weight"] = table["weight"].fillna(1.0)
    drivers = _weighted_means(table)
    return SemanticPass(counts["prediction"], counts["ground_truth"], gaze_counts, drivers,
                        n_frames)


def _weighted_means(table: pd.DataFrame) -> pd.DataFrame:
    if table.empty:
        return pd.DataFrame(columns=["driver", "source", "n", *CLASS_GROUPS])
    out = []
    for (driver, source), part in table.groupby(["driver", "source"]):
        w = part["weight"].to_numpy(np.float64)
        row = {"driver": driver, "source": source, "n": int(w.sum())}
        for g in CLASS_GROUPS:
            v = part[g].to_numpy(np.float64)
            ok = np.isfinite(v) & (w > 0)
            row[g] = float(np.average(v[ok], weights=w[ok])) if ok.any() else math.nan
        out.append(row)
    return pd.DataFrame(out)


def mean_shares(counts: np.ndarray) -> np.ndarray:
    """(T, C) counts -> (C,) class shares averaged over the thresholds (empty levels left
    out); (C,) counts -> their shares."""
    c = np.asarray(counts, np.float64)
    if c.ndim == 1:
        return c / c.sum() if c.sum() > 0 else np.full_like(c, np.nan)
    shares = attention.class_shares(c)
    ok = np.isfinite(shares).all(axis=1)
    return shares[ok].mean(axis=0) if ok.any() else np.full(c.shape[1], np.nan)


def kendall(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Kendall's tau-b and its two-sided p-value between two bar series (NaNs left out)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return math.nan, math.nan
    result = sps.kendalltau(a[ok], b[ok])
    return float(result.statistic), float(result.pvalue)


def semantic_histograms(sp: SemanticPass) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Fig. 3.23's bars and their agreement.

    Returns: per class ``ground_truth``, ``prediction`` (shares averaged over the nine
    thresholds) and ``true_gaze`` (share of the true gaze samples, synthetic world only); and
    the Kendall tau-b (with p-value) of prediction vs ground truth, prediction vs true gaze and
    ground truth vs true gaze.
    """
    bars = pd.DataFrame({"ground_truth": mean_shares(sp.ground_truth),
                         "prediction": mean_shares(sp.prediction)},
                        index=pd.Index(CITYSCAPES_CLASSES, name="class"))
    pairs = [("prediction", "ground_truth")]
    if sp.true_gaze is not None:
        bars["true_gaze"] = mean_shares(sp.true_gaze)
        pairs += [("prediction", "true_gaze"), ("ground_truth", "true_gaze")]
    taus = []
    for a, b in pairs:
        tau, p = kendall(bars[a], bars[b])
        taus.append({"series": f"{a} vs {b}", "kendall_tau": tau, "p_value": p,
                     "thesis": thesis.SEMANTIC_KENDALL_TAU if (a, b) == pairs[0] else math.nan})
    return bars, pd.DataFrame(taus).set_index("series")


def driver_preferences(sp: SemanticPass) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The per-driver truth check: does the model recover each driver's preferences?

    Returns: per driver and class group the share of the true gaze samples, of the ground
    truth's and of the prediction's map mass on the group (``true_gaze``, ``ground_truth``,
    ``prediction``) with each one's deviation from the drivers' mean; and per group the
    Kendall tau across drivers of the prediction's and of the ground truth's shares against the
    true gaze's, and the share of drivers whose predicted deviation has the true deviation's
    sign (``sign_agreement``).
    """
    long = sp.drivers.melt(id_vars=["driver", "source", "n"], var_name="group",
                           value_name="share")
    wide = long.pivot_table(index=["driver", "group"], columns="source", values="share")
    wide.columns.name = None
    for source in [c for c in ("true_gaze", "ground_truth", "prediction") if c in wide]:
        wide[f"{source}_deviation"] = wide[source] - wide.groupby(level="group")[source].transform(
            "mean")
    summary = []
    for group in CLASS_GROUPS:
        part = wide.xs(group, level="group") if group in wide.index.get_level_values(
            "group") else pd.DataFrame()
        row = {"group": group, "drivers": len(part)}
        if "true_gaze" in part and len(part) >= 3:
            row["tau_prediction_vs_truth"], _ = kendall(part["prediction"], part["true_gaze"])
            row["tau_ground_truth_vs_truth"], _ = kendall(part["ground_truth"],
                                                          part["true_gaze"])
            dev_t, dev_p = part["true_gaze_deviation"], part["prediction_deviation"]
            ok = np.isfinite(dev_t) & np.isfinite(dev_p)
            row["sign_agreement"] = float((np.sign(dev_t[ok]) == np.sign(dev_p[ok])).mean()) \
                if ok.any() else math.nan
        else:
            row.update(tau_prediction_vs_truth=math.nan, tau_ground_truth_vs_truth=math.nan,
                       sign_agreement=math.nan)
        summary.append(row)
    return wide, pd.DataFrame(summary).set_index("group")


# --------------------------------------------------------------------------------------------
# Fig. 3.24: driving actions from the network's activations

#: The actions of Fig. 3.24, in its order.
ACTIONS = ("STRAIGHT", "LEFT", "RIGHT", "STILL")
#: Clips at least this many of a class are kept for the SVM (fewer: the class is left out).
MIN_CLIPS_PER_ACTION = 4


def clip_action(trajectory: Sequence[str], heading_change_deg: float) -> str:
    """The action of one clip from its frames' trajectory labels (``still`` / ``straight`` /
    ``curving``) and the course change over it (degrees, clockwise positive): STILL or a turn
    where that label holds on most frames (ties: the first in still, curving, straight order),
    the turn RIGHT for a positive change, LEFT otherwise; STRAIGHT else."""
    labels = np.asarray(trajectory)
    counts = {k: int(np.sum(labels == k)) for k in ("still", "curving", "straight")}
    majority = max(counts, key=lambda k: counts[k])
    if majority == "still":
        return "STILL"
    if majority == "curving":
        return "RIGHT" if heading_change_deg > 0 else "LEFT"
    return "STRAIGHT"


def clip_actions(dataset: data.Dataset, runs: Sequence[int] | None = None, *,
                 clip_length: int = 16, frame_step: int = 5) -> pd.DataFrame:
    """The action of every clip ending at frames ``clip_length - 1, + frame_step, ...`` of
    ``runs`` (default: the test runs), by the rule of the module docstring.

    Returns: ``run, frame, action, heading_change_deg, speed_kmh`` (at the clip's last frame).
    """
    runs = list(runs if runs is not None else protocol_module.Protocol().select_runs(dataset))
    trajectories = run_trajectories(dataset, runs)
    rows = []
    for number, part in trajectories.groupby("run"):
        part = part.sort_values("frame")
        labels = part["trajectory"].to_numpy()
        course = np.rad2deg(np.unwrap(np.deg2rad(part["course_deg"].to_numpy(np.float64))))
        speed = part["speed_kmh"].to_numpy(np.float64)
        frames = part["frame"].to_numpy()
        for i in range(clip_length - 1, len(frames), frame_step):
            change = float(course[i] - course[i - clip_length + 1])
            rows.append({"run": int(number), "frame": int(frames[i]),
                         "action": clip_action(labels[i - clip_length + 1:i + 1], change),
                         "heading_change_deg": change, "speed_kmh": float(speed[i])})
    return pd.DataFrame(rows, columns=["run", "frame", "action", "heading_change_deg",
                                       "speed_kmh"])


def balanced_clips(actions: pd.DataFrame, *, max_per_action: int,
                   min_per_action: int = MIN_CLIPS_PER_ACTION) -> pd.DataFrame:
    """The same number of clips of every action that has at least ``min_per_action``: the
    smallest such count (at most ``max_per_action``), evenly spaced over each action's clips in
    (run, frame) order."""
    counts = actions["action"].value_counts()
    kept = [a for a in ACTIONS if counts.get(a, 0) >= min_per_action]
    if not kept:
        return actions.iloc[:0]
    n = int(min(max_per_action, min(counts[a] for a in kept)))
    parts = []
    for action in kept:
        rows = actions[actions["action"] == action].sort_values(["run", "frame"])
        picked = np.unique(np.linspace(0, len(rows) - 1, n).round().astype(int))
        parts.append(rows.iloc[picked])
    return pd.concat(parts, ignore_index=True)


def clip_features(model: torch.nn.Module, dataset: data.Dataset, spec,
                  samples: Sequence[tuple[int, int]], *, batch_size: int = 16,
                  progress: bool = False) -> np.ndarray:
    """(N, D) float32 last-layer activations (``model.features``, unrolled) of the centre-crop,
    un-mirrored clips ending at ``samples`` = (run, frame) of the test split's runs."""
    runs = sorted({r for r, _ in samples})
    clips = ClipDataset(dataset, "test", spec, runs=runs, augment=False)
    device = next(model.parameters()).device
    model.eval()
    out = []
    with torch.inference_mode():
        for start in progress_bar(range(0, len(samples), batch_size), desc="activations",
                                  enabled=progress):
            part = samples[start:start + batch_size]
            batch = collate_samples([clips.clip(r, f, crop=spec.centre_crop, mirror=False)
                                     for r, f in part], device)
            out.append(model.features(batch).flatten(1).to("cpu", torch.float32).numpy())
    return np.concatenate(out) if out else np.zeros((0, 0), np.float32)


@dataclass
class ActionSVM:
    """What :func:`action_svm` measured."""

    accuracy: float
    chance: float
    confusion: pd.DataFrame  # rows: true action, columns: predicted, each row summing to 1
    counts: pd.DataFrame  # the same, clip counts
    predictions: pd.DataFrame  # run, frame, action, predicted
    folds: int
    binomial_p: float  # accuracy against chance, one-sided binomial test
    notes: list[str] = field(default_factory=list)


def action_svm(features: np.ndarray, clips: pd.DataFrame, *, C: float = 1.0, folds: int = 5,
               seed: int = 0) -> ActionSVM:
    """A linear SVM (``LinearSVC(C)`` after standardising each feature on the training folds)
    classifying ``clips["action"]`` from ``features`` (N, D), scored by cross-validation grouped
    by run (``GroupKFold`` with min(``folds``, runs) folds): every clip is predicted by an SVM
    that saw no clip of its run."""
    from sklearn.model_selection import GroupKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import LinearSVC

    labels = clips["action"].to_numpy()
    groups = clips["run"].to_numpy()
    present = [a for a in ACTIONS if a in set(labels)]
    notes = []
    n_groups = len(np.unique(groups))
    if len(present) < 2 or n_groups < 2:
        notes.append(f"{len(present)} action(s) over {n_groups} run(s): no SVM can be scored")
        empty = pd.DataFrame(np.nan, index=pd.Index(present, name="true"), columns=present)
        return ActionSVM(math.nan, math.nan, empty, empty, clips.assign(predicted=""), 0,
                         math.nan, notes)
    k = min(folds, n_groups)
    predicted = np.empty(len(labels), dtype=object)
    splits = list(GroupKFold(n_splits=k).split(features, labels, groups))

    def fold(split: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
        train, test = split
        if len(set(labels[train])) < 2:
            return np.full(len(test), labels[train][0], dtype=object)
        svm = make_pipeline(StandardScaler(), LinearSVC(C=C, max_iter=20000, random_state=seed))
        svm.fit(features[train], labels[train])
        return svm.predict(features[test])

    # liblinear releases the GIL: the folds fit side by side in threads (each fold's SVM is
    # the same whatever runs beside it)
    with ThreadPoolExecutor(max(1, min(k, os.cpu_count() or 1))) as pool:
        for (train, test), fold_predictions in zip(splits, pool.map(fold, splits), strict=True):
            if len(set(labels[train])) < 2:
                notes.append("a fold's training clips held one action only")
            predicted[test] = fold_predictions
    counts = pd.crosstab(pd.Series(labels, name="true"), pd.Series(predicted, name="predicted"))
    counts = counts.reindex(index=present, columns=present, fill_value=0)
    confusion = counts.div(counts.sum(axis=1).replace(0, np.nan), axis=0)
    correct = int((predicted == labels).sum())
    chance = 1.0 / len(present)
    p = float(sps.binomtest(correct, len(labels), chance, alternative="greater").pvalue)
    return ActionSVM(correct / len(labels), chance, confusion, counts,
                     clips.assign(predicted=predicted), k, p, notes)


# --------------------------------------------------------------------------------------------
# the ceiling: the driver model's expected map


#: Folder of the expected maps under the synthetic world's ``_truth/``: ``<run:02d>.npz`` each.
EXPECTED_MAPS_DIR = "expected_maps"
#: The truth files of a run whose bytes the expected maps were drawn from (world, cameras, gaze).
EXPECTED_MAPS_SOURCES = ("meta.json", "frames.npz", "gaze.npz")


def expected_maps_path(root, run: int) -> Path:
    """``ROOT/_truth/expected_maps/<run:02d>.npz``."""
    return Path(root) / data.TRUTH_DIR / EXPECTED_MAPS_DIR / f"{int(run):02d}.npz"


def truth_source_digest(root, run: int) -> str:
    """Hash of the bytes of the run's truth files the expected maps depend on
    (:data:`EXPECTED_MAPS_SOURCES`): a regenerated world makes older expected maps stale."""
    digest = hashlib.sha256()
    for name in EXPECTED_MAPS_SOURCES:
        digest.update(name.encode())
        digest.update((truth.truth_dir(root, run) / name).read_bytes())
    return digest.hexdigest()[:20]


@dataclass(frozen=True)
class ExpectedMaps:
    """The expected maps of one run, as :func:`dreyeve.synth.write_expected_maps` wrote them.

    ``frames`` (F,) 0-based garmin frames; ``maps`` (F, h, w) float32, each the mean over the
    draws of the frame's oracle map normalised to sum 1, then rescaled to maximum 1 (all zero
    where no draw had a gaze point: ``counts`` 0); ``counts`` (F,) draws that contributed;
    ``split_half_cc`` (F,) CC between the means of the odd and of the even draws (how settled
    the Monte Carlo mean is); ``convergence`` (2, 2, F): rows the odd draws' mean and the full
    mean, columns CC and KLD, against the release's own draw (draw 0) at the maps' size (NaN where
    a draw had no gaze point); ``draws`` the draws made; ``map_scale`` the maps' size over the
    roof video's; ``source_digest`` :func:`truth_source_digest` when they were drawn; ``path``
    the file.
    """

    frames: np.ndarray
    maps: np.ndarray
    counts: np.ndarray
    split_half_cc: np.ndarray
    convergence: np.ndarray
    draws: int
    map_scale: float
    source_digest: str
    path: Path

    def is_fresh(self, root) -> bool:
        return self.source_digest == truth_source_digest(root, int(self.path.stem))

    def map_of(self, frame: int) -> np.ndarray:
        """(h, w) float32 expected map of ``frame`` (uniform where no draw had a gaze point)."""
        hit = np.searchsorted(self.frames, int(frame))
        if hit >= len(self.frames) or self.frames[hit] != int(frame):
            raise KeyError(f"{self.path}: frame {frame} has no expected map (frames "
                           f"{self.frames[0]}..{self.frames[-1]} every "
                           f"{int(np.diff(self.frames[:2])[0]) if len(self.frames) > 1 else 1}); "
                           "write them for the protocol's frames")
        if self.counts[hit] == 0:
            return np.full(self.maps.shape[1:], 1.0, np.float32)
        return self.maps[hit]


def load_expected_maps(root, run: int) -> ExpectedMaps:
    """Read ``ROOT/_truth/expected_maps/<run:02d>.npz`` (:func:`expected_maps_path`).

    Raises: FileNotFoundError naming the file when it is absent; ValueError naming it when it
    lacks a field."""
    path = expected_maps_path(root, run)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no expected maps; dreyeve.synth.write_expected_maps "
                                "draws them (synthetic world only)")
    with np.load(path, allow_pickle=False) as z:
        fields = ("frames", "maps", "counts", "split_half_cc", "convergence", "draws",
                  "map_scale", "source_digest")
        absent = [f for f in fields if f not in z.files]
        if absent:
            raise ValueError(f"{path}: not an expected-maps file (missing {absent})")
        return ExpectedMaps(z["frames"].astype(np.int64), z["maps"].astype(np.float32),
                            z["counts"].astype(np.int64), z["split_half_cc"].astype(np.float64),
                            z["convergence"].astype(np.float64), int(z["draws"]), float(z["map_scale"]), str(z["source_digest"]), path)


@dataclass
class ExpectedMapPredictor:
    """The ceiling: each frame's expected map under the synthetic driver model
    (:class:`ExpectedMaps`), read from ``_truth/expected_maps/``. A
    :class:`dreyeve.evaluation.protocol.Predictor`; synthetic world only.

    Raises (at construction): FileNotFoundError when a run's file is missing; ValueError when it
    was drawn from another world (the run's truth files changed since)."""

    root: str
    runs: tuple[int, ...]
    name: str = "expected_map"
    version: str = field(init=False)
    _maps: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        files = {}
        for run in self.runs:
            maps = load_expected_maps(self.root, run)
            if not maps.is_fresh(self.root):
                raise ValueError(f"{maps.path}: drawn from another version of run {run}'s truth "
                                 "(the world was regenerated); draw them again")
            files[int(run)] = hashlib.sha256(maps.path.read_bytes()).hexdigest()[:20]
        self.version = cache.make_key(code=(sys.modules[__name__],), files=files)

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        if run.number not in self._maps:
            if run.number not in self.runs:
                raise KeyError(f"run {run.number}: not among the expected maps' runs {self.runs}")
            self._maps = {run.number: load_expected_maps(self.root, run.number)}
        return self._maps[run.number].map_of(frame)


def gap_to_ceiling(table: pd.DataFrame, *, baseline: str = "mean_train_gt",
                   ceiling: str = "expected_map", columns: Sequence[str] = ("cc", "kld")
                   ) -> pd.DataFrame:
    """Each model's share of the gap between ``baseline`` and ``ceiling`` it closes:
    ``(model - baseline) / (ceiling - baseline)`` for CC, the same with the signs of "lower is
    better" for KLD (1: as good as the ceiling, 0: no better than the baseline, negative:
    worse). NaN where the ceiling is not better than the baseline.

    Args:
        table: rows per predictor with ``columns`` (e.g. :func:`table_3_8`).
    """
    out = pd.DataFrame(index=table.index)
    for column in columns:
        base, top = table.at[baseline, column], table.at[ceiling, column]
        span = (base - top) if column.startswith("kld") else (top - base)
        out[column] = table[column]
        if not np.isfinite(span) or span <= 0:
            out[f"{column}_gap_share"] = math.nan
        elif column.startswith("kld"):
            out[f"{column}_gap_share"] = (base - table[column]) / span
        else:
            out[f"{column}_gap_share"] = (table[column] - base) / span
    out["baseline"], out["ceiling"] = baseline, ceiling
    if "kind" in table:
        out.insert(0, "kind", table["kind"])
    return out


# --------------------------------------------------------------------------------------------
# the statements of notebook 09


def analysis_statements(*, conditions: pd.DataFrame, model: str, baseline: str,
                        speed: pd.DataFrame | None, taus: pd.DataFrame | None,
                        svm: ActionSVM | None) -> pd.DataFrame:
    """Secs. 3.3.3's model-analysis claims against this run's numbers.

    Rules: highway easier than downtown: ``model``'s mean KLD lower on Highway than Downtown;
    evening more reliable: lower on Evening than Morning and Night; rainy easier: lower on Rainy
    than Cloudy and Sunny, for ``model`` and for the mean baseline (the thesis's measurement);
    spread shrinks with speed: Kendall's tau of the prediction's det(Sigma) against the speed
    range negative and the fastest non-empty range below the slowest; Kendall 0.51: tau of the
    predicted vs the ground-truth bars positive with p < 0.05; SVM 90%: accuracy above chance
    (one-sided binomial p < 0.01) - its value beside the thesis's.

    Returns: DataFrame ``claim, thesis, ours, holds``.
    """
    rows = []

    def kld(m: str, c: str, v: str) -> float:
        return _condition_value(conditions, m, c, v)

    hw, dt = kld(model, "landscape", "Highway"), kld(model, "landscape", "Downtown")
    rows.append(("attention is easier to predict on the highway than downtown (Fig. 3.21)",
                 "lower KLD on Highway", f"KLD Highway {hw:.3f} vs Downtown {dt:.3f}",
                 bool(hw < dt)))
    ev = kld(model, "time_of_day", "Evening")
    mo, ni = kld(model, "time_of_day", "Morning"), kld(model, "time_of_day", "Night")
    rows.append(("the model is more reliable in the evening than in the morning or at night "
                 "(Fig. 3.21)", "lowest KLD in the Evening",
                 f"KLD Evening {ev:.3f}, Morning {mo:.3f}, Night {ni:.3f}",
                 bool(ev < mo and ev < ni)))
    for who, label in ((model, "the model"), (baseline, "the mean baseline")):
        ra, cl, su = (kld(who, "weather", w) for w in ("Rainy", "Cloudy", "Sunny"))
        ref = thesis.KLD_BY_WEATHER
        rows.append((f"rainy weather is easier to model ({label}, KLD by weather, Sec. 3.3.3)",
                     f"mean baseline: Rainy {ref['Rainy']:.2f} < Cloudy {ref['Cloudy']:.2f} < "
                     f"Sunny {ref['Sunny']:.2f}",
                     f"Rainy {ra:.3f}, Cloudy {cl:.3f}, Sunny {su:.3f}",
                     bool(ra < cl and ra < su)))
    if speed is not None:
        shown, holds = attention.spread_shrinks_with_speed(speed["det_sigma_prediction"])
        rows.append(("the predicted map's spread shrinks as speed grows (Fig. 3.22)",
                     "det(Sigma) decreases with speed", shown, holds))
    if taus is not None and len(taus):
        tau, p = taus["kendall_tau"].iloc[0], taus["p_value"].iloc[0]
        rows.append(("predicted and ground-truth maps agree on the classes' relative importance "
                     "(Kendall tau, Fig. 3.23)", f"tau {thesis.SEMANTIC_KENDALL_TAU:.2f}",
                     f"tau {tau:.2f} (p {p:.3g})", bool(tau > 0 and p < 0.05)))
    if svm is not None:
        rows.append(("a linear SVM tells the driving actions apart from the network's "
                     "activations (Fig. 3.24)", f"accuracy {thesis.ACTION_SVM_ACCURACY:.0%}",
                     f"accuracy {svm.accuracy:.1%} over {len(svm.confusion)} actions (chance "
                     f"{svm.chance:.0%}, binomial p {svm.binomial_p:.2g})",
                     bool(np.isfinite(svm.accuracy) and svm.binomial_p < 0.01)))
    return pd.DataFrame(rows, columns=["claim", "thesis", "ours", "holds"])


def truth_statements(taus: pd.DataFrame, drivers: pd.DataFrame,
                     gap: pd.DataFrame | None = None, *, model: str = "multi_branch",
                     ceiling: str = "expected_map") -> pd.DataFrame:
    """The synthetic world's truth checks as statements (no thesis counterpart): the predicted
    classes rank like those under the true gaze (tau > 0, p < 0.05); the model ranks the drivers
    by their vehicle preference like the truth (tau > 0 across drivers); the ceiling (the
    driver model's expected map) beats every other row of ``gap`` in CC and KLD; the model
    closes part of the gap to it (CC and KLD gap share above 0)."""
    rows = []
    key = "prediction vs true_gaze"
    if key in taus.index:
        tau, p = taus.at[key, "kendall_tau"], taus.at[key, "p_value"]
        rows.append(("the predicted maps rank the classes like the true gaze does (truth check)",
                     "-", f"tau {tau:.2f} (p {p:.3g})", bool(tau > 0 and p < 0.05)))
    if "vehicles" in drivers.index:
        r = drivers.loc["vehicles"]
        rows.append(("the model ranks the drivers by their preference for vehicles like the "
                     "truth (truth check)", "-",
                     f"tau {r['tau_prediction_vs_truth']:.2f} across {int(r['drivers'])} drivers "
                     f"(ground truth maps: {r['tau_ground_truth_vs_truth']:.2f})",
                     bool(r["tau_prediction_vs_truth"] > 0)))
    if gap is not None and ceiling in gap.index:
        others = gap.drop(index=[ceiling])
        best_cc, best_kld = others["cc"].idxmax(), others["kld"].idxmin()
        top = gap.loc[ceiling]
        rows.append(("the driver model's expected map beats every predictor (truth check: it is "
                     "a ceiling)", "-",
                     f"CC {top['cc']:.3f} vs best {best_cc} {others.at[best_cc, 'cc']:.3f}; KLD "
                     f"{top['kld']:.3f} vs best {best_kld} {others.at[best_kld, 'kld']:.3f}",
                     bool(top["cc"] > others["cc"].max() and top["kld"] < others["kld"].min())))
    if gap is not None and model in gap.index:
        def share(v: float) -> str:
            return f"{v:.0%}" if np.isfinite(v) else "undefined (the ceiling does not beat the " \
                "mean baseline)"

        cc, kl = gap.at[model, "cc_gap_share"], gap.at[model, "kld_gap_share"]
        rows.append(("the multi-branch model closes part of the gap between the mean baseline "
                     "and the ceiling (truth check)", "-",
                     f"CC {share(cc)}, KLD {share(kl)} of the gap",
                     bool(np.isfinite(cc) and np.isfinite(kl) and cc > 0 and kl > 0)))
    return pd.DataFrame(rows, columns=["claim", "thesis", "ours", "holds"])


__all__ = ["ACTIONS", "CLASS_GROUPS", "EXPECTED_MAPS_DIR", "TABLE_3_8_ROWS", "ActionSVM",
           "ExpectedMapPredictor", "ExpectedMaps", "SemanticPass", "action_svm",
           "analysis_statements", "balanced_clips", "clip_action", "clip_actions", "clip_features",
           "competitor_statements", "driver_preferences", "expected_maps_path", "gap_to_ceiling",
           "kendall", "kld_by_condition", "load_expected_maps", "mean_shares",
           "semantic_histograms", "semantic_pass", "table_3_8", "truth_source_digest",
           "truth_statements"]
