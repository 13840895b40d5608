"""Shared drawing primitives, labels and colours of every room's ``plots.py`` (matplotlib).

Images are (H, W) or (H, W, 3) arrays; every figure function of the project returns its figure.
"""

from __future__ import annotations

import math

import numpy as np

from .data import CITYSCAPES_CLASSES, LANDSCAPES, SUBSEQUENCE_NAMES

#: Fig. 3.7 bar colours of the thesis caption: downtown red, countryside green, highway blue.
LANDSCAPE_COLOURS = {"Downtown": "tab:red", "Countryside": "tab:green", "Highway": "tab:blue"}
CONDITION_COLOURS = {"landscape": "tab:green", "time_of_day": "tab:orange", "weather": "tab:blue"}
#: Sub-sequence types k / i / u / e.
SUBSEQUENCE_COLOURS = {"k": "tab:red", "i": "tab:purple", "u": "tab:olive", "e": "tab:gray"}
#: Cityscapes colours of the 19 train ids (RGB 0..255), in :data:`CITYSCAPES_CLASSES` order.
CITYSCAPES_RGB = np.array([
    (128, 64, 128), (244, 35, 232), (70, 70, 70), (102, 102, 156), (190, 153, 153),
    (153, 153, 153), (250, 170, 30), (220, 220, 0), (107, 142, 35), (152, 251, 152),
    (70, 130, 180), (220, 20, 60), (255, 0, 0), (0, 0, 142), (0, 0, 70), (0, 60, 100),
    (0, 80, 100), (0, 0, 230), (119, 11, 32)], np.uint8)
assert len(CITYSCAPES_RGB) == len(CITYSCAPES_CLASSES)
assert set(LANDSCAPE_COLOURS) == set(LANDSCAPES) and set(SUBSEQUENCE_COLOURS) == set(SUBSEQUENCE_NAMES)


def normalise_max(fmap: np.ndarray) -> np.ndarray:
    """(H, W) map scaled to max 1 (float64); an all-zero or non-finite map gives zeros.

    The one scaling of a map for display and for the analyses that compare maps by their peak
    (:mod:`dreyeve.analysis.attention` re-exports it).
    """
    m = np.asarray(fmap, dtype=np.float64)
    top = float(m.max()) if m.size else 0.0
    return m / top if top > 0 and math.isfinite(top) else np.zeros_like(m)


def heat(ax, fmap: np.ndarray, title: str = "", *, cmap: str = "inferno") -> None:
    """A map on ``ax``, scaled to max 1, no axes."""
    ax.imshow(normalise_max(fmap), cmap=cmap, vmin=0, vmax=1)
    ax.set_title(title, fontsize=8)
    ax.axis("off")


def overlay(frame: np.ndarray, fmap: np.ndarray, alpha: float = 0.6) -> np.ndarray:
    """RGB (H, W, 3) float image in [0, 1]: the uint8 frame with the map in red, weighted by it."""
    m = normalise_max(fmap)[..., None]
    base = frame.astype(np.float64) / 255.0
    red = np.zeros_like(base)
    red[..., 0] = 1.0
    return np.clip(base * (1 - alpha * m) + red * alpha * m, 0, 1)


def show_maps(images: dict[str, np.ndarray], *, background: np.ndarray | None = None,
              cmap: str = "jet", ncols: int | None = None):
    """A row of panels titled by the keys: 2-D maps in ``cmap`` (blended over ``background``,
    an RGB frame, when given), RGB (H, W, 3) images as they are."""
    import matplotlib.pyplot as plt

    ncols = ncols or len(images)
    nrows = int(np.ceil(len(images) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 2.6 * nrows), squeeze=False)
    for ax, (title, m) in zip(axes.flat, images.items(), strict=False):
        if m.ndim == 3:
            ax.imshow(m)
        elif background is not None:
            ax.imshow(background)
            ax.imshow(m, cmap=cmap, alpha=0.5, extent=(0, background.shape[1],
                                                      background.shape[0], 0))
        else:
            ax.imshow(m, cmap=cmap)
        ax.set_title(title, fontsize=9)
    for ax in axes.flat:
        ax.axis("off")
    fig.tight_layout()
    return fig
