"""Per-frame semantic labels for the analyses (thesis Fig. 3.9), from the segmentation sources of
:mod:`dreyeve.preprocess.segmentation` (which reads every format).

Labels are (H, W) uint8 Cityscapes train ids (:data:`dreyeve.data.CITYSCAPES_CLASSES`). The
analysis names its sources:

* ``"synthetic"``: the synthetic world's truth (the ``oracle`` source), resized by nearest
  neighbour: the labels themselves, exactly.
* ``"probability_maps"``: probability files under ``segmentation_dir`` (the ``files`` source);
  labels are the argmax of the probabilities resized to the analysis size.
* ``"degraded"``: the synthetic truth degraded like a real network's output (the ``degraded``
  source, default settings); labels as for probability maps.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..data import truth
from ..preprocess import segmentation as sources

#: Source names the analysis accepts -> the segmentation source kind each one uses.
ANALYSIS_SOURCES = {"synthetic": "oracle", "probability_maps": "files", "degraded": "degraded"}

probability_map_path = sources.probability_file_path
resize_labels = sources.resize_labels


def load_probability_map(path: str | os.PathLike[str]) -> np.ndarray:
    """Labels of one frame from a saved class-probability file (layout:
    :mod:`dreyeve.preprocess.segmentation`): (H, W) uint8 argmax over the 19 classes at the
    file's own resolution."""
    return np.argmax(sources.read_probability_file(path), axis=0).astype(np.uint8)


class SegmentationSource:
    """Per-frame semantic labels of a run for the analyses.

    source: ``"synthetic"`` (``_truth/NN/labels.npz`` of the synthetic world: validation data,
    read only when asked for), ``"probability_maps"`` (files under ``segmentation_dir`` named as
    :func:`probability_map_path`) or ``"degraded"`` (see the module docstring).
    """

    def __init__(self, source: str, dataset_root: Path, segmentation_dir: str = ""):
        if source not in ANALYSIS_SOURCES:
            raise ValueError(f"unknown segmentation source {source!r} (one of "
                             f"{', '.join(ANALYSIS_SOURCES)})")
        if source == "probability_maps" and not segmentation_dir:
            raise ValueError("segmentation_source 'probability_maps' needs segmentation_dir")
        self.source, self.root, self.dir = source, Path(dataset_root), segmentation_dir
        kind = ANALYSIS_SOURCES[source]
        options = {"directory": segmentation_dir} if kind == "files" else {}
        self.probability_source = sources.segmentation_source(kind, self.root, **options)

    def labels(self, run: int, frame: int, size: tuple[int, int]) -> np.ndarray:
        """(H, W) uint8 labels of garmin frame ``frame`` of ``run`` at ``size``."""
        return self.probability_source.labels(run, [frame], size)[0]


# ------------------------------------------------------------------------------------------
# small helpers the notebook uses


def segmentation_for(source: str, dataset_root: Path,
                     segmentation_dir: str = "") -> tuple[SegmentationSource | None, str]:
    """The segmentation source to use, or None with the reason the semantic analysis is skipped.

    ``"none"`` skips it; ``"probability_maps"`` without ``segmentation_dir`` skips it too (the
    release has no segmentation); ``"synthetic"`` and ``"degraded"`` need the synthetic world's
    ``_truth`` folder. A named ``segmentation_dir`` that does not exist is an error.
    """
    if source == "none":
        return None, "segmentation_source is 'none'"
    if source == "probability_maps" and not segmentation_dir:
        return None, "segmentation_source 'probability_maps' but no segmentation_dir given"
    if ANALYSIS_SOURCES.get(source) in ("oracle", "degraded") and \
            not truth.truth_available(dataset_root):
        return None, f"{dataset_root} is not the synthetic world (no _truth folder)"
    return SegmentationSource(source, dataset_root, segmentation_dir), ""
