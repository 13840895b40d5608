"""What every segmentation source offers (:class:`ProbabilitySource`), the source kinds and the
constants the sources share (conventions: :mod:`dreyeve.preprocess.segmentation`).
"""

from __future__ import annotations

import zipfile
import zlib
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from ... import data
from ...data import CITYSCAPES_CLASSES

#: Folder of the per-frame probability files under the dataset root (``files`` source).
SEGMENTATION_DIR = "segmentation"
#: Size (height, width) of the original's stored probability maps (Dilation-10, dreyeve-dataset-and-protocol.md
#: section 5); the degradation's lengths are given in pixels of a frame this high.
DILATION10_SIZE = (270, 480)
#: Class pairs a real Cityscapes network confuses (train-id names); ``degraded`` swaps them.
CONFUSION_PAIRS = (
    ("road", "sidewalk"), ("sidewalk", "terrain"), ("vegetation", "terrain"),
    ("building", "wall"), ("wall", "fence"), ("pole", "traffic sign"),
    ("traffic light", "traffic sign"), ("person", "rider"), ("car", "truck"), ("truck", "bus"),
    ("bus", "train"), ("motorcycle", "bicycle"),
)
#: The source kinds :func:`segmentation_source` builds.
SOURCE_KINDS = ("oracle", "degraded", "files", "model")
#: Names of earlier versions (notebook 04's ``segmentation_source``) -> the kind that replaced
#: each: one vocabulary for every profile key that names a segmentation source.
RENAMED_KINDS = {"synthetic": "oracle", "probability_maps": "files"}
#: How scores are read as probabilities: detected, or forced.
SCORE_MODES = ("auto", "probabilities", "logits")

_N_CLASSES = len(CITYSCAPES_CLASSES)
_PROBABILITY_SUM_TOLERANCE = 0.02  # float16 storage of 19 probabilities rounds their sum
_CONFUSION_SOFTNESS = 0.25  # width of the confused patches' soft edge, in field std units
_EXPORTED_PROGRAM_SUFFIX = ".pt2"  # torch.export.save's files; other paths are TorchScript
_UNREADABLE = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)
_NEGLIGIBLE_WEIGHT = 1e-4  # ramp weights below this are set to 0 (one-hot away from edges)

RunLike = data.Run | int


@runtime_checkable
class ProbabilitySource(Protocol):
    """What every segmentation source offers (``run``: a :class:`dreyeve.data.Run` or, for
    the sources that read no video, a run number)."""

    name: str

    @property
    def version(self) -> str:
        """A string that changes whenever the source's output would (cache keys use it)."""
        ...

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 class probabilities of garmin ``frames`` of ``run`` at ``size``
        (height, width); each pixel's values sum to 1."""
        ...

    def labels(self, run: RunLike, frames: Sequence[int], size: tuple[int, int]) -> np.ndarray:
        """(N, H, W) uint8 train ids of ``frames`` at ``size``."""
        ...
