"""Figures of the fixation-map room (thesis Figs. 3.3-3.5, drift traces, roof-homography modes).

Every function returns its matplotlib figure and draws what the room's modules computed.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .. import data
from ..data import SUBSEQUENCE_NAMES, SUBSEQUENCE_TYPES
from . import homography, pipeline, render
from .drifts import DRIFT_CC_THRESHOLD


def keypoint_matches(run: data.Run, t: int, params: pipeline.GazeParams = pipeline.GazeParams()):
    """Thesis Fig. 3.3: ratio-test matches between the glasses frame of garmin frame ``t`` and
    the roof frame, RANSAC inliers in green, outliers in red, and the glasses frame's outline
    projected into the roof view."""
    import matplotlib.pyplot as plt

    rp = params.registration
    glasses, roof = run.etg_frame(run.etg_index_for_garmin(t)), run.garmin_frame(t)
    src, dst = homography.match(homography.detect(glasses, rp),
                                homography.detect(roof, rp), rp.ratio)
    est = homography.estimate(src, dst, rp)
    gh, gw = glasses.shape[:2]
    rh, rw = roof.shape[:2]
    canvas = np.zeros((max(gh, rh), gw + rw, 3), np.uint8)
    canvas[:gh, :gw] = glasses
    canvas[:rh, gw:] = roof
    fig, ax = plt.subplots(figsize=(12, 4))
    ax.imshow(canvas)
    if est.ok:
        inlier = np.linalg.norm(homography.apply(est.H, src) - dst, axis=1) < 3.0
        corners = np.array([[0, 0], [gw - 1, 0], [gw - 1, gh - 1], [0, gh - 1], [0, 0]], float)
        outline = homography.apply(est.H, corners)
        ax.plot(outline[:, 0] + gw, outline[:, 1], "y-", lw=1.5, label="glasses view in roof")
    else:
        inlier = np.zeros(len(src), bool)
    for (x0, y0), (x1, y1), good in zip(src, dst, inlier, strict=True):
        ax.plot([x0, x1 + gw], [y0, y1], "-", color="lime" if good else "red",
                lw=0.6, alpha=0.8 if good else 0.35)
    ax.set_title(f"run {run.number:02d}, garmin frame {t}: {len(src)} ratio-test matches, "
                 f"{est.inliers} RANSAC inliers ({'registered' if est.ok else 'rejected'})",
                 fontsize=10)
    ax.axis("off")
    if est.ok:
        ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return fig


def pick_integration_frame(points: list[np.ndarray], sigma_px: float) -> int:
    """A frame whose window holds gaze points spread widely apart (the Fig. 3.4 situation:
    brief glances away from the main fixation): the largest spread measured in sigmas."""
    best, best_spread = 0, -1.0
    for t, p in enumerate(points):
        if len(p) < 10:
            continue
        centre = np.median(p, axis=0)
        spread = np.percentile(np.linalg.norm(p - centre, axis=1), 95) / sigma_px
        if spread > best_spread:
            best, best_spread = t, spread
    return best


def integration(run: data.Run, t: int, params: pipeline.GazeParams = pipeline.GazeParams()):
    """Thesis Fig. 3.4: the window's gaze points of frame ``t`` coloured by their offset, the
    sum-of-Gaussians map (for contrast) and the Eq. 3.1 max map, which keeps brief glances."""
    import matplotlib.pyplot as plt

    reg = pipeline.registration_for(run, params)
    samples = pipeline.window_samples(pipeline.project_samples(run, reg, params), reg, params)
    offsets, moved = samples.of_frame(t)
    hw = params.half_window
    roof = run.garmin_frame(t)
    size = roof.shape[:2]
    sigma = render.sigma_at(size, params.sigma_full_px)
    max_map = pipeline.maps_from_points([moved], reg.roof_size, size, params)[0]
    singles = render.render_maps([m[None] for m in moved], size, sigma=sigma, normalise=False)
    sum_map = singles.sum(axis=0)
    sum_map /= max(sum_map.max(), 1e-12)
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.4))
    axes[0].imshow(roof)
    sc = axes[0].scatter(moved[:, 0], moved[:, 1], c=offsets, cmap="coolwarm", s=14,
                         vmin=-hw, vmax=hw)
    axes[0].set_xlim(-0.5, size[1] - 0.5)
    axes[0].set_ylim(size[0] - 0.5, -0.5)
    fig.colorbar(sc, ax=axes[0], fraction=0.03, label="frame offset i")
    axes[0].set_title(f"run {run.number:02d}, frame {t}: {len(moved)} samples of the "
                      f"{params.window}-frame window", fontsize=9)
    axes[1].imshow(roof)
    axes[1].imshow(sum_map, cmap="jet", alpha=0.5)
    axes[1].set_title("sum of Gaussians (normalised): glances fade", fontsize=9)
    axes[2].imshow(roof)
    axes[2].imshow(max_map, cmap="jet", alpha=0.5)
    axes[2].set_title("Eq. 3.1: pixel-wise max, every glance kept", fontsize=9)
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    return fig


def drift_examples(dataset: data.Dataset, maps_of, *, types=SUBSEQUENCE_TYPES):
    """Thesis Fig. 3.5: one annotated sub-sequence of each type, its middle roof frame with the
    pipeline's map. ``maps_of(run, frames)`` returns maps (N, H, W) at the roof video's size."""
    import matplotlib.pyplot as plt

    table = dataset.subsequences()
    table = table[table["run"].isin(dataset.runs)]
    chosen = []
    for kind in types:
        rows = table[table["type"] == kind]
        if len(rows):
            longest = rows.assign(length=rows["end"] - rows["start"]).sort_values(
                ["length", "run", "start"], ascending=[False, True, True]).iloc[0]
            chosen.append((kind, longest))
    fig, axes = plt.subplots(1, max(len(chosen), 1), figsize=(4.2 * max(len(chosen), 1), 2.8),
                             squeeze=False)
    for ax, (kind, row) in zip(axes[0], chosen, strict=False):
        run = dataset.run(int(row["run"]))
        t = int((row["start"] + row["end"]) // 2)
        ax.imshow(run.garmin_frame(t))
        ax.imshow(maps_of(run, [t])[0], cmap="jet", alpha=0.5)
        ax.set_title(f"{SUBSEQUENCE_NAMES[kind]} ({kind}): run {run.number:02d}, frames "
                     f"{row['start']}-{row['end']}", fontsize=9)
    for ax in axes.flat:
        ax.axis("off")
    fig.tight_layout()
    return fig


def transfer_error_plot(table: pd.DataFrame):
    """Median transfer error of each roof-homography mode by |offset|
    (:func:`dreyeve.fixmaps.truth_checks.transfer_comparison`)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    for method in table.columns:
        ax.plot(table.index, table[method], "o-", label=method)
    ax.set_xlabel("|i| (frames between the two roof frames)")
    ax.set_ylabel("median error (roof pixels)")
    ax.legend()
    ax.set_title("roof(t+i) -> roof(t) against the truth", fontsize=10)
    fig.tight_layout()
    return fig


def drift_trace(result: dict, run: data.Run):
    """CC of each frame's map with the run's mean map, detected and annotated drift frames."""
    import matplotlib.pyplot as plt

    cc = result["cc"]
    frames = np.arange(len(cc))
    fig, ax = plt.subplots(figsize=(12, 2.6))
    ax.plot(frames, cc, "k-", lw=1, label="CC(map, run mean)")
    ax.axhline(DRIFT_CC_THRESHOLD, color="gray", ls="--", lw=1)
    ax.fill_between(frames, 0, 1, where=result["annotated"], color="tab:orange", alpha=0.3,
                    label="annotated k / i / e", step="mid")
    ax.fill_between(frames, -0.1, 0, where=result["detected"], color="tab:blue", alpha=0.6,
                    label=f"detected (CC < {DRIFT_CC_THRESHOLD:g})", step="mid")
    ax.set_ylim(-0.1, 1)
    ax.set_xlabel("garmin frame")
    ax.set_title(f"run {run.number:02d}", fontsize=10)
    ax.legend(fontsize=8, ncol=3, loc="lower right")
    fig.tight_layout()
    return fig
