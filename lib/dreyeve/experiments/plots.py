"""Figures of the experiments room (notebooks 06 to 09); every function returns its matplotlib
figure and draws what the room's modules computed. Maps are (H, W) arrays, frames (H, W, 3)
uint8 RGB."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from ..analysis.attention import normalise_max
from ..data import CITYSCAPES_CLASSES
from ..viz import CITYSCAPES_RGB, heat


def learning_curves(curves: pd.DataFrame, *, smooth: int = 10):
    """Training loss (running mean over ``smooth`` steps) and validation loss (dots, epoch
    ends) per model, one panel per model; ``curves`` as
    :func:`dreyeve.experiments.summaries.learning_curves` returns it."""
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(curves["model"]))
    fig, axes = plt.subplots(1, len(names), figsize=(3.4 * len(names), 2.8), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        rows = curves[curves["model"] == name]
        ax.plot(rows["step"], rows["loss"], color="0.8", lw=0.6)
        ax.plot(rows["step"], rows["loss"].rolling(smooth, min_periods=1).mean(),
                color="tab:blue", lw=1.2, label="train (running mean)")
        val = rows.dropna(subset=["val_loss"])
        ax.plot(val["step"], val["val_loss"], "o-", color="tab:red", ms=3, lw=0.8,
                label="validation")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("loss", fontsize=8)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def prediction_grid(rows: Sequence[Mapping[str, object]], columns: Sequence[str]):
    """Thesis Figs. 3.13 / 3.20: one row per frame, the frame then one map per column (each
    scaled to max 1, blended over the frame). ``rows``: dicts with ``title``, ``frame`` and a
    map per name in ``columns``."""
    import matplotlib.pyplot as plt

    n = len(columns) + 1
    fig, axes = plt.subplots(len(rows), n, figsize=(2.3 * n, 1.6 * len(rows) + 0.5),
                             squeeze=False)
    for ax_row, row in zip(axes, rows, strict=True):
        frame = np.asarray(row["frame"])
        ax_row[0].imshow(frame)
        ax_row[0].set_title(str(row["title"]), fontsize=7)
        for ax, name in zip(ax_row[1:], columns, strict=True):
            ax.imshow(frame)
            ax.imshow(normalise_max(np.asarray(row[name], np.float64)), cmap="jet", alpha=0.55,
                      vmin=0, vmax=1, extent=(0, frame.shape[1], frame.shape[0], 0))
            ax.set_title(name, fontsize=7)
        for ax in ax_row:
            ax.axis("off")
    fig.tight_layout()
    return fig


def speed_ranges(predicted: np.ndarray, ground_truth: np.ndarray, table: pd.DataFrame, *,
                 threshold: float):
    """Thesis Figs. 3.14 / 3.22: per speed range the mean predicted map with precision errors
    (prediction above the ground truth by more than ``threshold`` of the maximum, green) and
    recall errors (below it, red) overlaid, det(Sigma) of the prediction and of the ground truth
    in the titles; the ground truth's mean map below."""
    import matplotlib.pyplot as plt

    names = list(table.index)
    fig, axes = plt.subplots(2, len(names), figsize=(2.6 * len(names), 3.9), squeeze=False)
    for b, name in enumerate(names):
        row = table.loc[name]
        p, g = normalise_max(predicted[b]), normalise_max(ground_truth[b])
        ax = axes[0, b]
        if not row["frames"]:
            ax.set_title(f"{name} km/h: no frames", fontsize=8)
            ax.axis("off")
            axes[1, b].axis("off")
            continue
        rgb = np.stack([p, p, p], axis=-1) * 0.85
        rgb[p - g > threshold] = (0.1, 0.9, 0.1)
        rgb[g - p > threshold] = (0.95, 0.1, 0.1)
        ax.imshow(rgb)
        ax.set_title(f"{name} km/h (n={int(row['frames'])})\nprediction, det(Sigma) = "
                     f"{row['det_sigma_prediction']:.3g}", fontsize=7)
        ax.axis("off")
        heat(axes[1, b], g, f"ground truth, det(Sigma) = {row['det_sigma_ground_truth']:.3g}")
        axes[1, b].title.set_fontsize(7)
    fig.suptitle(f"mean prediction per speed range; green: precision errors, red: recall "
                 f"errors (> {threshold:.0%})", fontsize=8)
    fig.tight_layout()
    return fig


def clip_and_prediction(sample: Mapping[str, object], prediction: np.ndarray, *, title: str):
    """Thesis Fig. 3.15 with the model's output: the clip's last frame of each input (RGB, flow
    in Middlebury colours, segmentation argmax), the ground truth and the prediction.

    sample: ``rgb`` (H, W, 3) uint8, ``flow_colour`` (H, W, 3) uint8, ``labels`` (H, W) class
    ids, ``target`` (H, W) map.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 5, figsize=(13, 2.5))
    axes[0].imshow(sample["rgb"])
    axes[0].set_title(f"{title}: RGB", fontsize=8)
    axes[1].imshow(sample["flow_colour"])
    axes[1].set_title("optical flow", fontsize=8)
    labels = np.asarray(sample["labels"])
    axes[2].imshow(CITYSCAPES_RGB[np.clip(labels, 0, len(CITYSCAPES_CLASSES) - 1)])
    axes[2].set_title("segmentation", fontsize=8)
    heat(axes[3], np.asarray(sample["target"], np.float64), "ground truth")
    heat(axes[4], np.asarray(prediction, np.float64), "multi-branch prediction")
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    return fig


def efficiency(table: pd.DataFrame, *, target_rate: float):
    """CC against clips/s (log scale) per model of ``model_efficiency``, the real-time
    target as a vertical line."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.6, 3.0))
    for name, row in table.iterrows():
        ax.scatter(row["clips_per_s"], row["cc"], s=30)
        ax.annotate(f"{name}\n{row['params']:,} params", (row["clips_per_s"], row["cc"]),
                    fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.axvline(target_rate, color="0.5", ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("clips/s (this machine)", fontsize=8)
    ax.set_ylabel("CC, test runs", fontsize=8)
    ax.tick_params(labelsize=7)
    if table["cc"].notna().any():
        lo, hi = table["cc"].min(), table["cc"].max()
        pad = max(0.02, 0.2 * (hi - lo)) if math.isfinite(hi - lo) else 0.02
        ax.set_ylim(lo - pad, hi + pad)
    fig.tight_layout()
    return fig


#: The order of Fig. 3.21's conditions (landscape, time of day, weather).
CONDITION_ORDER = (("landscape", ("Downtown", "Countryside", "Highway")),
                   ("time_of_day", ("Morning", "Evening", "Night")),
                   ("weather", ("Sunny", "Cloudy", "Rainy")))


def kld_by_condition(table: pd.DataFrame, *, models: Sequence[str], baseline: str):
    """Thesis Fig. 3.21: the mean KLD of each of ``models`` per landscape, time of day and
    weather (grouped bars, lower is better); right, the mean baseline's per weather beside the
    thesis's values. ``table`` as :func:`dreyeve.experiments.model_analysis.kld_by_condition`."""
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.2), gridspec_kw={"width_ratios": [3, 1]})
    labels = [(c, v) for c, values in CONDITION_ORDER for v in values]
    x = np.arange(len(labels))
    width = 0.8 / max(len(models), 1)
    for i, model in enumerate(models):
        rows = table[table["model"] == model].set_index(["condition", "value"])["mean"]
        heights = [rows.get(key, np.nan) for key in labels]
        ax.bar(x + (i - (len(models) - 1) / 2) * width, heights, width, label=model)
    ax.set_xticks(x, [v for _, v in labels], fontsize=7, rotation=30)
    for edge in (2.5, 5.5):
        ax.axvline(edge, color="0.6", lw=0.6)
    ax.set_ylabel("KLD (lower is better)", fontsize=8)
    ax.legend(fontsize=7, ncol=len(models))
    ax.set_title("KLD per branch and condition", fontsize=9)
    ax.tick_params(labelsize=7)
    weather = ("Sunny", "Cloudy", "Rainy")
    base = table[(table["model"] == baseline) & (table["condition"] == "weather")]
    base = base.set_index("value")
    xs = np.arange(len(weather))
    bx.bar(xs - 0.2, [base["mean"].get(w, np.nan) for w in weather], 0.4, label="ours",
           color="0.45")
    bx.bar(xs + 0.2, [base["thesis_mean_baseline"].get(w, np.nan) for w in weather], 0.4,
           label="thesis", color="0.8")
    bx.set_xticks(xs, weather, fontsize=7)
    bx.set_title(f"{baseline}: KLD by weather", fontsize=9)
    bx.legend(fontsize=7)
    bx.tick_params(labelsize=7)
    fig.tight_layout()
    return fig


def semantic_histograms(bars: pd.DataFrame, taus: pd.DataFrame):
    """Thesis Fig. 3.23: per class the share of the ground truth's (grey) and of the
    prediction's (coloured) thresholded maps, averaged over the nine thresholds, log scale; the
    classes under the true gaze samples as black ticks where known; the Kendall taus in the
    title."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 3.2))
    x = np.arange(len(bars))
    floor = 1e-5
    ax.bar(x - 0.2, np.maximum(bars["ground_truth"].to_numpy(), floor), 0.4, color="0.6",
           label="ground truth")
    ax.bar(x + 0.2, np.maximum(bars["prediction"].to_numpy(), floor), 0.4, color="tab:orange",
           label="prediction")
    if "true_gaze" in bars:
        ax.scatter(x, np.maximum(bars["true_gaze"].to_numpy(), floor), marker="_", s=120,
                   color="k", label="true gaze (synthetic truth)", zorder=3)
    ax.set_yscale("log")
    ax.set_ylim(floor, 1.5)
    ax.set_xticks(x, bars.index, rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("share inside the thresholded map", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    title = "; ".join(f"{name}: tau {row['kendall_tau']:.2f}" for name, row in taus.iterrows())
    ax.set_title(title, fontsize=8)
    fig.tight_layout()
    return fig


def action_confusion(confusion: pd.DataFrame, *, accuracy: float, chance: float,
                     title: str = "linear SVM on the multi-branch activations"):
    """Thesis Fig. 3.24: the row-normalised confusion matrix (true action in rows), accuracy and
    chance level in the title."""
    import matplotlib.pyplot as plt

    n = len(confusion)
    fig, ax = plt.subplots(figsize=(1.1 * n + 1.8, 1.0 * n + 1.2))
    values = confusion.to_numpy(np.float64)
    ax.imshow(np.nan_to_num(values), cmap="Blues", vmin=0, vmax=1)
    for i in range(n):
        for j in range(n):
            if np.isfinite(values[i, j]):
                ax.text(j, i, f"{values[i, j]:.2f}", ha="center", va="center", fontsize=8,
                        color="white" if values[i, j] > 0.6 else "black")
    ax.set_xticks(range(n), confusion.columns, fontsize=7)
    ax.set_yticks(range(n), confusion.index, fontsize=7)
    ax.set_xlabel("predicted", fontsize=8)
    ax.set_ylabel("true", fontsize=8)
    ax.set_title(f"{title}\naccuracy {accuracy:.1%} (chance {chance:.0%})", fontsize=8)
    fig.tight_layout()
    return fig


def gap_to_ceiling(gap: pd.DataFrame):
    """Each model's share of the gap between the mean baseline and the ceiling (the synthetic
    driver model's expected map) it closes, for CC and KLD (1: the ceiling, 0: the baseline);
    ``gap`` as :func:`dreyeve.experiments.model_analysis.gap_to_ceiling`."""
    import matplotlib.pyplot as plt

    names = list(gap.index)
    y = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(6, 0.3 * len(names) + 1.2))
    # Bars far below the baseline are cut at -1 (their value written beside), so that the range
    # between the baseline and the ceiling stays readable.
    low = -1.0
    for offset, column, label in ((-0.2, "cc_gap_share", "CC"), (0.2, "kld_gap_share", "KLD")):
        values = gap[column].to_numpy(np.float64)
        ax.barh(y + offset, np.maximum(values, low), 0.4, label=label)
        for row in np.flatnonzero(values < low):
            ax.text(low + 0.02, y[row] + offset, f"{values[row]:.1f}", va="center", fontsize=6,
                    color="white")
    shares = gap[["cc_gap_share", "kld_gap_share"]].to_numpy(np.float64)
    finite = shares[np.isfinite(shares)]
    ax.set_xlim(low - 0.05, max(1.05, float(finite.max()) + 0.05 if finite.size else 1.05))
    ax.axvline(0, color="0.3", lw=0.8)
    ax.axvline(1, color="0.3", lw=0.8, ls="--")
    ax.set_yticks(y, names, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("share of the gap closed (0: mean baseline, 1: expected-map ceiling)",
                  fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def driver_preferences(wide: pd.DataFrame):
    """The per-driver truth check: per class group, each driver's share of the true gaze
    samples (x) against the prediction's and the ground truth's share of map mass (y)."""
    import matplotlib.pyplot as plt

    groups = list(dict.fromkeys(wide.index.get_level_values("group")))
    fig, axes = plt.subplots(1, len(groups), figsize=(2.6 * len(groups), 2.6), squeeze=False)
    for ax, group in zip(axes[0], groups, strict=True):
        part = wide.xs(group, level="group")
        if "true_gaze" in part:
            ax.scatter(part["true_gaze"], part["ground_truth"], color="0.5", s=14,
                       label="ground truth")
            ax.scatter(part["true_gaze"], part["prediction"], color="tab:orange", s=14,
                       label="prediction")
            for driver, row in part.iterrows():
                ax.annotate(driver, (row["true_gaze"], row["prediction"]), fontsize=6)
            top = np.nanmax(part[["true_gaze", "ground_truth", "prediction"]].to_numpy())
            top = top if np.isfinite(top) and top > 0 else 1.0
            ax.plot([0, top], [0, top], color="0.8", lw=0.6)
        ax.set_title(group, fontsize=8)
        ax.set_xlabel("true gaze share", fontsize=7)
        ax.tick_params(labelsize=6)
    axes[0, 0].set_ylabel("map mass share", fontsize=7)
    axes[0, 0].legend(fontsize=6)
    fig.tight_layout()
    return fig


__all__ = ["action_confusion", "driver_preferences", "gap_to_ceiling", "kld_by_condition",
           "semantic_histograms"]
