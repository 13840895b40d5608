"""Figures of the model-inputs room (notebook ``05_model_inputs``); every function returns its
matplotlib figure and draws what the room's modules computed. Images are (H, W[, C]) arrays."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..data import CITYSCAPES_CLASSES
from ..viz import CITYSCAPES_RGB, heat


def modalities(rows: Sequence[dict]):
    """Thesis Fig. 3.15: one row per clip, columns RGB frame, colour-coded flow, segmentation
    (argmax in Cityscapes colours) and the fixation map over the frame.

    rows: dicts with ``title``, ``rgb`` (H, W, 3) uint8, ``flow_colour`` (H, W, 3) uint8,
    ``labels`` (H, W) int class ids, ``target`` (H, W) map.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(rows), 4, figsize=(12, 1.9 * len(rows) + 0.4), squeeze=False)
    for ax_row, row in zip(axes, rows, strict=True):
        ax_row[0].imshow(row["rgb"])
        ax_row[0].set_title(f"{row['title']}: RGB", fontsize=8)
        ax_row[1].imshow(row["flow_colour"])
        ax_row[1].set_title("optical flow (Middlebury colours)", fontsize=8)
        labels = np.asarray(row["labels"])
        ax_row[2].imshow(CITYSCAPES_RGB[np.clip(labels, 0, len(CITYSCAPES_CLASSES) - 1)])
        ax_row[2].set_title("semantic segmentation", fontsize=8)
        ax_row[3].imshow(row["rgb"])
        ax_row[3].imshow(row["target"], cmap="jet", alpha=0.5)
        ax_row[3].set_title("fixation map", fontsize=8)
        for ax in ax_row:
            ax.axis("off")
    fig.tight_layout()
    return fig


def flow_error_bars(table: pd.DataFrame):
    """Median and 95th-percentile end-point error (px) per group of ``flow_error.csv``."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3))
    x = np.arange(len(table))
    ax.bar(x - 0.2, table["epe_median_px"], 0.4, label="median EPE")
    ax.bar(x + 0.2, table["epe_p95_px"], 0.4, label="95th percentile EPE")
    ax.set_yscale("log")
    ax.set_xticks(x, table.index, rotation=30, fontsize=8)
    ax.set_ylabel("end-point error (px)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def flow_error_by_row(rows: pd.DataFrame):
    """Median EPE and median true flow magnitude per band of image rows (``rows`` as
    :func:`dreyeve.preprocess.flow.error_by_row`): where the estimate fails."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot(rows["row_centre"], rows["epe_median_px"], "o-", label="median EPE")
    ax.plot(rows["row_centre"], rows["true_magnitude_px"], "s--", label="median true |flow|")
    ax.set_yscale("log")
    ax.set_xlabel("image row (px, 0 = top)")
    ax.set_ylabel("px")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def target_centres(resized: np.ndarray, cropped: np.ndarray, size: tuple[int, int]):
    """Where the target's peak falls in the stream, for resized and for cropped clips
    (Sec. 3.2's argument for the crop: the resized stream's targets sit near the centre).

    resized, cropped: (N, 2) peak positions (x, y) px in streams of ``size`` (height, width).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 3.4), sharey=True)
    edges = (np.linspace(0, size[1], 17), np.linspace(0, size[0], 17))
    for ax, points, title in ((axes[0], resized, "resized stream"),
                              (axes[1], cropped, "cropped stream")):
        hist, _, _ = np.histogram2d(points[:, 0], points[:, 1], bins=edges)
        heat(ax, hist.T, f"{title}: target peaks (n={len(points)})", cmap="magma")
    fig.tight_layout()
    return fig


def confusion(matrix: pd.DataFrame):
    """Row-normalised confusion matrix (true class rows, predicted class columns)."""
    import matplotlib.pyplot as plt

    rows = matrix.div(matrix.sum(axis=1).replace(0, np.nan), axis=0)
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    image = ax.imshow(rows.to_numpy(dtype=float), cmap="viridis", vmin=0, vmax=1)
    ax.set_xticks(range(len(rows.columns)), rows.columns, rotation=90, fontsize=7)
    ax.set_yticks(range(len(rows.index)), rows.index, fontsize=7)
    ax.set_xlabel("predicted")
    ax.set_ylabel("truth")
    fig.colorbar(image, ax=ax, fraction=0.04, label="share of the true class's pixels")
    fig.tight_layout()
    return fig
