"""Semantic segmentation sources of the segmentation branch (thesis Sec. 3.3.1).

The multi-branch model takes, per frame, 19 Cityscapes class probability maps in train-id order
(:data:`dreyeve.data.CITYSCAPES_CLASSES`); the original computed them with the Dilation-10
network, stored as 19x270x480 probabilities (shared reference, section 5). No network weights are
available here, so every source follows one protocol, :class:`ProbabilitySource`, and
:func:`segmentation_source` picks one by name:

* ``oracle``: the synthetic world's truth labels (``ROOT/_truth/NN/labels.npz``) as one-hot
  probabilities; its :meth:`~OracleSource.labels` are the truth itself.
* ``degraded``: the truth degraded the way a real network errs (:func:`degrade`): small objects
  missed, plausible class pairs confused (:data:`CONFUSION_PAIRS`), class boundaries displaced
  and soft. Deterministic for a seed; the settings are a :class:`Degradation`.
* ``files``: per-frame probability files written by any segmenter, in the layout below.
* ``model``: a user-supplied segmenter run on the roof frames: a Python callable
  ``rgb (H, W, 3) uint8 -> (19, h, w) scores``, or a torch model (a TorchScript file read by
  ``torch.jit.load``, a ``torch.export`` ``.pt2`` file, or a loaded module); torch is imported
  only by this source, when it first runs a torch model.

Files layout (``files``; the same files the Fig. 3.9 analysis reads)::

    DIR/                     default ROOT/segmentation/
      NN/                    run, two digits (01..74)
        FFFFFF.npz           garmin frame, six digits, 0-based (000000 is the first frame)

Each ``.npz`` (``np.savez_compressed``; :func:`save_probabilities` writes one) holds exactly one
array, of shape (19, H, W) or (1, 19, H, W) (the original layout: (1, 19, 270, 480)), float16 or
float32 scores over the 19 train ids, any H and W.

Conventions:

* ``run``: a :class:`dreyeve.data.Run`, or a run number for the sources that read no video
  (oracle, degraded, files). Frames are 0-based garmin indices; sizes are (height, width) in
  pixels.
* ``probabilities`` returns (N, 19, H, W) float32 at the asked size, each pixel's 19 values
  summing to 1. Probabilities are resized per class with :func:`dreyeve.data.resize` (bilinear
  when enlarging, area averaging when shrinking, so that thin classes are not skipped by point
  sampling), then renormalised per pixel; labels are resized by nearest neighbour.
* Scores to probabilities (``scores="auto"``, files and model): an output is taken as
  probabilities when every value lies in [0, 1] and every pixel's 19 values sum to 1 within
  0.02 (float16 storage rounds); it is then renormalised. Otherwise it is taken as logits and a
  softmax over the class axis is applied. ``scores="probabilities"`` or ``"logits"`` forces one
  reading.
* ``version`` is a string that changes whenever a source's output would: it covers this module's
  code (:func:`dreyeve.study.cache.code_version`), the source's settings and a fingerprint of
  what it reads (truth or probability files: names, sizes, modification times; a model file: its
  bytes; a loaded torch module: its weights), taken once, on first access. A Python callable is
  known only by its qualified name, or by the ``version`` given with it.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import sys
import zipfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path
from typing import Protocol, runtime_checkable

import cv2
import numpy as np
import pandas as pd
from scipy import ndimage, special

from .. import data
from ..data import CITYSCAPES_CLASSES, truth
from ..data.layout import TRUTH_DIR
from ..study.atomic import atomic_write_bytes
from ..study.cache import code_version

#: Folder of the per-frame probability files under the dataset root (``files`` source).
SEGMENTATION_DIR = "segmentation"
#: Size (height, width) of the original's stored probability maps (Dilation-10, shared reference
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


# ------------------------------------------------------------------------------------------
# array helpers


def run_number(run: RunLike) -> int:
    """The number of a :class:`dreyeve.data.Run`, or ``run`` itself when it is an int."""
    return run.number if isinstance(run, data.Run) else int(run)


def _frame_list(frames: Sequence[int]) -> list[int]:
    out = [int(f) for f in np.asarray(frames, dtype=np.int64).reshape(-1)]
    bad = [f for f in out if f < 0]
    if bad:
        raise ValueError(f"frames must be 0-based garmin indices, got {bad}")
    return out


def _check_size(size: tuple[int, int]) -> tuple[int, int]:
    height, width = int(size[0]), int(size[1])
    if height <= 0 or width <= 0:
        raise ValueError(f"size must be a positive (height, width), got {size}")
    return height, width


def one_hot(labels: np.ndarray) -> np.ndarray:
    """(H, W) train ids -> (19, H, W) float32 one-hot probabilities."""
    labels = np.asarray(labels)
    if labels.size and int(labels.max()) >= _N_CLASSES:
        raise ValueError(f"labels hold {int(labels.max())}, not a train id (0..18)")
    return (np.arange(_N_CLASSES)[:, None, None] == labels[None]).astype(np.float32)


def normalise_probabilities(probabilities: np.ndarray) -> np.ndarray:
    """Divide each pixel's values by their sum over the class axis (axis -3); float32."""
    probabilities = np.asarray(probabilities, dtype=np.float32)
    total = probabilities.sum(axis=-3, keepdims=True)
    if not (total > 0).all():
        raise ValueError("a pixel's class probabilities sum to 0")
    return probabilities / total


def resize_probabilities(probabilities: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(19, h, w) probabilities -> (19, H, W) float32 at ``size`` (height, width).

    Each class map is resized by :func:`dreyeve.data.resize` (bilinear when enlarging, area
    averaging when shrinking); each pixel is then renormalised to sum 1.
    """
    size = _check_size(size)
    probabilities = np.asarray(probabilities, dtype=np.float32)
    if probabilities.shape[1:] != size:
        channels_last = np.ascontiguousarray(probabilities.transpose(1, 2, 0))
        probabilities = data.resize(channels_last, size).transpose(2, 0, 1)
    return normalise_probabilities(np.clip(probabilities, 0.0, None))


def resize_labels(labels: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H, W) labels resized to ``size`` (height, width) by nearest neighbour."""
    if labels.shape == tuple(size):
        return labels
    return cv2.resize(labels, (int(size[1]), int(size[0])), interpolation=cv2.INTER_NEAREST)


def scores_to_probabilities(scores: np.ndarray, mode: str = "auto", where: str = "") -> np.ndarray:
    """(19, H, W) class scores -> (19, H, W) float32 probabilities.

    ``mode``: ``"auto"`` (probabilities when all values are in [0, 1] and each pixel sums to 1
    within 0.02, logits otherwise), ``"probabilities"`` (renormalised) or ``"logits"``
    (softmax over the classes). ``where`` names the scores' origin in errors.
    """
    if mode not in SCORE_MODES:
        raise ValueError(f"scores mode {mode!r} is not one of {', '.join(SCORE_MODES)}")
    scores = np.asarray(scores, dtype=np.float32)
    prefix = f"{where}: " if where else ""
    if not np.isfinite(scores).all():
        raise ValueError(f"{prefix}scores hold NaN or infinite values")
    if mode == "auto":
        sums = scores.sum(axis=0)
        looks_like_probabilities = (scores.min() >= 0.0 and scores.max() <= 1.0 and
                                    np.abs(sums - 1.0).max() <= _PROBABILITY_SUM_TOLERANCE)
        mode = "probabilities" if looks_like_probabilities else "logits"
    if mode == "logits":
        return special.softmax(scores, axis=0).astype(np.float32)
    if scores.min() < 0.0:
        raise ValueError(f"{prefix}scores read as probabilities hold negative values")
    try:
        return normalise_probabilities(scores)
    except ValueError:
        raise ValueError(f"{prefix}a pixel's probabilities sum to 0") from None


# ------------------------------------------------------------------------------------------
# evaluation


def confusion_matrix(pred_labels: np.ndarray, true_labels: np.ndarray) -> pd.DataFrame:
    """(19, 19) int64 pixel counts, rows the true class (index ``truth``), columns the predicted
    one (``predicted``), both labelled with the class names in train-id order.

    ``pred_labels`` and ``true_labels``: train ids of one shape, (H, W) or (N, H, W). Pixels
    whose true label is not a train id (the Cityscapes ignore label 255) are left out.
    """
    pred = np.asarray(pred_labels).reshape(-1)
    true = np.asarray(true_labels).reshape(-1)
    if np.shape(pred_labels) != np.shape(true_labels):
        raise ValueError(f"prediction {np.shape(pred_labels)} and truth {np.shape(true_labels)} "
                         f"differ in shape")
    keep = (true >= 0) & (true < _N_CLASSES)
    pred, true = pred[keep].astype(np.int64), true[keep].astype(np.int64)
    if pred.size and (pred.min() < 0 or pred.max() >= _N_CLASSES):
        raise ValueError("predicted labels outside the train ids 0..18")
    counts = np.bincount(true * _N_CLASSES + pred, minlength=_N_CLASSES ** 2)
    names = list(CITYSCAPES_CLASSES)
    return pd.DataFrame(counts.reshape(_N_CLASSES, _N_CLASSES).astype(np.int64),
                        index=pd.Index(names, name="truth"),
                        columns=pd.Index(names, name="predicted"))


def iou_from_confusion(confusion: pd.DataFrame | np.ndarray) -> pd.Series:
    """Per-class intersection over union of a (19, 19) confusion matrix (rows truth, columns
    prediction), indexed by class name; NaN for classes absent from both."""
    confusion = np.asarray(confusion, dtype=np.float64)
    hits = np.diag(confusion)
    union = confusion.sum(axis=0) + confusion.sum(axis=1) - hits
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, hits / union, np.nan)
    return pd.Series(iou, index=list(CITYSCAPES_CLASSES), name="iou")


def miou(pred_labels: np.ndarray, true_labels: np.ndarray) -> tuple[float, pd.Series]:
    """Mean intersection over union of predicted against true train ids.

    IoU per class over all pixels together (the Cityscapes benchmark's accumulation); the mean
    runs over the classes present in the truth or the prediction.

    Returns:
        (mIoU, per-class IoU Series indexed by class name, NaN for absent classes).
    """
    per_class = iou_from_confusion(confusion_matrix(pred_labels, true_labels))
    return float(per_class.mean(skipna=True)), per_class


# ------------------------------------------------------------------------------------------
# the degradation


@dataclass(frozen=True)
class Degradation:
    """Settings of the ``degraded`` source. Lengths (px) and areas (px^2) are those of a frame
    270 rows high (the original maps' height, :data:`DILATION10_SIZE`), scaled with the truth
    labels' height."""

    seed: int = 0  # random fields are drawn from (seed, run, field, time key)
    strength: float = 1.0  # multiplies boundary_shift_px, min_object_px and confusion_rate
    boundary_shift_px: float = 2.0  # std of the random displacement of class boundaries
    boundary_scale_px: float = 20.0  # correlation length of that displacement along a boundary
    boundary_softness_px: float = 1.5  # width of the soft probability ramp across a boundary
    min_object_px: float = 40.0  # connected components of fewer pixels than this are missed
    confusion_rate: float = 0.15  # share of a paired class's pixels given to the partner
    confusion_area_px: float = 1500.0  # regions larger than this lose proportionally fewer
    confusion_scale_px: float = 35.0  # correlation length of the confused patches
    temporal_scale_frames: int = 25  # garmin frames over which the random fields change
    smoothing: float = 0.05  # probability mass spread evenly over all 19 classes

    def __post_init__(self):
        if self.seed < 0:
            raise ValueError(f"seed must be non-negative, got {self.seed}")
        for name in ("strength", "boundary_shift_px", "min_object_px", "confusion_rate"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)}")
        for name in ("boundary_scale_px", "boundary_softness_px", "confusion_scale_px",
                     "confusion_area_px", "temporal_scale_frames"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if not 0 <= self.smoothing < 1:
            raise ValueError(f"smoothing must be in [0, 1), got {self.smoothing}")

    def digest(self) -> str:
        """Short hash of all settings."""
        text = json.dumps(asdict(self), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]


def _class_partners() -> np.ndarray:
    """(19, k) partner train ids of each class from :data:`CONFUSION_PAIRS`, -1 padded."""
    index = {name: i for i, name in enumerate(CITYSCAPES_CLASSES)}
    partners: list[list[int]] = [[] for _ in CITYSCAPES_CLASSES]
    for a, b in CONFUSION_PAIRS:
        partners[index[a]].append(index[b])
        partners[index[b]].append(index[a])
    width = max(len(p) for p in partners)
    return np.array([p + [-1] * (width - len(p)) for p in partners], dtype=np.int64)


def smooth_field(shape: tuple[int, int], correlation_px: float, key: Sequence[int]) -> np.ndarray:
    """(H, W) float32 Gaussian random field, zero mean and unit variance over the frame, smooth
    over about ``correlation_px`` pixels (white noise on a coarse grid, bicubic upsampling).
    Deterministic for ``key`` (non-negative ints seeding :func:`numpy.random.default_rng`)."""
    height, width = shape
    rng = np.random.default_rng([int(k) for k in key])
    grid = (max(2, math.ceil(height / correlation_px) + 2),
            max(2, math.ceil(width / correlation_px) + 2))
    coarse = rng.standard_normal(grid).astype(np.float32)
    field = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    return (field - field.mean()) / max(float(field.std()), 1e-6)


def _frame_field(settings: Degradation, run: int, frame: int, stream: int,
                 shape: tuple[int, int], correlation_px: float) -> np.ndarray:
    """A unit-variance field that changes smoothly over ``temporal_scale_frames`` frames: two
    independent key-frame fields blended with weights cos and sin of the phase between them."""
    key, step = divmod(int(frame), int(settings.temporal_scale_frames))
    phase = 0.5 * math.pi * step / settings.temporal_scale_frames
    first = smooth_field(shape, correlation_px, (settings.seed, run, stream, key))
    if step == 0:
        return first
    second = smooth_field(shape, correlation_px, (settings.seed, run, stream, key + 1))
    return math.cos(phase) * first + math.sin(phase) * second


def absorb_small_objects(labels: np.ndarray, min_area_px: float) -> np.ndarray:
    """Small-object misses: every 8-connected component of one class with fewer than
    ``min_area_px`` pixels takes the most common class on its outer border (the surrounding
    class). (H, W) train ids in, a new (H, W) uint8 array out."""
    labels = np.asarray(labels, dtype=np.uint8)
    out = labels.copy()
    if min_area_px <= 0:
        return out
    height, width = labels.shape
    ring_kernel = np.ones((3, 3), np.uint8)
    for cls in np.unique(labels):
        mask = (labels == cls).astype(np.uint8)
        _, components, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        small = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] < min_area_px) + 1
        for component in small:
            x, y, w, h = stats[component, :4]
            y0, y1 = max(y - 1, 0), min(y + h + 1, height)
            x0, x1 = max(x - 1, 0), min(x + w + 1, width)
            inside = components[y0:y1, x0:x1] == component
            ring = cv2.dilate(inside.astype(np.uint8), ring_kernel).astype(bool) & ~inside
            around = labels[y0:y1, x0:x1][ring]
            if around.size:  # a component filling the whole frame has nothing around it
                out[y0:y1, x0:x1][inside] = np.bincount(around).argmax()
    return out


def component_areas(labels: np.ndarray) -> np.ndarray:
    """(H, W) int64: the area in pixels of the 8-connected one-class component of each pixel."""
    areas = np.zeros(labels.shape, np.int64)
    for cls in np.unique(labels):
        mask = labels == cls
        _, components, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8),
                                                                    connectivity=8)
        areas[mask] = stats[components[mask], cv2.CC_STAT_AREA]
    return areas


def confused_partner(labels: np.ndarray, patch_field: np.ndarray, partner_field: np.ndarray,
                     rate: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Class confusions: where the smooth ``patch_field`` (unit variance) exceeds its
    ``1 - rate`` normal quantile, pixels of a paired class go (softly) to a partner, chosen among
    the class's partners by ``partner_field``. ``rate``: a share, or an (H, W) share per pixel.

    Returns:
        partner (H, W) int64 train ids (-1 for classes without a partner) and its probability
        weight (H, W) float32, above 0.5 where the label flips.
    """
    partners = _class_partners()
    counts = (partners >= 0).sum(axis=1)
    k = counts[labels]
    choice = np.minimum((special.ndtr(partner_field) * k).astype(np.int64),
                        np.maximum(k - 1, 0))
    partner = np.where(k > 0, partners[labels, choice], -1)
    rate = np.clip(np.broadcast_to(np.asarray(rate, dtype=np.float64), labels.shape), 0.0, 1.0)
    threshold = special.ndtri(1.0 - rate)  # +inf where the rate is 0, -inf where it is 1
    weight = special.expit((patch_field - threshold) / _CONFUSION_SOFTNESS)
    weight = np.where(weight < _NEGLIGIBLE_WEIGHT, 0.0, weight)
    return partner, np.where(partner >= 0, weight, 0.0).astype(np.float32)


def boundary_neighbours(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance of each pixel to the nearest class boundary and the class across it.

    Boundary pixels are those with a 4-neighbour of another class (distance 0).

    Returns:
        distance (H, W) float32 px (inf in a frame of one class) and neighbouring class
        (H, W) int64 (the pixel's own class in a frame of one class).
    """
    labels = np.asarray(labels).astype(np.int64)
    other = np.full(labels.shape, -1, np.int64)
    for axis in (0, 1):
        for shift in (1, -1):
            neighbour = np.roll(labels, shift, axis=axis)
            valid = np.ones(labels.shape, bool)  # np.roll wraps around: drop the wrapped edge
            edge = [slice(None)] * 2
            edge[axis] = slice(0, 1) if shift == 1 else slice(-1, None)
            valid[tuple(edge)] = False
            differs = valid & (neighbour != labels) & (other < 0)
            other[differs] = neighbour[differs]
    boundary = other >= 0
    if not boundary.any():
        return np.full(labels.shape, np.inf, np.float32), labels
    distance, (rows, cols) = ndimage.distance_transform_edt(~boundary, return_indices=True)
    nearest_label, nearest_other = labels[rows, cols], other[rows, cols]
    neighbour = np.where(nearest_label == labels, nearest_other, nearest_label)
    return distance.astype(np.float32), neighbour


def degrade(labels: np.ndarray, settings: Degradation = Degradation(), *, run: int = 0,
            frame: int = 0) -> np.ndarray:
    """Class probabilities a real network might give for the true ``labels`` of one frame.

    In order: small objects are absorbed by their surroundings (:func:`absorb_small_objects`);
    smooth patches of paired classes go to a partner (:func:`confused_partner`), at the rate
    ``confusion_rate`` in regions up to ``confusion_area_px`` and at a rate falling as 1 / area
    beyond (a network confuses a whole car with a truck, rarely a whole road with a sidewalk);
    class boundaries move by a smooth random displacement field, with a soft ramp of
    probabilities across them; finally ``smoothing`` of the mass is spread over all classes. The
    random fields depend on (``settings.seed``, ``run``, ``frame``) only, and change smoothly
    with ``frame``.

    Args:
        labels: (H, W) true train ids.

    Returns:
        (19, H, W) float32 probabilities, each pixel summing to 1.
    """
    labels = np.asarray(labels, dtype=np.uint8)
    if labels.ndim != 2:
        raise ValueError(f"labels must be (H, W), got {labels.shape}")
    if labels.size and int(labels.max()) >= _N_CLASSES:
        raise ValueError(f"labels hold {int(labels.max())}, not a train id (0..18)")
    shape = labels.shape
    scale = shape[0] / DILATION10_SIZE[0]
    s = settings

    kept = absorb_small_objects(labels, s.strength * s.min_object_px * scale ** 2)

    patch_field = _frame_field(s, run, frame, 1, shape, s.confusion_scale_px * scale)
    partner_field = _frame_field(s, run, frame, 2, shape, s.confusion_scale_px * scale)
    area_ratio = (s.confusion_area_px * scale ** 2) / component_areas(kept)
    rate = s.strength * s.confusion_rate * np.minimum(1.0, area_ratio)
    partner, confusion = confused_partner(kept, patch_field, partner_field, rate)
    confused = np.where(confusion > 0.5, partner, kept).astype(np.int64)

    distance, neighbour = boundary_neighbours(confused)
    shift_field = _frame_field(s, run, frame, 3, shape, s.boundary_scale_px * scale)
    # The field moves a boundary between classes a < b into a where positive, into b otherwise.
    toward = np.where(confused < neighbour, 1.0, -1.0).astype(np.float32)
    shift = toward * shift_field * (s.strength * s.boundary_shift_px * scale)
    # Boundaries lie half a pixel beyond the boundary pixels' centres.
    across = special.expit((shift - (distance + 0.5)) / (s.boundary_softness_px * scale))
    across = np.where(across < _NEGLIGIBLE_WEIGHT, 0.0, across).astype(np.float32)

    n_pixels = labels.size
    pixel = np.arange(n_pixels)
    own_weight = (1.0 - confusion) * (1.0 - across)
    partner_weight = np.where(partner >= 0, confusion * (1.0 - across), 0.0)
    index = np.concatenate([kept.ravel().astype(np.int64) * n_pixels + pixel,
                            np.maximum(partner, 0).ravel() * n_pixels + pixel,
                            neighbour.ravel() * n_pixels + pixel])
    weights = np.concatenate([own_weight.ravel(), partner_weight.ravel(), across.ravel()])
    probabilities = np.bincount(index, weights=weights, minlength=_N_CLASSES * n_pixels)
    probabilities = probabilities.reshape(_N_CLASSES, *shape).astype(np.float32)
    probabilities = (1.0 - s.smoothing) * probabilities + s.smoothing / _N_CLASSES
    return normalise_probabilities(probabilities)


# ------------------------------------------------------------------------------------------
# probability files


def probability_file_path(directory: str | os.PathLike[str], run: int, frame: int) -> Path:
    """``<directory>/<run:02d>/<frame:06d>.npz`` (frame: 0-based garmin index)."""
    return Path(directory) / f"{int(run):02d}" / f"{int(frame):06d}.npz"


def read_probability_file(path: str | os.PathLike[str]) -> np.ndarray:
    """The (19, H, W) float32 class scores of one probability file (layout: module docstring).

    Raises:
        DatasetMissingError: the file is absent.
        DatasetFormatError: not one array, a shape other than (19, H, W) / (1, 19, H, W), or
            non-finite values; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise data.DatasetMissingError(f"{path}: segmentation file not found")
    try:
        archive = np.load(path)
    except _UNREADABLE as exc:  # not a zip, a damaged one, or a pickle (never loaded)
        raise data.DatasetFormatError(path, f"not a numpy .npz archive ({exc})") from exc
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise data.DatasetFormatError(path, "a bare .npy array, expected an .npz archive "
                                      "(np.savez_compressed)")
    with archive:
        if len(archive.files) != 1:
            raise data.DatasetFormatError(path, f"expected one array, found {len(archive.files)}")
        try:
            scores = archive[archive.files[0]]
        except _UNREADABLE as exc:
            raise data.DatasetFormatError(path, f"damaged array ({exc})") from exc
    if scores.ndim == 4 and scores.shape[0] == 1:
        scores = scores[0]
    if scores.ndim != 3 or scores.shape[0] != _N_CLASSES or 0 in scores.shape:
        raise data.DatasetFormatError(
            path, f"expected shape (1, 19, H, W) or (19, H, W), found {scores.shape}")
    if not np.issubdtype(scores.dtype, np.floating):
        raise data.DatasetFormatError(path, f"expected float scores, found {scores.dtype}")
    scores = scores.astype(np.float32)
    if not np.isfinite(scores).all():
        raise data.DatasetFormatError(path, "scores hold NaN or infinite values")
    return scores


def save_probabilities(directory: str | os.PathLike[str], run: int, frame: int,
                       probabilities: np.ndarray, dtype: type = np.float16) -> Path:
    """Write one frame's (19, H, W) probabilities as ``probability_file_path(directory, run,
    frame)`` (compressed, ``dtype``), atomically. Returns the path."""
    probabilities = np.asarray(probabilities)
    if probabilities.ndim != 3 or probabilities.shape[0] != _N_CLASSES:
        raise ValueError(f"expected (19, H, W) probabilities, got {probabilities.shape}")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, probabilities=probabilities.astype(dtype))
    return atomic_write_bytes(probability_file_path(directory, run, frame), buffer.getvalue())


def _files_fingerprint(paths: Sequence[Path], root: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(paths):
        stat = path.stat()
        digest.update(f"{path.relative_to(root).as_posix()}:{stat.st_size}:{stat.st_mtime_ns}\n"
                      .encode())
    return digest.hexdigest()[:16]


# ------------------------------------------------------------------------------------------
# sources


class _Source:
    """Shared parts: labels as the argmax of the probabilities."""

    name = ""

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        raise NotImplementedError

    def labels(self, run: RunLike, frames: Sequence[int], size: tuple[int, int]) -> np.ndarray:
        """(N, H, W) uint8: argmax over the classes of :meth:`probabilities` at ``size``."""
        return np.argmax(self.probabilities(run, frames, size), axis=1).astype(np.uint8)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


def _missing_truth_error(root: Path, kind: str) -> data.DatasetMissingError:
    return data.DatasetMissingError(
        f"{root / TRUTH_DIR}: not found, so {root} is not the synthetic world; the {kind!r} "
        f"segmentation source reads the world's truth labels. On real data give per-frame "
        f"probability files ('files': {root / SEGMENTATION_DIR}/NN/FFFFFF.npz) or a segmenter "
        f"('model': a callable or a torch model file).")


class OracleSource(_Source):
    """The synthetic world's truth labels as one-hot probabilities (``oracle``).

    :meth:`labels` are the truth resized by nearest neighbour (exact); :meth:`probabilities`
    are the one-hot maps resized per class, so they are soft where a resized pixel straddles a
    boundary. The run's labels are read once and kept while the same run is asked for.
    """

    name = "oracle"

    def __init__(self, dataset_root: str | os.PathLike[str]):
        self.root = Path(dataset_root)
        if not truth.truth_available(self.root):
            raise _missing_truth_error(self.root, self.name)
        self._run: int | None = None
        self._labels: np.ndarray | None = None

    @cached_property
    def version(self) -> str:
        files = list((self.root / TRUTH_DIR).glob("[0-9][0-9]/labels.npz"))
        return f"{self.name}:{code_version(__name__)}:{_files_fingerprint(files, self.root)}"

    def truth_labels(self, run: RunLike, frames: Sequence[int]) -> np.ndarray:
        """(N, H, W) uint8 truth train ids of ``frames`` at the world's roof resolution."""
        number = run_number(run)
        if self._run != number:
            path = truth.truth_dir(self.root, number) / "labels.npz"
            if not path.is_file():
                raise data.DatasetMissingError(f"{path}: truth labels of run {number:02d} not "
                                               f"found")
            labels = truth.load_labels(self.root, number)
            if labels.ndim != 3 or (labels.size and int(labels.max()) >= _N_CLASSES):
                raise data.DatasetFormatError(
                    path, f"expected (N, H, W) train ids 0..18, found shape {labels.shape}, "
                    f"max {int(labels.max()) if labels.size else None}")
            self._run, self._labels = number, labels
        assert self._labels is not None
        frames = _frame_list(frames)
        beyond = [f for f in frames if f >= len(self._labels)]
        if beyond:
            raise data.DatasetFormatError(
                truth.truth_dir(self.root, number) / "labels.npz",
                f"frames {beyond} requested but the truth of run {number:02d} holds "
                f"{len(self._labels)} frames")
        return self._labels[frames]

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 one-hot truth, resized per class to ``size``."""
        size = _check_size(size)
        labels = self.truth_labels(run, frames)
        out = np.empty((len(labels), _N_CLASSES, *size), np.float32)
        for i, frame_labels in enumerate(labels):
            out[i] = resize_probabilities(one_hot(frame_labels), size)
        return out

    def labels(self, run: RunLike, frames: Sequence[int], size: tuple[int, int]) -> np.ndarray:
        """(N, H, W) uint8 truth labels resized to ``size`` by nearest neighbour."""
        size = _check_size(size)
        labels = self.truth_labels(run, frames)
        out = np.empty((len(labels), *size), np.uint8)
        for i, frame_labels in enumerate(labels):
            out[i] = resize_labels(frame_labels, size)
        return out


class DegradedSource(_Source):
    """The truth degraded like a real network's output (``degraded``, :func:`degrade`), at the
    world's roof resolution, then resized per class to the asked size."""

    name = "degraded"

    def __init__(self, dataset_root: str | os.PathLike[str],
                 settings: Degradation = Degradation()):
        self.root = Path(dataset_root)
        if not truth.truth_available(self.root):
            raise _missing_truth_error(self.root, self.name)
        self.oracle = OracleSource(self.root)
        self.settings = settings

    @cached_property
    def version(self) -> str:
        return f"{self.name}:{self.settings.digest()}:{self.oracle.version}"

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 degraded probabilities at ``size``."""
        size = _check_size(size)
        number = run_number(run)
        frames = _frame_list(frames)
        labels = self.oracle.truth_labels(number, frames)
        out = np.empty((len(frames), _N_CLASSES, *size), np.float32)
        for i, (frame, frame_labels) in enumerate(zip(frames, labels, strict=True)):
            out[i] = resize_probabilities(
                degrade(frame_labels, self.settings, run=number, frame=frame), size)
        return out


class FileSource(_Source):
    """Per-frame probability files under ``directory`` (``files``; layout: module docstring)."""

    name = "files"

    def __init__(self, directory: str | os.PathLike[str], scores: str = "auto"):
        self.directory = Path(directory)
        if scores not in SCORE_MODES:
            raise ValueError(f"scores mode {scores!r} is not one of {', '.join(SCORE_MODES)}")
        self.scores = scores
        if not self.directory.is_dir():
            raise data.DatasetMissingError(
                f"{self.directory}: segmentation folder not found; the 'files' source reads "
                f"{self.directory}/NN/FFFFFF.npz, one (19, H, W) array per garmin frame. Write "
                f"them there or pass another directory, or use 'model' (a segmenter), or "
                f"'oracle' / 'degraded' on the synthetic world.")

    @cached_property
    def version(self) -> str:
        files = list(self.directory.glob("[0-9][0-9]/*.npz"))
        return (f"{self.name}:{code_version(__name__)}:{self.scores}:"
                f"{_files_fingerprint(files, self.directory)}")

    def path(self, run: RunLike, frame: int) -> Path:
        """The file of garmin ``frame`` of ``run``."""
        return probability_file_path(self.directory, run_number(run), frame)

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 probabilities read from the files, resized to ``size``."""
        size = _check_size(size)
        frames = _frame_list(frames)
        out = np.empty((len(frames), _N_CLASSES, *size), np.float32)
        for i, frame in enumerate(frames):
            path = self.path(run, frame)
            scores = read_probability_file(path)
            try:
                probabilities = scores_to_probabilities(scores, self.scores, str(path))
            except ValueError as exc:
                raise data.DatasetFormatError(path, str(exc).removeprefix(f"{path}: ")) from None
            out[i] = resize_probabilities(probabilities, size)
        return out


def _is_torch_module(segmenter: object) -> bool:
    """Whether ``segmenter`` is a loaded torch module (checked without importing torch)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(segmenter, torch.nn.Module)


def _state_digest(module) -> str:
    """Short hash of a torch module's parameters and buffers (names, shapes, values)."""
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        values = tensor.detach().cpu()
        digest.update(f"{name}{tuple(values.shape)}{values.dtype}".encode())
        digest.update(values.double().numpy().tobytes())  # float64 holds every dtype's values
    return digest.hexdigest()[:16]


class ModelSource(_Source):
    """A user-supplied segmenter run on the roof frames (``model``).

    ``segmenter``: a callable ``rgb (H, W, 3) uint8 -> (19, h, w)`` (or (1, 19, h, w)) scores;
    or a torch model: the path of a TorchScript module (``torch.jit.save``; read by
    ``torch.jit.load``), of a ``.pt2`` program (``torch.export.save``), or a loaded
    ``torch.nn.Module`` (moved to the device in place). A torch model receives a float32
    tensor (1, 3, H, W) of RGB values in [0, 1] and returns scores (1, 19, h, w); it runs on the
    GPU when present (``device="auto"``), else on the CPU. ``input_size``: (height, width) the
    frames are read at, None for the video's own size. ``scores``: see the module docstring.
    ``version``: names a callable's behaviour in :attr:`version` (default its qualified name);
    a model file is identified by the SHA-256 of its bytes, a loaded module by that of its
    parameters and buffers.
    """

    name = "model"

    def __init__(self, segmenter: Callable[[np.ndarray], np.ndarray] | str | os.PathLike[str],
                 *, input_size: tuple[int, int] | None = None, scores: str = "auto",
                 device: str = "auto", version: str | None = None):
        if scores not in SCORE_MODES:
            raise ValueError(f"scores mode {scores!r} is not one of {', '.join(SCORE_MODES)}")
        self.scores, self.device = scores, device
        self.input_size = None if input_size is None else _check_size(input_size)
        self._path: Path | None = None
        self._module = None
        self._module_ready = False
        self._callable: Callable[[np.ndarray], np.ndarray] | None = None
        if isinstance(segmenter, str | os.PathLike):
            self._path = Path(segmenter)
            if not self._path.is_file():
                raise FileNotFoundError(f"{self._path}: segmenter file not found (the 'model' "
                                        f"source needs a file saved by torch.jit.save or "
                                        f"torch.export.save, or a callable)")
            self.described = f"torch model {self._path.name}"
        elif _is_torch_module(segmenter):
            self._module = segmenter
            self.described = version or f"torch module {type(segmenter).__qualname__}"
        elif callable(segmenter):
            self._callable = segmenter
            qualname = getattr(segmenter, "__qualname__", type(segmenter).__qualname__)
            self.described = version or f"{getattr(segmenter, '__module__', '')}.{qualname}"
        else:
            raise TypeError(f"segmenter must be a callable or the path of a torch model file, "
                            f"got {type(segmenter).__name__}")

    @cached_property
    def version(self) -> str:
        if self._path is not None:
            identity = "torch-" + hashlib.sha256(self._path.read_bytes()).hexdigest()[:16]
        elif self._module is not None:
            identity = f"{self.described}-{_state_digest(self._module)}"
        else:
            identity = self.described
        return (f"{self.name}:{code_version(__name__)}:{identity}:{self.input_size}:"
                f"{self.scores}")

    def _torch_module(self):
        """torch and the model, loaded (or moved) onto ``self.device`` at the first call."""
        import torch  # only this source needs torch

        if self._module_ready:
            return torch, self._module
        if self.device == "auto":
            self.device = "cuda" if torch.cuda.is_available() else "cpu"
        if self._path is None:
            self._module = self._module.to(self.device).eval()
        elif self._path.suffix == _EXPORTED_PROGRAM_SUFFIX:
            from torch.export.passes import move_to_device_pass

            program = move_to_device_pass(torch.export.load(str(self._path)), self.device)
            self._module = program.module()  # an exported graph is already in inference form
        else:
            self._module = torch.jit.load(str(self._path), map_location=self.device).eval()
        self._module_ready = True
        return torch, self._module

    def scores_of(self, rgb: np.ndarray) -> np.ndarray:
        """The segmenter's raw output for one (H, W, 3) uint8 RGB frame, as a float32 array."""
        if self._callable is not None:
            return np.asarray(self._callable(rgb), dtype=np.float32)
        torch, module = self._torch_module()
        tensor = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None]
        tensor = tensor.to(device=self.device, dtype=torch.float32) / 255.0
        with torch.inference_mode():
            output = module(tensor)
        return output.detach().float().cpu().numpy()

    def probabilities(self, run: RunLike, frames: Sequence[int],
                      size: tuple[int, int]) -> np.ndarray:
        """(N, 19, H, W) float32 probabilities of the segmenter on the roof frames of ``run``
        (a :class:`dreyeve.data.Run`: this source reads the video), resized to ``size``."""
        if not isinstance(run, data.Run):
            raise TypeError("the 'model' source reads the roof video: pass a dreyeve.data.Run, "
                            f"not {type(run).__name__}")
        size = _check_size(size)
        frames = _frame_list(frames)
        out = np.empty((len(frames), _N_CLASSES, *size), np.float32)
        for i, frame in enumerate(frames):
            scores = self.scores_of(run.garmin_frame(frame, self.input_size))
            if scores.ndim == 4 and scores.shape[0] == 1:
                scores = scores[0]
            where = f"{self.described} on frame {frame} of run {run.number:02d}"
            if scores.ndim != 3 or scores.shape[0] != _N_CLASSES or 0 in scores.shape:
                raise ValueError(f"{where}: output of shape {scores.shape}, expected (19, h, w) "
                                 f"or (1, 19, h, w) class scores")
            out[i] = resize_probabilities(scores_to_probabilities(scores, self.scores, where),
                                          size)
        return out


def check_kind(kind: str) -> None:
    """Raise ValueError unless ``kind`` is one of :data:`SOURCE_KINDS`; an old name's message
    names the kind that replaced it (:data:`RENAMED_KINDS`)."""
    if kind in RENAMED_KINDS:
        raise ValueError(f"segmentation source {kind!r} is now called "
                         f"{RENAMED_KINDS[kind]!r}: set segmentation_source / segmentation_kind "
                         f"to {RENAMED_KINDS[kind]!r}")
    if kind not in SOURCE_KINDS:
        raise ValueError(f"unknown segmentation source {kind!r}: choose one of "
                         f"{', '.join(SOURCE_KINDS)}")


def segmentation_source(kind: str, dataset_root: str | os.PathLike[str] | None = None,
                        **options) -> ProbabilitySource:
    """The segmentation source ``kind`` (one of :data:`SOURCE_KINDS`).

    Options by kind:
        oracle: none.
        degraded: the fields of :class:`Degradation` (``seed``, ``strength``, ...), or
            ``settings=Degradation(...)``.
        files: ``directory`` (default ``dataset_root / "segmentation"``), ``scores``.
        model: ``segmenter`` (required), ``input_size``, ``scores``, ``device``, ``version``
            (see :class:`ModelSource`).

    Raises:
        DatasetMissingError: the source's data is absent (no truth folder for oracle /
            degraded, no folder for files); the message names the path and the alternatives.
        ValueError / TypeError: an unknown kind or option, or a missing required option.
    """
    check_kind(kind)
    if kind == "model":
        if "segmenter" not in options:
            raise TypeError("the 'model' segmentation source needs segmenter=: a callable "
                            "rgb (H, W, 3) uint8 -> (19, h, w) scores, or the path of a "
                            "TorchScript (torch.jit.save) or .pt2 (torch.export.save) model")
        return ModelSource(options.pop("segmenter"), **options)
    if kind == "files" and options.get("directory"):
        return FileSource(options.pop("directory"), **options)
    if kind == "files":
        options.pop("directory", None)  # an empty directory means the default
    if dataset_root is None or str(dataset_root) == "":
        raise ValueError(f"the {kind!r} segmentation source needs dataset_root")
    root = Path(dataset_root)
    if kind == "files":
        return FileSource(root / SEGMENTATION_DIR, **options)
    if kind == "oracle":
        if options:
            raise TypeError(f"the 'oracle' segmentation source takes no options, got "
                            f"{sorted(options)}")
        return OracleSource(root)
    settings = options.pop("settings", None)
    if settings is not None and options:
        raise TypeError("give either settings= or Degradation fields, not both")
    return DegradedSource(root, settings if settings is not None else Degradation(**options))


def quality_against_truth(dataset: data.Dataset, source: ProbabilitySource, *,
                          step: int = 25) -> tuple[float, pd.Series, pd.DataFrame, int]:
    """A source's labels against the synthetic world's truth on every ``step``-th frame of every
    run, at the roof video's resolution.

    Returns:
        mIoU, per-class IoU (:func:`miou`), the confusion matrix (:func:`confusion_matrix`) and
        the number of frames compared.
    """
    truth_source = segmentation_source("oracle", dataset.root)
    predicted, true = [], []
    for number in dataset.runs:
        run = dataset.run(number)
        video = run.video(data.GARMIN_VIDEO)
        frames = list(range(0, run.n_frames, step))
        predicted.append(source.labels(number, frames, (video.height, video.width)))
        true.append(truth_source.labels(number, frames, (video.height, video.width)))
    predicted, true = np.concatenate(predicted), np.concatenate(true)
    mean_iou, per_class = miou(predicted, true)
    return mean_iou, per_class, confusion_matrix(predicted, true), len(true)
