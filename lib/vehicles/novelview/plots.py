"""Figures of Sec. 4.4: image grids (Fig. 4.26's rotation, Fig. 4.29's elevation and distance
changes, shape transfer as Fig. 4.35, failure cases as Fig. 4.45), the per-azimuth curves
beside Table 4.5's shape, and the fits' loss curves. They draw what :mod:`.evaluate` and
:mod:`.train` computed."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

METHOD_COLOURS = {"ours": "tab:red", "patches": "tab:orange", "encdec": "tab:blue",
                  "no_sketch": "tab:purple", "no_prior": "tab:brown", "no_symmetry": "tab:pink",
                  "ours_short": "tab:olive", "ours_retrieved": "tab:green"}
METHOD_LABELS = {"ours": "ours", "patches": "patches alone", "encdec": "encoder-decoder",
                 "no_sketch": "no sketch", "no_prior": "no prior", "no_symmetry": "no symmetry",
                  "ours_short": "ours (short)", "ours_retrieved": "ours (retrieved CAD)"}


def image_grid(rows: dict[str, list[np.ndarray]], column_titles: list[str], *,
               cell: float = 0.9, title: str = ""):
    """Images in a grid: one row per entry of ``rows`` (its name on the left), one column per
    title; a ``None`` image leaves its cell blank."""
    n_rows, n_cols = len(rows), len(column_titles)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(cell * n_cols + 0.8, cell * n_rows + 0.4),
                             squeeze=False)
    for r, (name, images) in enumerate(rows.items()):
        for c in range(n_cols):
            ax = axes[r, c]
            im = images[c] if c < len(images) else None
            if im is not None:
                ax.imshow(im)
            ax.set_xticks([])
            ax.set_yticks([])
            for side in ax.spines.values():
                side.set_visible(im is not None)
            if c == 0:
                ax.set_ylabel(name, fontsize=7, rotation=0, ha="right", va="center")
            if r == 0:
                ax.set_title(column_titles[c], fontsize=7)
    if title:
        fig.suptitle(title, fontsize=8)
    fig.tight_layout(pad=0.3)
    return fig


def per_azimuth(table: pd.DataFrame, fd: pd.DataFrame, thesis: pd.DataFrame):
    """Per azimuth: L1 and SSIM against the truth (95% intervals as bands), our Frechet
    distance, and the thesis's FID (other features, other data: the shape only)."""
    fig, axes = plt.subplots(1, 4, figsize=(13, 2.9))
    rows = table[table["azimuth"] != "all"].copy()
    rows["azimuth"] = rows["azimuth"].astype(float)
    for method, part in rows.groupby("method", sort=False):
        colour = METHOD_COLOURS.get(method)
        for ax, metric in zip(axes[:2], ("l1", "ssim"), strict=True):
            ax.plot(part["azimuth"], part[metric], marker="o", markersize=3, color=colour,
                    label=METHOD_LABELS.get(method, method))
            ax.fill_between(part["azimuth"], part[f"{metric}_lo"], part[f"{metric}_hi"],
                            color=colour, alpha=0.15)
    az = [float(c) for c in fd.columns if c != "avg"]
    for method in fd.index:
        axes[2].plot(az, fd.loc[method, [c for c in fd.columns if c != "avg"]], marker="o",
                     markersize=3, color=METHOD_COLOURS.get(method, "grey"),
                     label=METHOD_LABELS.get(method, method))
    for method in thesis.index:
        axes[3].plot(az, thesis.loc[method, [c for c in thesis.columns if c != "avg"]],
                     marker=".", label=method,
                     linewidth=2.5 if method.startswith("ours") else 1)
    for ax, label in zip(axes, ("L1 vs truth (lower better)", "SSIM vs truth (higher better)",
                                "Frechet distance, our features", "thesis FID (Table 4.5)"),
                         strict=True):
        ax.set(xlabel="target azimuth (deg)", title=label, xticks=range(0, 360, 60))
        ax.title.set_fontsize(8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6)
    axes[3].legend(fontsize=5, ncol=2)
    fig.tight_layout()
    return fig


def loss_curves(curves: dict[str, list[float]]):
    """Each fit's mean training loss per epoch."""
    fig, ax = plt.subplots(figsize=(4.2, 2.8))
    for name, curve in curves.items():
        ax.plot(np.arange(1, len(curve) + 1), curve, marker="o", markersize=3,
                color=METHOD_COLOURS.get(name), label=METHOD_LABELS.get(name, name))
    ax.set(xlabel="epoch", ylabel="training loss", yscale="log")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
