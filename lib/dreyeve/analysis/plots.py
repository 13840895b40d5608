"""Figures of the analysis room: the dataset overview (Fig. 3.1) and the Sec. 3.1.3 analyses
(Figs. 3.6-3.9). The numbers come from the room's modules; every function returns a matplotlib
Figure; images are (H, W[, 3]) arrays at the analysis size, points ``(x, y)`` px of that size."""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Ellipse

from .. import data
from ..data import LANDSCAPES, SUBSEQUENCE_NAMES
from ..viz import LANDSCAPE_COLOURS, heat, overlay
from .attention import AttentionData, peak_xy
from .overview import NOMINAL_SAMPLES_PER_GARMIN_FRAME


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
        heat(row[1], fmap, f"{name}: mean fixation map")
        row[1].plot(*vp, "c+", ms=12, mew=2)
        row[1].plot(*peak_xy(fmap), "wo", ms=4)
    fig.tight_layout()
    return fig


def speed_spread(att: AttentionData, table: pd.DataFrame):
    """Fig. 3.7: mean map per speed range with its moment-matched Gaussian (1 and 2 sigma
    ellipses) and det(Sigma); below, the landscape shares of the range's frames."""
    names = att.speed_names
    fig, axes = plt.subplots(2, len(names), figsize=(2.6 * len(names), 3.6),
                             gridspec_kw={"height_ratios": [1.3, 1]}, squeeze=False)
    for b, name in enumerate(names):
        ax = axes[0, b]
        row = table.loc[name]
        det = row["det_sigma"]
        heat(ax, att.bin_maps[b], f"{name} km/h (n={int(row['frames'])})\n"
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
        shares = [row[f"share_{g.lower()}_pct"] for g in LANDSCAPES]
        bx.bar(range(3), np.nan_to_num(shares), color=[LANDSCAPE_COLOURS[g]
                                                       for g in LANDSCAPES])
        bx.set_xticks(range(3), [g[:4] for g in LANDSCAPES], fontsize=7)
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
        heat(row[2], fmap, "")
        row[3].imshow(overlay(roof, fmap))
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
    fig, ax = plt.subplots(figsize=(5, 3))
    bottom = np.zeros(len(table))
    for k, name in SUBSEQUENCE_NAMES.items():
        ax.bar(table.index, table[k], bottom=bottom, label=name)
        bottom += table[k].to_numpy()
    ax.set_ylabel("% of the weather's frames")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------------
# dataset overview (notebook 00)


def plot_sample_grid(dataset: data.Dataset, runs: list[int], *, frame_fraction: float = 0.5):
    """Thesis Fig. 3.1 for a few runs: roof frame, glasses frame with its gaze, fixation-map
    overlay on the roof frame, and the GPS course with the frame's position.

    Returns:
        The matplotlib figure (one row per run).
    """
    fig, axes = plt.subplots(len(runs), 4, figsize=(16, 2.8 * len(runs)), squeeze=False)
    for row, number in zip(axes, runs, strict=True):
        run = dataset.run(number)
        i = int(round(frame_fraction * (run.n_frames - 1)))
        roof = run.garmin_frame(i)
        e = run.etg_index_for_garmin(i)
        glasses = run.etg_frame(e)
        gaze = run.gaze()
        here = gaze[gaze["frame_gar"] == i]
        fmap = run.saliency_frame(i, size=roof.shape[:2])
        course = run.speed_course()
        d = run.design
        row[0].imshow(roof)
        row[0].set_title(f"run {number:02d} roof camera, frame {i}\n{d.landscape}, "
                         f"{d.time_of_day}, {d.weather}", fontsize=9)
        row[1].imshow(glasses)
        row[1].scatter(here["x"], here["y"], s=40, facecolors="none", edgecolors="lime",
                       linewidths=1.5)
        row[1].set_title(f"glasses frame {e}: {here['x'].notna().sum()} gaze samples", fontsize=9)
        row[2].imshow(roof)
        row[2].imshow(fmap, cmap="jet", alpha=0.45, vmin=0, vmax=255)
        row[2].set_title("released fixation map over the roof frame", fontsize=9)
        gps = course.dropna(subset=["lat", "lon"])
        if len(gps):
            row[3].plot(gps["lon"], gps["lat"], "-", color="0.4")
            near = gps.iloc[int(np.argmin(np.abs(gps["frame"].to_numpy() - i)))]
            row[3].plot(near["lon"], near["lat"], "o", color="red")
            row[3].set_aspect("equal", adjustable="datalim")
            row[3].ticklabel_format(useOffset=False)
        row[3].set_title(f"GPS course ({speed_text(course, i)})", fontsize=9)
        for ax in row[:3]:
            ax.axis("off")
        row[3].tick_params(labelsize=7)
        run.close()
    fig.tight_layout()
    return fig


def speed_text(course: pd.DataFrame, i: int) -> str:
    row = course.iloc[min(i, len(course) - 1)]
    return f"{row['speed_kmh']:.0f} km/h, course {row['course_deg']:.0f} deg"


def plot_run_statistics(stats: pd.DataFrame):
    """Bars of per-run frame counts and gaze-sample rates against the release's nominal values."""
    fig, axes = plt.subplots(1, 3, figsize=(16, 3.2))
    x = stats["run"].astype(str)
    axes[0].bar(x, stats["garmin_frames"], color="tab:blue")
    axes[0].set_title("roof-camera frames per run")
    axes[1].bar(x, stats["samples_per_garmin_frame"], color="tab:orange")
    axes[1].axhline(NOMINAL_SAMPLES_PER_GARMIN_FRAME, color="k", ls="--", lw=1,
                    label=f"nominal {data.GAZE_HZ:g} Hz / {data.GARMIN_FPS:g} fps = "
                    f"{NOMINAL_SAMPLES_PER_GARMIN_FRAME:g}")
    axes[1].set_title("gaze samples per roof frame")
    axes[1].legend(fontsize=8)
    axes[2].bar(x, stats["nan_share"], color="tab:red")
    axes[2].set_title("share of gaze samples without coordinates")
    for ax in axes:
        ax.tick_params(axis="x", labelrotation=90, labelsize=6)
        ax.set_xlabel("run")
    fig.tight_layout()
    return fig
