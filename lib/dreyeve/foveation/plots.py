"""Figures of the foveation room (matplotlib; every function returns its figure)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .codec import foveate_map
from .resmap import kept_resolution, resolution_map


def foveation_panels(image: np.ndarray, fixations: ArrayLike, *,
                     attention: np.ndarray | None = None, **options):
    """Thesis Fig. 3.27 for one frame: (optional attention map,) the fixations on the frame,
    the resolution map with its kept resolution, and the foveated frame.

    Args:
        image: (height, width, 3) uint8 RGB.
        fixations: (N, 2) 0-based (x, y) pixel coordinates.
        attention: optional (height, width) map the fixations were taken from.
        options: keyword options of :func:`dreyeve.foveation.foveate` (``halfres``,
            ``maparc`` and ``rounding`` go to the map, the others to the codec).
    """
    import matplotlib.pyplot as plt

    map_keys = ("halfres", "maparc", "rounding")
    r = resolution_map(image.shape[:2], fixations,
                       **{k: v for k, v in options.items() if k in map_keys})
    out = foveate_map(image, r, **{k: v for k, v in options.items() if k not in map_keys})
    fix = np.asarray(fixations, dtype=np.float64).reshape(-1, 2)
    panels = ([("attention map", attention, "inferno")] if attention is not None else []) + [
        ("fixations", image, None),
        (f"resolution map (kept {kept_resolution(r):.1%})", r, "gray"),
        ("foveated", out, None)]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 2.8))
    for ax, (title, img, cmap) in zip(np.atleast_1d(axes), panels, strict=True):
        ax.imshow(img, cmap=cmap, vmin=0 if cmap == "gray" else None,
                  vmax=255 if cmap == "gray" else None)
        if title == "fixations":
            ax.scatter(fix[:, 0], fix[:, 1], s=8, c="tab:red", marker="+", lw=0.8)
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig
