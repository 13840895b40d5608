"""Figures of the Sec. 3.1.3 analyses (thesis Figs. 3.6-3.9); the numbers come from
:mod:`dreyeve.stats`. Every function returns a matplotlib Figure; images are (H, W[, 3]) arrays
at the analysis size, points ``(x, y)`` px of that size."""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Ellipse

from . import data, stats


def _heat(ax, fmap: np.ndarray, title: str) -> None:
    ax.imshow(stats.normalise_max(fmap), cmap="inferno", vmin=0, vmax=1)
    ax.set_title(title, fontsize=8)
    ax.axis("off")


def _overlay(frame: np.ndarray, fmap: np.ndarray, alpha: float = 0.6) -> np.ndarray:
    """RGB (H, W, 3) float image: the frame with the map in red, weighted by the map."""
    m = stats.normalise_max(fmap)[..., None]
    base = frame.astype(np.float64) / 255.0
    red = np.zeros_like(base)
    red[..., 0] = 1.0
    return np.clip(base * (1 - alpha * m) + red * alpha * m, 0, 1)


def mean_frames_and_maps(panels: Sequence[tuple[str, np.ndarray, np.ndarray,
                                                tuple[float, float]]]):
    """Fig. 3.6: one row per panel ``(name, mean frame (H, W, 3), mean map (H, W), vp (x, y))``:
    the mean frame with the vanishing point (cyan cross), and the mean map with its peak (white
    dot) and the vanishing point."""
    fig, axes = plt.subplots(len(panels), 2, figsize=(7, 2.1 * len(panels)), squeeze=False)
    for row, (name, frame, fmap, vp) in zip(axes, panels, strict=True):
        row[0].imshow(frame)
        row[0].plot(*vp, "c+", ms=12, mew=2)
        row[0].set_title(f"{name}: mean frame", fontsize=8)
        row[0].axis("off")
        _heat(row[1], fmap, f"{name}: mean fixation map")
        row[1].plot(*vp, "c+", ms=12, mew=2)
        row[1].plot(*stats.peak_xy(fmap), "wo", ms=4)
    fig.tight_layout()
    return fig


def speed_spread(att: stats.AttentionData, table: pd.DataFrame):
    """Fig. 3.7: mean map per speed range with its moment-matched Gaussian (1 and 2 sigma
    ellipses) and det(Sigma); below, the landscape shares of the range's frames."""
    names = att.speed_names
    fig, axes = plt.subplots(2, len(names), figsize=(2.6 * len(names), 3.6),
                             gridspec_kw={"height_ratios": [1.3, 1]}, squeeze=False)
    for b, name in enumerate(names):
        ax = axes[0, b]
        row = table.loc[name]
        det = row["det_sigma"]
        _heat(ax, att.bin_maps[b], f"{name} km/h (n={int(row['frames'])})\n"
              f"det(Sigma) = {det:.3g} px^4" if math.isfinite(det) else f"{name} km/h: empty")
        if math.isfinite(det):
            cov = np.array([[row["sigma_xx"], row["sigma_xy"]], [row["sigma_xy"], row["sigma_yy"]]])
            vals, vecs = np.linalg.eigh(cov)
            angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
            for k in (1, 2):
                ax.add_patch(Ellipse((row["mu_x"], row["mu_y"]), 2 * k * math.sqrt(vals[1]),
                                     2 * k * math.sqrt(vals[0]), angle=angle, fill=False,
                                     color="cyan", lw=0.8))
        bx = axes[1, b]
        shares = [row[f"share_{g.lower()}_pct"] for g in stats.LANDSCAPE_ORDER]
        bx.bar(range(3), np.nan_to_num(shares), color=[stats.LANDSCAPE_COLOURS[g]
                                                       for g in stats.LANDSCAPE_ORDER])
        bx.set_xticks(range(3), [g[:4] for g in stats.LANDSCAPE_ORDER], fontsize=7)
        bx.set_ylim(0, 100)
        bx.set_ylabel("% of frames" if b == 0 else "", fontsize=7)
        bx.tick_params(labelsize=7)
    fig.tight_layout()
    return fig


def semantic_shares(table: pd.DataFrame, thresholds: Sequence[float]):
    """Fig. 3.9: per class, the share of mask pixels at each of the thresholds (bars, left to
    right: increasing threshold); class names green when rising, red when falling."""
    cols = [c for c in table.columns if c.startswith("share_pct_t")]
    present = table[table["trend"] != "absent"]
    fig, ax = plt.subplots(figsize=(11, 3.6))
    n_t = len(cols)
    width = 0.85 / n_t
    cmap = plt.get_cmap("viridis")
    x = np.arange(len(present))
    for i, c in enumerate(cols):
        ax.bar(x + (i - (n_t - 1) / 2) * width, present[c], width, color=cmap(i / max(n_t - 1, 1)),
               label=f"{thresholds[i]:.2f}")
    ax.set_yscale("log")
    ax.set_xticks(x, present.index, rotation=45, ha="right", fontsize=8)
    colours = {"rising": "tab:green", "falling": "tab:red"}
    for tick, trend in zip(ax.get_xticklabels(), present["trend"], strict=True):
        tick.set_color(colours.get(trend, "black"))
    ax.set_ylabel("share of mask pixels (%)")
    ax.legend(title="threshold", fontsize=6, title_fontsize=7, ncol=9, loc="upper center",
              bbox_to_anchor=(0.5, -0.3))
    ax.set_title("green: rising share (true focus), red: falling share (circumstantial)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def sequence_strip(run: data.Run, frames: Sequence[int], size: tuple[int, int]):
    """Fig. 3.8-like strip of ``run``: one row per garmin frame of ``frames``; columns roof
    frame, glasses frame with its gaze samples, released fixation map, overlay."""
    gaze = run.gaze()
    fig, axes = plt.subplots(len(frames), 4, figsize=(10, 1.6 * len(frames)), squeeze=False)
    for row, f in zip(axes, frames, strict=True):
        roof = run.garmin_frame(f, size)
        fmap = run.saliency_frame(f, size).astype(np.float64)
        e = run.etg_index_for_garmin(f)
        etg = run.etg_frame(e)
        pts = gaze[(gaze["frame_gar"] == f)]
        row[0].imshow(roof)
        row[1].imshow(etg)
        row[1].plot(pts["x"], pts["y"], "o", mfc="none", mec="lime", ms=6)
        _heat(row[2], fmap, "")
        row[3].imshow(_overlay(roof, fmap))
        for ax, title in zip(row, (f"roof frame {f}", f"glasses frame {e} + gaze", "fixation map",
                                   "overlay"), strict=True):
            ax.set_title(title, fontsize=7)
            ax.axis("off")
    fig.tight_layout()
    return fig


def condition_spread(frames: pd.DataFrame,
                     conditions: Sequence[str] = ("time_of_day", "weather", "landscape", "driver")):
    """Box plots of log10 det(Sigma) (px^4) of the per-frame maps by each condition."""
    f = frames[np.isfinite(frames["det_sigma"]) & (frames["det_sigma"] > 0)]
    fig, axes = plt.subplots(1, len(conditions), figsize=(3.2 * len(conditions), 3), sharey=True)
    for ax, c in zip(np.atleast_1d(axes), conditions, strict=True):
        groups = sorted(f[c].unique())
        ax.boxplot([np.log10(f.loc[f[c] == g, "det_sigma"]) for g in groups], showfliers=False)
        ax.set_xticks(range(1, len(groups) + 1), groups, fontsize=7, rotation=30)
        ax.set_title(c.replace("_", " "), fontsize=9)
    np.atleast_1d(axes)[0].set_ylabel("log10 det(Sigma) of a frame's map (px^4)")
    fig.tight_layout()
    return fig


def subsequences_by_weather(table: pd.DataFrame):
    """Stacked bars: percent of each weather's frames in each annotated sub-sequence type."""
    labels = {"k": "acting", "i": "inattentive", "u": "uninteresting", "e": "error"}
    fig, ax = plt.subplots(figsize=(5, 3))
    bottom = np.zeros(len(table))
    for k, name in labels.items():
        ax.bar(table.index, table[k], bottom=bottom, label=name)
        bottom += table[k].to_numpy()
    ax.set_ylabel("% of the weather's frames")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
