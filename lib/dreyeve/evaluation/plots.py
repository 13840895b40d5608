"""Figures of the evaluation room (matplotlib; every function returns its figure)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..viz import CONDITION_COLOURS


def paired_difference(a: np.ndarray, b: np.ndarray, *, label_a: str, label_b: str,
                      unit: str = ""):
    """Scatter of two per-frame scores with the identity line, and a histogram of a - b."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    lo, hi = np.nanmin([a, b]), np.nanmax([a, b])
    axes[0].scatter(b, a, s=6, alpha=0.5)
    axes[0].plot([lo, hi], [lo, hi], "k--", lw=1)
    axes[0].set_xlabel(label_b)
    axes[0].set_ylabel(label_a)
    axes[1].hist(a - b, bins=40, color="tab:purple")
    axes[1].set_xlabel(f"{label_a} - {label_b} {unit}".strip())
    axes[1].set_ylabel("frames")
    fig.tight_layout()
    return fig


def condition_bars(table: pd.DataFrame, *, value: str = "mean", ylabel: str = "",
                   reference: dict[str, float] | None = None):
    """Bars per condition value (rows of :func:`dreyeve.evaluation.protocol.by_condition`), grouped by
    condition; optional thesis reference values drawn as black ticks."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 3.4))
    labels, heights, colours = [], [], []
    for (condition, name), row in table.iterrows():
        labels.append(name)
        heights.append(row[value])
        colours.append(CONDITION_COLOURS.get(condition, "tab:gray"))
    x = np.arange(len(labels))
    ax.bar(x, heights, color=colours)
    if reference:
        for i, name in enumerate(labels):
            if name in reference:
                ax.plot([i - 0.4, i + 0.4], [reference[name]] * 2, "k-", lw=2)
        ax.plot([], [], "k-", lw=2, label="thesis (reference)")
        ax.legend(fontsize=8)
    ax.set_xticks(x, labels, rotation=30)
    ax.set_ylabel(ylabel)
    fig.tight_layout()
    return fig
