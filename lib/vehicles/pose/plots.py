"""Sec. 4.3's figures: Fig. 4.18 (refinement overlays), Fig. 4.19 (IoU and time per resolution,
error per step), Fig. 4.20 (a scene put back together from predicted poses), Fig. 4.21 (the
output per triangle count), Fig. 4.22 (raw and post-processed output). Figures only draw what
the library computed."""

from __future__ import annotations

import numpy as np
import pandas as pd


def overlays(masks: np.ndarray, sequences: np.ndarray, steps: list[int]):
    """Fig. 4.18: per example (row) the observed mask (grey) with the rendered silhouette (red)
    at each of ``steps``.

    Args:
        masks: ``(N, S, S)`` bool; sequences: ``(N, len(steps), S, S)`` bool.
    """
    import matplotlib.pyplot as plt

    n, k = len(masks), len(steps)
    fig, axes = plt.subplots(n, k, figsize=(1.6 * k, 1.6 * n), squeeze=False)
    for i in range(n):
        for j, step in enumerate(steps):
            img = np.ones((*masks[i].shape, 3))
            img[masks[i]] = 0.65
            img[sequences[i, j]] = img[sequences[i, j]] * 0.3 + np.array([0.7, 0.0, 0.0])
            ax = axes[i, j]
            ax.imshow(np.clip(img, 0, 1), interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(f"t = {step}", fontsize=8)
    fig.suptitle("Fig. 4.18: refinement (red: the medoid at the pose; grey: the mask)",
                 fontsize=9)
    fig.tight_layout()
    return fig


def fidelity(table: pd.DataFrame):
    """Fig. 4.19(a, b): IoU against pyvista's silhouette and seconds per render, per
    resolution."""
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3))
    x = table["resolution"]
    a.plot(x, table["iou_widest"], "o-", label="widest triangles")
    a.plot(x, table["iou_all"], "s--", label="all triangles")
    if "iou_render_mesh" in table:
        a.plot(x, table["iou_render_mesh"], "x-.", label="render mesh (widest)")
    if "iou_voxel" in table:
        a.plot(x, table["iou_voxel"], "^:", label="voxel ray-max (PTN-like, 32^3)")
    a.set(xscale="log", xlabel="resolution (px)", ylabel="IoU vs pyvista", title="(a)")
    a.minorticks_off()
    a.set_xticks(x, [str(v) for v in x])
    a.legend(fontsize=7)
    for col, style, label in (("s_forward", "o-", "forward"), ("s_backward", "s-",
                                                                "forward + backward"),
                              ("s_pyvista", "^--", "pyvista (hard)"),
                              ("s_voxel", "v:", "voxel ray-max forward"),
                              ("s_voxel_backward", "d:", "voxel forward + backward")):
        if col in table:
            b.plot(x, table[col] * 1000, style, label=label)
    b.set(xscale="log", yscale="log", xlabel="resolution (px)", ylabel="ms per render",
          title="(b)")
    b.minorticks_off()
    b.set_xticks(x, [str(v) for v in x])
    b.legend(fontsize=7)
    fig.tight_layout()
    return fig


def error_by_step(curves: dict[str, pd.DataFrame]):
    """Fig. 4.19(c): mean viewpoint error (degrees) against the refinement step."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3))
    for label, c in curves.items():
        ax.plot(c["step"], c["rot_deg_mean"], label=label)
    ax.set(xlabel="refinement step", ylabel="mean viewpoint error (deg)", title="Fig. 4.19(c)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def raw_and_post(raws: np.ndarray, posts: np.ndarray, squashed: np.ndarray,
                 masks: np.ndarray, tau: float):
    """Fig. 4.22: per example (row) the raw output ``g``, the frozen nano-CNN's output, the
    parameter-free ``tanh(g / tau)`` and the hard silhouette, all ``(N, H, W)``."""
    import matplotlib.pyplot as plt

    n = len(raws)
    fig, axes = plt.subplots(n, 4, figsize=(8, 2.1 * n), squeeze=False)
    titles = ("raw g (Eq. 4.14)", "nano-CNN (frozen)", f"tanh(g / {tau:g})", "hard silhouette")
    for i in range(n):
        for j, (img, title) in enumerate(zip((raws[i], posts[i], squashed[i], masks[i]), titles,
                                             strict=True)):
            ax = axes[i, j]
            im = ax.imshow(img, cmap="magma", interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(title, fontsize=8)
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle("Fig. 4.22: raw and post-processed renderer output", fontsize=9)
    fig.tight_layout()
    return fig


def triangle_outputs(images: np.ndarray, counts: list[int], shares: np.ndarray):
    """Fig. 4.21: the raw output for each count of widest triangles (0: all), ``images`` ``(C,
    H, W)``, with the share of the area each keeps."""
    import matplotlib.pyplot as plt

    c = len(images)
    fig, axes = plt.subplots(1, c, figsize=(2.2 * c, 2.4), squeeze=False)
    for ax, img, n, share in zip(axes[0], images, counts, shares, strict=True):
        ax.imshow(img, cmap="magma", interpolation="nearest")
        ax.set_title(f"{'all' if n <= 0 else n} triangles\n{100 * share:.0f}% of the area",
                     fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Fig. 4.21: the renderer's output against the triangle count", fontsize=9)
    fig.tight_layout()
    return fig


def scene(images: dict[str, np.ndarray]):
    """Fig. 4.20: rendered views (title -> ``(H, W, 3)`` uint8) side by side."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(images), figsize=(3.6 * len(images), 3.2), squeeze=False)
    for ax, (title, img) in zip(axes[0], images.items(), strict=True):
        ax.imshow(img)
        ax.set_title(title, fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Fig. 4.20: a scene put back together from predicted poses (new viewpoint)",
                 fontsize=9)
    fig.tight_layout()
    return fig
