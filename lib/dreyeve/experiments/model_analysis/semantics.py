"""Thesis Fig. 3.23 and the per-driver truth check.

* Fig. 3.23 (:func:`semantic_pass`, :func:`semantic_histograms`): the predicted and the ground
  truth maps, each normalised to maximum 1 and thresholded at the nine levels of Fig. 3.9,
  mask the frame's semantic labels; per level a histogram of the classes over every evaluated
  test frame (class shares); the nine averaged; Kendall's tau-b between the two bar series
  (thesis 0.51) and, on the synthetic world, each series against the classes under the true
  gaze points.
* Per driver (synthetic world): the share of the predicted / ground-truth map's mass and of
  the true gaze samples on each class group (:func:`driver_preferences`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from ... import data, thesis
from ...analysis import attention
from ...analysis.segmentation import SegmentationSource
from ...data import CITYSCAPES_CLASSES, truth
from ...evaluation import protocol as protocol_module
from ...study import cache
from ...study.pickle_codec import PICKLE_CODEC
from ...study.progress import progress_bar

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
    exists), the classes under the true gaze samples of the same frames.

    Cached under ``data/cache/semantic_pass/``, keyed by the dataset's identity (its files'
    names, sizes and times; the truth folder is written with them), the predictor's name and
    ``version`` (its weights), the segmentation source's ``version`` (it covers its files),
    the settings and this module's code."""
    with_truth = truth.truth_available(dataset.root) if with_truth is None else with_truth
    size = (int(size[0]), int(size[1]))
    key = cache.make_key(code=(sys.modules[__name__],), dataset=dataset.identity()["sha256"],
                         predictor=predictor.name, version=predictor.version,
                         segmentation=segmentation.probability_source.version, size=list(size),
                         frame_step=int(frame_step), protocol=asdict(test_protocol),
                         with_truth=bool(with_truth))

    def check(value) -> str | None:
        return None if isinstance(value, SemanticPass) else "is not a semantic pass"

    return cache.cached_value("semantic_pass", key,
                              lambda: _semantic_pass(dataset, predictor, segmentation, size,
                                                     frame_step, test_protocol, with_truth,
                                                     progress),
                              codec=PICKLE_CODEC, check=check)


def _semantic_pass(dataset: data.Dataset, predictor, segmentation: SegmentationSource,
                   size: tuple[int, int], frame_step: int,
                   test_protocol: protocol_module.Protocol, with_truth: bool,
                   progress: bool) -> SemanticPass:
    """:func:`semantic_pass`, computed."""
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
