"""Figures of the models' geometry (matplotlib; no rendering: see :mod:`vehicles.scenes.plots`)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .model import FAMILIES

FAMILY_COLOURS: dict[str, str] = {"sedan": "tab:blue", "suv": "tab:orange", "cargo": "tab:green"}


def proportions(models: pd.DataFrame):
    """Length against height and width against height of every model, coloured by family
    (``models``: the world's ``models.csv``)."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for family in FAMILIES:
        rows = models[models["family"] == family]
        for ax, x in zip(axes, ("length_m", "width_m"), strict=True):
            ax.scatter(rows[x], rows["height_m"], s=14, label=family,
                       color=FAMILY_COLOURS[family], alpha=0.8)
            medoid = rows[rows["medoid"]]
            ax.scatter(medoid[x], medoid["height_m"], s=90, marker="*", color="black")
    axes[0].set(xlabel="length (m)", ylabel="height (m)")
    axes[1].set(xlabel="width (m)", ylabel="height (m)")
    axes[0].legend(title="family (star: medoid)", fontsize=8)
    fig.tight_layout()
    return fig


def triangle_areas(models: list, *, top: int = 1000):
    """Per model, the share of its surface covered by its ``top`` widest triangles (Sec. 4.3.4's
    heuristic), against its triangle count."""
    from .topology import face_areas

    fig, ax = plt.subplots(figsize=(5, 3.4))
    for m in models:
        areas = np.sort(face_areas(m.vertices, m.faces))[::-1]
        ax.scatter(m.n_triangles, areas[:top].sum() / areas.sum(), s=14,
                   color=FAMILY_COLOURS[m.family])
    ax.set(xlabel="triangles per model", ylabel=f"surface share of the {top} widest",
           ylim=(0, 1))
    fig.tight_layout()
    return fig
