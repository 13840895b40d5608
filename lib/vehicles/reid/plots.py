"""Figures of Sec. 4.1: tracklets drawn on frames (Figs. 4.3-4.4), a query with its ranked
gallery, the embedding in 2-D."""

from __future__ import annotations

import numpy as np
import pandas as pd


def tracklets_on_frames(tracklets: pd.DataFrame, sequences: list, frame_of: dict[str, int]):
    """Each sequence's frame ``frame_of[name]`` with its ROI shaded and the boxes of the
    tracklets seen up to it (trails of their centres), one colour per tracklet."""
    import cv2
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(sequences), figsize=(4.2 * len(sequences), 2.8),
                             squeeze=False)
    cmap = plt.get_cmap("tab20")
    for ax, seq in zip(axes[0], sequences, strict=True):
        f = frame_of[seq.name]
        image = cv2.imread(str(seq.frame_path(f)))[..., ::-1].astype(float) / 255
        roi = seq.roi() > 0
        image[~roi] *= 0.45
        ax.imshow(image)
        here = tracklets[(tracklets["sequence"] == seq.name) & (tracklets["frame"] <= f)]
        for t, g in here.groupby("tracklet"):
            colour = cmap(int(t) % 20)
            cx = g["left"] - 1 + g["width"] / 2
            cy = g["top"] - 1 + g["height"] / 2
            ax.plot(cx, cy, "-", color=colour, lw=1)
            last = g[g["frame"] == f]
            for _, b in last.iterrows():
                ax.add_patch(plt.Rectangle((b["left"] - 1, b["top"] - 1), b["width"],
                                           b["height"], fill=False, color=colour, lw=1.5))
                ax.text(b["left"] - 1, b["top"] - 2, str(int(t) % 100_000), color=colour,
                        fontsize=7)
        ax.set_title(f"{seq.name}, frame {f} (ROI bright)", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    return fig


def ranked_gallery(crops: np.ndarray, dist: np.ndarray, identities: np.ndarray,
                   cameras: np.ndarray, queries: list[int], methods: dict[str, np.ndarray] | None
                   = None, top: int = 8):
    """Per query (rows), its crop and the ``top`` nearest gallery crops of other cameras,
    framed green when the identity is right, red when not."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(queries), top + 1, figsize=(1.2 * (top + 1),
                                                             1.35 * len(queries)),
                             squeeze=False)
    for row, q in zip(axes, queries, strict=True):
        gallery = np.nonzero(cameras != cameras[q])[0]
        order = gallery[np.argsort(dist[q, gallery], kind="stable")][:top]
        row[0].imshow(crops[q])
        row[0].set_title(f"query {identities[q]}", fontsize=7)
        for ax, g in zip(row[1:], order, strict=False):
            ax.imshow(crops[g])
            ok = identities[g] == identities[q]
            for side in ax.spines.values():
                side.set_color("green" if ok else "red")
                side.set_linewidth(3)
            ax.set_title(f"{dist[q, g]:.2f}", fontsize=7)
        for ax in row:
            ax.set_xticks([])
            ax.set_yticks([])
        for ax in row[1 + len(order):]:
            ax.axis("off")
    fig.tight_layout()
    return fig


def embedding_2d(vectors: dict[str, np.ndarray], identities: np.ndarray,
                 locations: np.ndarray):
    """Each method's tracklet vectors projected on their first two principal axes; colour the
    identity (grey: distractors seen at one location), marker the location."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(vectors), figsize=(3.6 * len(vectors), 3.4), squeeze=False)
    markers = "osD^v<>"
    cmap = plt.get_cmap("tab20")
    counts = pd.Series(identities).map(pd.Series(identities).value_counts())
    for ax, (name, v) in zip(axes[0], vectors.items(), strict=True):
        z = v - v.mean(0)
        _, _, vt = np.linalg.svd(z, full_matrices=False)
        p = z @ vt[:2].T
        for loc in np.unique(locations):
            sel = locations == loc
            colours = [cmap(int(i) % 20) if c > 1 and i > 0 else (0.7, 0.7, 0.7, 1)
                       for i, c in zip(identities[sel], counts[sel], strict=True)]
            ax.scatter(p[sel, 0], p[sel, 1], c=colours, marker=markers[(loc - 1) % 7], s=22,
                       label=f"location {loc}")
        ax.set_title(name, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def losses(curves: dict[str, list[float]]):
    """The fits' mean loss per epoch."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3))
    for name, c in curves.items():
        ax.plot(np.arange(1, len(c) + 1), c, marker="o", label=name)
    ax.set_xlabel("epoch")
    ax.set_ylabel("mean hinge loss (Eq. 4.4)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
