"""Per-frame semantic labels for the analyses: the synthetic world's truth or saved probability maps.

Labels are (H, W) uint8 Cityscapes train ids (:data:`dreyeve.data.CITYSCAPES_CLASSES`).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from .. import data
from ..data import CITYSCAPES_CLASSES, truth


def probability_map_path(segmentation_dir: str | os.PathLike[str], run: int, frame: int) -> Path:
    """``<segmentation_dir>/<run:02d>/<frame:06d>.npz`` (frame 0-based garmin index)."""
    return Path(segmentation_dir) / f"{int(run):02d}" / f"{int(frame):06d}.npz"


def load_probability_map(path: str | os.PathLike[str]) -> np.ndarray:
    """Labels of one frame from a saved class-probability map.

    The file is a compressed numpy archive (``np.savez_compressed``) holding one array of shape
    (1, 19, H, W) or (19, H, W) (the original layout: (1, 19, 270, 480)), class scores over the
    Cityscapes train ids. Returns (H, W) uint8 argmax over the classes.
    """
    path = Path(path)
    if not path.is_file():
        raise data.DatasetMissingError(f"{path}: segmentation file not found")
    with np.load(path) as z:
        if len(z.files) != 1:
            raise data.DatasetFormatError(path, f"expected one array, found {len(z.files)}")
        prob = z[z.files[0]]
    if prob.ndim == 4 and prob.shape[0] == 1:
        prob = prob[0]
    if prob.ndim != 3 or prob.shape[0] != len(CITYSCAPES_CLASSES):
        raise data.DatasetFormatError(path, f"expected shape (1, 19, H, W), found {prob.shape}")
    return np.argmax(prob, axis=0).astype(np.uint8)


def resize_labels(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) labels resized to ``size`` (height, width) by nearest neighbour."""
    if labels.shape == tuple(size):
        return labels
    return cv2.resize(labels, (size[1], size[0]), interpolation=cv2.INTER_NEAREST)


class SegmentationSource:
    """Per-frame semantic labels of a run: the synthetic world's truth or saved probability maps.

    source: ``"synthetic"`` (``_truth/NN/labels.npz`` of the synthetic world: validation data,
    read only when asked for) or ``"probability_maps"`` (files under ``segmentation_dir`` named
    as :func:`probability_map_path`).
    """

    def __init__(self, source: str, dataset_root: Path, segmentation_dir: str = ""):
        if source not in ("synthetic", "probability_maps"):
            raise ValueError(f"unknown segmentation source {source!r}")
        if source == "probability_maps" and not segmentation_dir:
            raise ValueError("segmentation_source 'probability_maps' needs segmentation_dir")
        self.source, self.root, self.dir = source, Path(dataset_root), segmentation_dir
        self._run, self._labels = None, None

    def labels(self, run: int, frame: int, size: tuple[int, int]) -> np.ndarray:
        """(H, W) uint8 labels of garmin frame ``frame`` of ``run`` at ``size``."""
        if self.source == "probability_maps":
            return resize_labels(load_probability_map(probability_map_path(self.dir, run, frame)),
                                 size)
        if self._run != run:
            self._run, self._labels = run, truth.load_labels(self.root, run)
        return resize_labels(self._labels[frame], size)


# ------------------------------------------------------------------------------------------
# small helpers the notebook uses


def segmentation_for(source: str, dataset_root: Path,
                     segmentation_dir: str = "") -> tuple[SegmentationSource | None, str]:
    """The segmentation source to use, or None with the reason the semantic analysis is skipped.

    ``"none"`` skips it; ``"probability_maps"`` without ``segmentation_dir`` skips it too (the
    release has no segmentation); ``"synthetic"`` needs the synthetic world's ``_truth`` folder.
    """
    if source == "none":
        return None, "segmentation_source is 'none'"
    if source == "probability_maps" and not segmentation_dir:
        return None, "segmentation_source 'probability_maps' but no segmentation_dir given"
    if source == "synthetic" and not truth.truth_available(dataset_root):
        return None, f"{dataset_root} is not the synthetic world (no _truth folder)"
    return SegmentationSource(source, dataset_root, segmentation_dir), ""


