"""Table 4.2's metrics (thesis Sec. 4.2.4, l.1118-1138), one pure function each.

Every function takes predicted and true boxes as arrays ``(N, 4)`` of ``(x_min, y_min, x_max,
y_max)`` in pixels (the bird's-eye frame's; Table 4.2 uses 1920x1080) and returns ``(N,)``, one
value per box pair; Table 4.2 reports their means. Predicted boxes are expected ordered
(:func:`ordered`); sides are floored at :data:`MIN_SIDE_PX` where they divide.
"""

from __future__ import annotations

import numpy as np

#: Smallest box side (px) used as a divisor: a degenerate prediction (zero height, say) scores
#: a large but finite aspect-ratio error instead of infinity.
MIN_SIDE_PX = 1.0


def _split(boxes: np.ndarray) -> tuple[np.ndarray, ...]:
    b = np.asarray(boxes, dtype=float)
    if b.ndim != 2 or b.shape[1] != 4:
        raise ValueError(f"boxes must be (N, 4), got {b.shape}")
    return b[:, 0], b[:, 1], b[:, 2], b[:, 3]


def ordered(boxes: np.ndarray) -> tuple[np.ndarray, int]:
    """Boxes with ``x_min <= x_max`` and ``y_min <= y_max`` (swapped where not).

    Returns:
        the ordered boxes ``(N, 4)`` and how many boxes needed a swap.
    """
    b = np.asarray(boxes, dtype=float)
    x0, y0, x1, y1 = _split(b)
    swapped = int(((x1 < x0) | (y1 < y0)).sum())
    return np.stack([np.minimum(x0, x1), np.minimum(y0, y1), np.maximum(x0, x1),
                     np.maximum(y0, y1)], axis=1), swapped


def iou(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Intersection over union A(P ∩ T) / A(P ∪ T).

    Returns:
        ``(N,)`` in [0, 1]; 0 where the union is empty.
    """
    px0, py0, px1, py1 = _split(pred)
    tx0, ty0, tx1, ty1 = _split(true)
    iw = np.clip(np.minimum(px1, tx1) - np.maximum(px0, tx0), 0, None)
    ih = np.clip(np.minimum(py1, ty1) - np.maximum(py0, ty0), 0, None)
    inter = iw * ih
    union = (px1 - px0) * (py1 - py0) + (tx1 - tx0) * (ty1 - ty0) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def centroid_distance(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Euclidean distance between the box centres (CD).

    Returns:
        ``(N,)`` pixels.
    """
    px0, py0, px1, py1 = _split(pred)
    tx0, ty0, tx1, ty1 = _split(true)
    return np.hypot((px0 + px1 - tx0 - tx1) / 2, (py0 + py1 - ty0 - ty1) / 2)


def height_error(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """hE: ``|h_p - h_t| / h_t``.

    Returns:
        ``(N,)`` fractions of the true height (Table 4.2 prints fractions: 0.21 = 21 %).
    """
    _, py0, _, py1 = _split(pred)
    _, ty0, _, ty1 = _split(true)
    h_t = np.maximum(ty1 - ty0, MIN_SIDE_PX)
    return np.abs((py1 - py0) - (ty1 - ty0)) / h_t


def width_error(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """wE: ``|w_p - w_t| / w_t``.

    Returns:
        ``(N,)`` fractions of the true width.
    """
    px0, _, px1, _ = _split(pred)
    tx0, _, tx1, _ = _split(true)
    w_t = np.maximum(tx1 - tx0, MIN_SIDE_PX)
    return np.abs((px1 - px0) - (tx1 - tx0)) / w_t


def aspect_error(pred: np.ndarray, true: np.ndarray) -> np.ndarray:
    """arE (Eq. 4.9): ``|w_p / h_p - w_t / h_t|``.

    Returns:
        ``(N,)``, unitless.
    """
    px0, py0, px1, py1 = _split(pred)
    tx0, ty0, tx1, ty1 = _split(true)
    return np.abs((px1 - px0) / np.maximum(py1 - py0, MIN_SIDE_PX)
                  - (tx1 - tx0) / np.maximum(ty1 - ty0, MIN_SIDE_PX))


#: Table 4.2's columns: name -> (function, higher is better).
METRICS = {
    "iou": (iou, True),
    "cd_px": (centroid_distance, False),
    "he": (height_error, False),
    "we": (width_error, False),
    "are": (aspect_error, False),
}


def fractions_to_pixels(boxes: np.ndarray, frame: tuple[int, int]) -> np.ndarray:
    """Boxes in fractions of a frame -> pixels of a ``(width, height)`` frame.

    Returns:
        ``(N, 4)`` pixels.
    """
    w, h = frame
    return np.asarray(boxes, dtype=float) * np.array([w, h, w, h], dtype=float)
