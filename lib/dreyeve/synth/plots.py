"""Figures of the synthetic-world notebook (``notebooks/01_synthetic_world.ipynb``).

Every function takes the opened dataset (``dreyeve.data``) and, where it shows truth, the root
of the synthetic world; it returns a matplotlib figure.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ..analysis.trajectory import STILL_KMH, TRAJECTORIES, trajectory_labels
from ..data import CITYSCAPES_CLASSES, GARMIN_FPS, truth
from ..viz import CITYSCAPES_RGB, SUBSEQUENCE_COLOURS


def _title(run) -> str:
    d = run.design
    return f"run {run.number:02d}: {d.landscape}, {d.time_of_day}, {d.weather}"


def pick_examples(dataset, key: str) -> list[int]:
    """First run of each distinct design value ``key`` ('landscape' or 'condition' =
    time of day x weather) among the runs present."""
    seen, out = set(), []
    for r in dataset.runs:
        d = dataset.run(r).design
        k = d.landscape if key == "landscape" else (d.time_of_day, d.weather)
        if k not in seen:
            seen.add(k)
            out.append(r)
    return out


def example_grid(dataset, runs: list[int], *, frame_fraction: float = 0.5, ncols: int = 3):
    """Roof-camera frames of ``runs`` at a fraction of each run."""
    n = len(runs)
    nrows = max(1, int(np.ceil(n / ncols)))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 2.6 * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, r in zip(axes.ravel(), runs, strict=False):
        run = dataset.run(r)
        ax.imshow(run.garmin_frame(int(frame_fraction * (run.n_frames - 1))))
        ax.set_title(_title(run), fontsize=9)
    fig.tight_layout()
    return fig


def views_with_gaze(dataset, root, run_number: int, frame: int):
    """Roof view with the true gaze of the frame and the vanishing point, beside the glasses view
    with the written (measured) gaze samples of the same garmin frame."""
    run = dataset.run(run_number)
    fr = truth.load_frames(root, run_number)
    tg = truth.true_gaze(root, run_number)
    gz = run.gaze()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 3.6), gridspec_kw={"width_ratios": [16, 9.6]})
    a.imshow(run.garmin_frame(frame))
    g = tg[tg.frame_gar == frame]
    a.plot(g.x, g.y, "o", mfc="none", mec="yellow", ms=9, label="true gaze")
    a.plot(*fr["vp"][frame], "c+", ms=14, mew=2, label="vanishing point")
    a.set_title(f"roof camera, frame {frame}")
    a.legend(loc="lower left", fontsize=8)
    e = int(fr["etg_frame_of_gar"][frame])
    b.imshow(run.etg_frame(e))
    w = gz[gz.frame_gar == frame]
    b.plot(w.x, w.y, "o", mfc="none", mec="yellow", ms=9, label="etg_samples.txt")
    b.set_title(f"glasses camera, frame {e}")
    b.legend(loc="lower left", fontsize=8)
    for ax in (a, b):
        ax.axis("off")
    fig.suptitle(_title(run), fontsize=10)
    fig.tight_layout()
    return fig


def semantic_overlay(dataset, root, run_number: int, frame: int, alpha: float = 0.55):
    """Roof frame, its true Cityscapes labels, and the overlay."""
    run = dataset.run(run_number)
    lab = truth.load_labels(root, run_number)[frame]
    rgb = run.garmin_frame(frame)
    col = CITYSCAPES_RGB[np.minimum(lab, len(CITYSCAPES_CLASSES) - 1)]
    fig, axes = plt.subplots(1, 3, figsize=(13, 2.8))
    for ax, im, t in zip(axes, (rgb, col, (rgb * (1 - alpha) + col * alpha).astype(np.uint8)),
                         ("frame", "labels", "overlay"), strict=True):
        ax.imshow(im)
        ax.set_title(t, fontsize=9)
        ax.axis("off")
    present = np.unique(lab[lab < len(CITYSCAPES_CLASSES)])
    handles = [plt.Rectangle((0, 0), 1, 1, color=CITYSCAPES_RGB[c] / 255) for c in present]
    fig.legend(handles, [CITYSCAPES_CLASSES[c] for c in present], loc="lower center", ncol=min(10, len(present)), fontsize=8)
    fig.suptitle(_title(run), fontsize=10)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return fig


def gaze_trace(dataset, root, run_number: int):
    """True roof-camera gaze x and y over time, the vanishing point, and episode labels."""
    run = dataset.run(run_number)
    fr = truth.load_frames(root, run_number)
    tg = truth.true_gaze(root, run_number)
    meta = truth.load_meta(root, run_number)
    t = tg.t_s.to_numpy()
    fig, axes = plt.subplots(2, 1, figsize=(11, 4.2), sharex=True)
    ft = np.arange(run.n_frames) / GARMIN_FPS
    for ax, col, j, name in ((axes[0], "x", 0, "x (px)"), (axes[1], "y", 1, "y (px)")):
        ax.plot(t, tg[col], lw=0.8, label="true gaze")
        ax.plot(ft, fr["vp"][:, j], "k--", lw=1, label="vanishing point")
        ax.set_ylabel(name)
        for a, b, ty in meta["episodes"]:
            ax.axvspan(a / GARMIN_FPS, (b + 1) / GARMIN_FPS, color=SUBSEQUENCE_COLOURS[ty], alpha=0.2)
    axes[1].invert_yaxis()
    axes[1].set_xlabel("time (s)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.3) for c in SUBSEQUENCE_COLOURS.values()]
    axes[0].legend(axes[0].get_lines() + handles, ["true gaze", "vanishing point"] + [f"episode {k}" for k in SUBSEQUENCE_COLOURS],
                   fontsize=7, ncol=6, loc="upper right")
    fig.suptitle(_title(run), fontsize=10)
    fig.tight_layout()
    return fig


def speed_course(dataset, runs: list[int]):
    """Speed and course over time of some runs, with still/curving frames marked."""
    fig, axes = plt.subplots(2, 1, figsize=(11, 4.6), sharex=True)
    for r in runs:
        run = dataset.run(r)
        sc = run.speed_course()
        t = sc["frame"].to_numpy() / GARMIN_FPS
        lab = trajectory_labels(sc["speed_kmh"].to_numpy(), sc["course_deg"].to_numpy())
        line, = axes[0].plot(t, sc["speed_kmh"], lw=1, label=_title(run))
        axes[1].plot(t, np.rad2deg(np.unwrap(np.deg2rad(sc["course_deg"]))) - sc["course_deg"].iloc[0], lw=1,
                     color=line.get_color())
        curv = lab == "curving"
        axes[1].plot(t[curv], (np.rad2deg(np.unwrap(np.deg2rad(sc["course_deg"]))) - sc["course_deg"].iloc[0])[curv],
                     ".", ms=3, color=line.get_color())
    axes[0].axhline(STILL_KMH, color="k", lw=0.6, ls=":")
    axes[0].set_ylabel("speed (km/h)")
    axes[1].set_ylabel("course change (deg)")
    axes[1].set_xlabel("time (s); dots: curving frames")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def share_bars(table, columns=TRAJECTORIES):
    """Our trajectory shares beside the thesis references, per landscape."""
    fig, axes = plt.subplots(1, len(columns), figsize=(11, 2.8))
    x = np.arange(len(table))
    for ax, c in zip(axes, columns, strict=True):
        ax.bar(x - 0.2, table[c], 0.4, label="synthetic world")
        ax.bar(x + 0.2, table[f"thesis_{c}"], 0.4, label="thesis Table 3.5 (reference)")
        ax.set_xticks(x, table.index, fontsize=8)
        ax.set_title(c)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    return fig
