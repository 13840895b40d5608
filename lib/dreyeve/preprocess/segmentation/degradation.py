"""The ``degraded`` source's errors: the truth degraded the way a real network errs
(:func:`degrade`, settings :class:`Degradation`).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import cv2
import numpy as np
from scipy import ndimage, special

from ...data import CITYSCAPES_CLASSES
from .interface import (
    _CONFUSION_SOFTNESS,
    _N_CLASSES,
    _NEGLIGIBLE_WEIGHT,
    CONFUSION_PAIRS,
    DILATION10_SIZE,
)

#: Key-frame fields kept per process: a frame blends two per stream (three streams), and the
#: next frames mostly reuse them.
_KEY_FIELD_CACHE = 12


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


#: Each class's partners (-1 padded) and how many it has.
_PARTNERS = _class_partners()
_PARTNER_COUNTS = (_PARTNERS >= 0).sum(axis=1)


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


@functools.lru_cache(maxsize=_KEY_FIELD_CACHE)
def _key_field(shape: tuple[int, int], correlation_px: float,
               key: tuple[int, ...]) -> np.ndarray:
    """:func:`smooth_field`, kept for the next frames (read-only): consecutive frames blend the
    same key-frame fields."""
    field = smooth_field(shape, correlation_px, key)
    field.flags.writeable = False
    return field


def _frame_field(settings: Degradation, run: int, frame: int, stream: int,
                 shape: tuple[int, int], correlation_px: float) -> np.ndarray:
    """A unit-variance field that changes smoothly over ``temporal_scale_frames`` frames: two
    independent key-frame fields blended with weights cos and sin of the phase between them."""
    key, step = divmod(int(frame), int(settings.temporal_scale_frames))
    phase = 0.5 * math.pi * step / settings.temporal_scale_frames
    shape = (int(shape[0]), int(shape[1]))
    first = _key_field(shape, float(correlation_px), (settings.seed, run, stream, key))
    if step == 0:
        return first
    second = _key_field(shape, float(correlation_px), (settings.seed, run, stream, key + 1))
    return math.cos(phase) * first + math.sin(phase) * second


def _label_type(shape: tuple[int, ...]) -> int:
    """The narrowest label type OpenCV's connected components can use for a mask of ``shape``
    (one class holds at most a pixel in four as separate 8-connected components)."""
    most = ((shape[0] + 1) // 2) * ((shape[1] + 1) // 2)
    return cv2.CV_16U if most < np.iinfo(np.uint16).max else cv2.CV_32S


def _components(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """8-connected components of a uint8 mask: (label map, stats) as OpenCV gives them."""
    _, components, stats, _ = cv2.connectedComponentsWithStats(
        mask, connectivity=8, ltype=_label_type(mask.shape))
    return components, stats


def _absorb(labels: np.ndarray, min_area_px: float
            ) -> tuple[np.ndarray, dict[int, tuple[np.ndarray, np.ndarray]], set[int]]:
    """:func:`absorb_small_objects`, also returning each class's components in ``labels``
    (class -> (label map, stats)) and the classes that took pixels from absorbed components."""
    out = labels.copy()
    components: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    grown: set[int] = set()
    height, width = labels.shape
    ring_kernel = np.ones((3, 3), np.uint8)
    for cls in _classes_present(labels):
        label_map, stats = _components((labels == cls).view(np.uint8))
        components[cls] = (label_map, stats)
        if min_area_px <= 0:
            continue
        small = np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] < min_area_px) + 1
        for component in small:
            x, y, w, h = stats[component, :4]
            y0, y1 = max(y - 1, 0), min(y + h + 1, height)
            x0, x1 = max(x - 1, 0), min(x + w + 1, width)
            inside = label_map[y0:y1, x0:x1] == component
            ring = cv2.dilate(inside.astype(np.uint8), ring_kernel).astype(bool) & ~inside
            around = labels[y0:y1, x0:x1][ring]
            if around.size:  # a component filling the whole frame has nothing around it
                taker = int(np.bincount(around).argmax())
                out[y0:y1, x0:x1][inside] = taker
                if taker != cls:
                    grown.add(taker)
    return out, components, grown


def absorb_small_objects(labels: np.ndarray, min_area_px: float) -> np.ndarray:
    """Small-object misses: every 8-connected component of one class with fewer than
    ``min_area_px`` pixels takes the most common class on its outer border (the surrounding
    class). (H, W) train ids in, a new (H, W) uint8 array out."""
    labels = np.asarray(labels, dtype=np.uint8)
    if min_area_px <= 0:
        return labels.copy()
    return _absorb(labels, min_area_px)[0]


def _component_ids(labels: np.ndarray,
                   known: dict[int, tuple[np.ndarray, np.ndarray]] | None = None,
                   grown: set[int] = frozenset()) -> tuple[np.ndarray, np.ndarray]:
    """Every pixel's 8-connected one-class component as one id over all classes, and each
    id's area in pixels: (H, W) int32 ids, (n,) int64 areas.

    ``known``: the components of an earlier label map that differs from ``labels`` only by
    pixels moved into the classes ``grown`` (:func:`_absorb`); the other classes' components
    are taken from it (a class that only lost whole components keeps the others unchanged).
    """
    within = np.zeros(labels.shape, np.int32)  # the component's number within its class
    offsets = np.zeros(_N_CLASSES, np.int64)
    areas = []
    offset = 0
    for cls in _classes_present(labels):
        if known is not None and cls in known and cls not in grown:
            label_map, stats = known[cls]
            # components absorbed since are not in labels: their numbers are never looked up
            within += np.where(labels == cls, label_map, 0)
        else:
            label_map, stats = _components((labels == cls).view(np.uint8))
            within += label_map  # 0 outside the class
        offsets[cls] = offset - 1  # number 1 is the class's first component
        areas.append(stats[1:, cv2.CC_STAT_AREA].astype(np.int64))
        offset += len(stats) - 1
    ids = within + offsets[labels].astype(np.int32)
    return ids, np.concatenate(areas) if areas else np.zeros(0, np.int64)


def _classes_present(labels: np.ndarray) -> list[int]:
    """The train ids that occur in ``labels``, ascending."""
    return np.flatnonzero(np.bincount(labels.reshape(-1), minlength=_N_CLASSES)).tolist()


def component_areas(labels: np.ndarray) -> np.ndarray:
    """(H, W) int64: the area in pixels of the 8-connected one-class component of each pixel."""
    ids, areas = _component_ids(np.asarray(labels, dtype=np.uint8))
    return areas[ids]


def confused_partner(labels: np.ndarray, patch_field: np.ndarray, partner_field: np.ndarray,
                     rate: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Class confusions: where the smooth ``patch_field`` (unit variance) exceeds its
    ``1 - rate`` normal quantile, pixels of a paired class go (softly) to a partner, chosen among
    the class's partners by ``partner_field``. ``rate``: a share, or an (H, W) share per pixel.

    Returns:
        partner (H, W) int64 train ids (-1 for classes without a partner) and its probability
        weight (H, W) float32, above 0.5 where the label flips.
    """
    rate = np.clip(np.broadcast_to(np.asarray(rate, dtype=np.float64), labels.shape), 0.0, 1.0)
    threshold = special.ndtri(1.0 - rate)  # +inf where the rate is 0, -inf where it is 1
    return _confusion(labels, patch_field, partner_field, threshold)


def _confusion(labels: np.ndarray, patch_field: np.ndarray, partner_field: np.ndarray,
               threshold: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`confused_partner` given the (H, W) float64 thresholds of ``patch_field``."""
    k = _PARTNER_COUNTS[labels]
    choice = np.minimum((special.ndtr(partner_field) * k).astype(np.int64),
                        np.maximum(k - 1, 0))
    # a class without partners reads its row's first entry, -1
    partner = _PARTNERS.reshape(-1)[labels.astype(np.int64) * _PARTNERS.shape[1] + choice]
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
    labels = np.asarray(labels).astype(np.int8)  # train ids 0..18, and -1: none
    other = np.full(labels.shape, -1, np.int8)
    # The first differing 4-neighbour in the order above, below, left, right.
    for here, there in (((slice(1, None), slice(None)), (slice(None, -1), slice(None))),
                        ((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                        ((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                        ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
        own, neighbour, unset = labels[here], labels[there], other[here]
        differs = (neighbour != own) & (unset < 0)
        unset[differs] = neighbour[differs]
    boundary = other >= 0
    if not boundary.any():
        return np.full(labels.shape, np.inf, np.float32), labels.astype(np.int64)
    rows, cols = ndimage.distance_transform_edt(~boundary, return_distances=False,
                                                return_indices=True)
    here_rows, here_cols = np.indices(labels.shape, np.int32)
    squared = (rows - here_rows) ** 2 + (cols - here_cols) ** 2
    # float32's correctly rounded root of the exact squared distance: what float64's root
    # rounds to in float32
    distance = np.sqrt(squared.astype(np.float32))
    nearest = rows * labels.shape[1] + cols
    nearest_label, nearest_other = labels.reshape(-1)[nearest], other.reshape(-1)[nearest]
    neighbour = np.where(nearest_label == labels, nearest_other, nearest_label)
    return distance, neighbour.astype(np.int64)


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
        (19, H, W) float32 probabilities, each pixel summing to 1 (a view of an (H, W, 19)
        array: classes last in memory).
    """
    return _dense(*_degraded_parts(labels, settings, run=run, frame=frame))


def _degraded_parts(labels: np.ndarray, settings: Degradation, *, run: int, frame: int
                    ) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """:func:`degrade`'s probabilities given sparsely (:func:`_assemble`): the (H, W) value of
    every class not named and three (train ids, values) pairs of (H, W) arrays."""
    labels = np.asarray(labels, dtype=np.uint8)
    if labels.ndim != 2:
        raise ValueError(f"labels must be (H, W), got {labels.shape}")
    if labels.size and int(labels.max()) >= _N_CLASSES:
        raise ValueError(f"labels hold {int(labels.max())}, not a train id (0..18)")
    shape = labels.shape
    scale = shape[0] / DILATION10_SIZE[0]
    s = settings

    kept, components, grown = _absorb(labels, s.strength * s.min_object_px * scale ** 2)

    patch_field = _frame_field(s, run, frame, 1, shape, s.confusion_scale_px * scale)
    partner_field = _frame_field(s, run, frame, 2, shape, s.confusion_scale_px * scale)
    # The confusion rate depends on a pixel's component only: its threshold is computed per
    # component (the same arithmetic as per pixel), then looked up.
    ids, areas = _component_ids(kept, components, grown)
    area_ratio = (s.confusion_area_px * scale ** 2) / areas
    rate = np.clip(s.strength * s.confusion_rate * np.minimum(1.0, area_ratio), 0.0, 1.0)
    threshold = special.ndtri(1.0 - rate)[ids]  # +inf where the rate is 0, -inf where it is 1
    partner, confusion = _confusion(kept, patch_field, partner_field, threshold)
    confused = np.where(confusion > 0.5, partner, kept).astype(np.int8)

    distance, neighbour = boundary_neighbours(confused)
    shift_field = _frame_field(s, run, frame, 3, shape, s.boundary_scale_px * scale)
    # The field moves a boundary between classes a < b into a where positive, into b otherwise.
    toward = np.where(confused < neighbour, 1.0, -1.0).astype(np.float32)
    shift = toward * shift_field * (s.strength * s.boundary_shift_px * scale)
    # Boundaries lie half a pixel beyond the boundary pixels' centres.
    across = special.expit((shift - (distance + 0.5)) / (s.boundary_softness_px * scale))
    across = np.where(across < _NEGLIGIBLE_WEIGHT, 0.0, across).astype(np.float32)

    own_weight = (1.0 - confusion) * (1.0 - across)
    partner_weight = np.where(partner >= 0, confusion * (1.0 - across), 0.0)
    return _assemble(kept, partner, neighbour, own_weight, partner_weight, across, s.smoothing)


def _assemble(kept: np.ndarray, partner: np.ndarray, neighbour: np.ndarray,
              own_weight: np.ndarray, partner_weight: np.ndarray, across: np.ndarray,
              smoothing: float) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """The probabilities of every class of every pixel, given sparsely: each pixel's weights
    of its own class, its partner (``partner`` -1: none) and the class across the boundary,
    summed where two of them name the same class (in float64, in that order), ``smoothing``
    spread over all classes, each pixel normalised.

    At most three classes of a pixel carry weight; every other class holds the smoothing share
    alone, so only those three are computed, and each pixel's sum is that share times the other
    classes plus the three values (the dense sum over 19 classes in float32 could differ by a
    rounding of float32).

    Returns:
        (H, W) float32 the probability of every class not named, and three pairs of (H, W)
        train ids and (H, W) float32 probabilities: the own class, the partner and the
        neighbour; a partner or neighbour that is not a class of its own names the pixel's own
        class with the first value (what :func:`_dense` reads).
    """
    shape = kept.shape
    kept = kept.reshape(-1)
    partner = partner.reshape(-1)
    neighbour = neighbour.reshape(-1)
    own_weight = own_weight.reshape(-1).astype(np.float32)
    partner_weight = partner_weight.reshape(-1).astype(np.float32)
    across = across.reshape(-1).astype(np.float32)
    same_pk = partner == kept  # a partner of -1 (none) is never the pixel's class
    same_nk = neighbour == kept
    same_np = neighbour == partner
    # Each named class's total, as a dense accumulation in float64 would form it: a class named
    # once holds its float32 weight exactly; where two coincide, the float64 sum (few pixels).
    own_total = own_weight.copy()
    partner_total = partner_weight.copy()
    both = np.flatnonzero(same_pk | same_nk)
    own_total[both] = (own_weight[both].astype(np.float64)
                       + partner_weight[both].astype(np.float64) * same_pk[both]
                       + across[both].astype(np.float64) * same_nk[both]).astype(np.float32)
    both = np.flatnonzero(same_np)
    partner_total[both] = (partner_weight[both].astype(np.float64)
                           + across[both].astype(np.float64)).astype(np.float32)
    has_partner = (partner >= 0) & ~same_pk
    has_neighbour = ~(same_nk | same_np)
    base = np.float32(smoothing / _N_CLASSES)
    keep_share = 1.0 - smoothing
    own_p = keep_share * own_total + base
    partner_p = np.where(has_partner, keep_share * partner_total + base, base)
    neighbour_p = np.where(has_neighbour, keep_share * across + base, base)
    named = has_partner.view(np.uint8) + has_neighbour.view(np.uint8)
    pixel_sum = ((np.float32(_N_CLASSES - 1) - named) * base + own_p
                 + partner_p * has_partner + neighbour_p * has_neighbour)
    if not (pixel_sum > 0).all():
        raise ValueError("a pixel's class probabilities sum to 0")
    other = base / pixel_sum
    own = own_p / pixel_sum
    # A class that is not named is given the pixel's own class and the first value: it adds
    # nothing, and a dense write of it is overwritten by the own class's.
    return other.reshape(shape), [
        (np.where(has_neighbour, neighbour, kept).reshape(shape),
         np.where(has_neighbour, neighbour_p / pixel_sum, other).reshape(shape)),
        (np.where(has_partner, partner, kept).reshape(shape),
         np.where(has_partner, partner_p / pixel_sum, other).reshape(shape)),
        (kept.reshape(shape), own.reshape(shape))]


def _dense(other: np.ndarray, named: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """(19, H, W) float32 probabilities of :func:`_assemble`'s sparse ones (a view of an
    (H, W, 19) array: classes last in memory, as resizing per class reads them)."""
    shape = other.shape
    n_pixels = other.size
    probabilities = np.empty((n_pixels, _N_CLASSES), np.float32)
    probabilities[...] = other.reshape(-1, 1)
    flat = probabilities.reshape(-1)
    first = np.arange(0, n_pixels * _N_CLASSES, _N_CLASSES)  # each pixel's class 0
    for classes, values in named:  # the own class last
        flat[first + classes.reshape(-1)] = values.reshape(-1)
    return probabilities.reshape(*shape, _N_CLASSES).transpose(2, 0, 1)
