"""Per-frame semantic labels for the analyses (thesis Fig. 3.9), from the segmentation sources of
:mod:`dreyeve.preprocess.segmentation` (which reads every format).

Labels are (H, W) uint8 Cityscapes train ids (:data:`dreyeve.data.CITYSCAPES_CLASSES`). The
analysis names its sources as the model inputs do (:data:`ANALYSIS_SOURCES`, the ``kind`` of
:func:`dreyeve.preprocess.segmentation.segmentation_source`), with ``"none"`` to skip:

* ``"oracle"``: the synthetic world's truth, resized by nearest neighbour: the labels
  themselves, exactly.
* ``"degraded"``: the synthetic truth degraded like a real network's output (default settings);
  labels are the argmax of the probabilities resized to the analysis size.
* ``"files"``: probability files under ``segmentation_dir`` (default ``ROOT/segmentation``);
  labels as for ``degraded``.

The names of earlier versions (``"synthetic"``, ``"probability_maps"``) are refused with the
name that replaced them.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..data import truth
from ..preprocess import segmentation as sources

#: Source names the analysis accepts (the segmentation source kinds it can use).
ANALYSIS_SOURCES = ("oracle", "degraded", "files")
#: The value that skips the semantic analysis.
NO_SOURCE = "none"


def _checked_source(source: str) -> str:
    """``source`` if the analysis accepts it; an error naming the replacement of an old name."""
    sources.check_kind(source)
    if source not in ANALYSIS_SOURCES:
        raise ValueError(f"unknown segmentation source {source!r} for the analyses (one of "
                         f"{', '.join(ANALYSIS_SOURCES)}, or {NO_SOURCE!r})")
    return source


probability_map_path = sources.probability_file_path
resize_labels = sources.resize_labels


def load_probability_map(path: str | os.PathLike[str]) -> np.ndarray:
    """Labels of one frame from a saved class-probability file (layout:
    :mod:`dreyeve.preprocess.segmentation`): (H, W) uint8 argmax over the 19 classes at the
    file's own resolution."""
    return np.argmax(sources.read_probability_file(path), axis=0).astype(np.uint8)


class SegmentationSource:
    """Per-frame semantic labels of a run for the analyses.

    source: ``"oracle"`` (``_truth/NN/labels.npz`` of the synthetic world: validation data,
    read only when asked for), ``"degraded"`` or ``"files"`` (files under ``segmentation_dir``,
    default ``dataset_root/segmentation``, named as :func:`probability_map_path`); see the
    module docstring.
    """

    def __init__(self, source: str, dataset_root: Path, segmentation_dir: str = ""):
        self.source = _checked_source(source)
        self.root, self.dir = Path(dataset_root), segmentation_dir
        options = {"directory": segmentation_dir} if source == "files" else {}
        self.probability_source = sources.segmentation_source(source, self.root, **options)

    def labels(self, run: int, frame: int, size: tuple[int, int]) -> np.ndarray:
        """(H, W) uint8 labels of garmin frame ``frame`` of ``run`` at ``size``."""
        return self.probability_source.labels(run, [frame], size)[0]


# ------------------------------------------------------------------------------------------
# small helpers the notebook uses


def segmentation_for(source: str, dataset_root: Path,
                     segmentation_dir: str = "") -> tuple[SegmentationSource | None, str]:
    """The segmentation source to use, or None with the reason the semantic analysis is skipped.

    ``"none"`` skips it; ``"files"`` without ``segmentation_dir`` skips it too when the default
    folder ``dataset_root/segmentation`` is absent (the release has no segmentation);
    ``"oracle"`` and ``"degraded"`` need the synthetic world's ``_truth`` folder. A named
    ``segmentation_dir`` that does not exist is an error, and so is an unknown or old name.
    """
    if source == NO_SOURCE:
        return None, f"segmentation_source is {NO_SOURCE!r}"
    _checked_source(source)
    default_folder = Path(dataset_root) / sources.SEGMENTATION_DIR
    if source == "files" and not segmentation_dir and not default_folder.is_dir():
        return None, (f"segmentation_source 'files' but no segmentation_dir given and no "
                      f"{default_folder}")
    if source in ("oracle", "degraded") and not truth.truth_available(dataset_root):
        return None, f"{dataset_root} is not the synthetic world (no _truth folder)"
    return SegmentationSource(source, dataset_root, segmentation_dir), ""
