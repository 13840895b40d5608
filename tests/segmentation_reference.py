"""The degraded segmentation source as first written (one dense pass per step), kept as the
reference the faster :func:`dreyeve.preprocess.segmentation.degrade` must match to float32
rounding (tests/test_segmentation.py, benchmarks/bench_segmentation.py).

Shared pieces (settings, the smooth random fields, the constants) come from the library; the
steps are the original's: per-class connected components twice, a per-pixel threshold, the
boundary search with ``np.roll``, and one ``bincount`` over every class of every pixel.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy import ndimage, special

from dreyeve.data import CITYSCAPES_CLASSES
from dreyeve.preprocess import segmentation as seg
from dreyeve.preprocess.segmentation.arrays import normalise_probabilities
from dreyeve.preprocess.segmentation.interface import (
    _CONFUSION_SOFTNESS,
    _N_CLASSES,
    _NEGLIGIBLE_WEIGHT,
    CONFUSION_PAIRS,
    DILATION10_SIZE,
)

Degradation = seg.Degradation
DEFAULT = Degradation()


def _class_partners() -> np.ndarray:
    """(19, k) partner train ids of each class from :data:`CONFUSION_PAIRS`, -1 padded."""
    index = {name: i for i, name in enumerate(CITYSCAPES_CLASSES)}
    partners: list[list[int]] = [[] for _ in CITYSCAPES_CLASSES]
    for a, b in CONFUSION_PAIRS:
        partners[index[a]].append(index[b])
        partners[index[b]].append(index[a])
    width = max(len(p) for p in partners)
    return np.array([p + [-1] * (width - len(p)) for p in partners], dtype=np.int64)


def _frame_field(settings: Degradation, run: int, frame: int, stream: int,
                 shape: tuple[int, int], correlation_px: float) -> np.ndarray:
    """A unit-variance field that changes smoothly over ``temporal_scale_frames`` frames: two
    independent key-frame fields blended with weights cos and sin of the phase between them."""
    key, step = divmod(int(frame), int(settings.temporal_scale_frames))
    phase = 0.5 * math.pi * step / settings.temporal_scale_frames
    first = seg.smooth_field(shape, correlation_px, (settings.seed, run, stream, key))
    if step == 0:
        return first
    second = seg.smooth_field(shape, correlation_px, (settings.seed, run, stream, key + 1))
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


def degrade(labels: np.ndarray, settings: Degradation = DEFAULT, *, run: int = 0,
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


def resize_probabilities(probabilities: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The resize of the probabilities as first written: channels last, OpenCV's resize four
    channels at a time (:func:`dreyeve.data.resize`), renormalised."""
    from dreyeve import data

    probabilities = np.asarray(probabilities, dtype=np.float32)
    if probabilities.shape[1:] != tuple(size):
        channels_last = np.ascontiguousarray(probabilities.transpose(1, 2, 0))
        probabilities = data.resize(channels_last, size).transpose(2, 0, 1)
    return normalise_probabilities(np.clip(probabilities, 0.0, None))


def one_hot(labels: np.ndarray) -> np.ndarray:
    """(H, W) train ids -> (19, H, W) float32 one-hot, the dense comparison of every class."""
    return (np.arange(_N_CLASSES)[:, None, None] == np.asarray(labels)[None]).astype(np.float32)
