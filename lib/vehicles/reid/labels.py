"""Automatic labelling (Fig. 4.3, Eqs. 4.1-4.3): triplets from tracklets, and what the tracker's
errors cost.

For a detection x_i of tracklet t(x_i), the positives are the other detections of its tracklet
(Eq. 4.1) and the negatives the detections of other tracklets (Eq. 4.2). The thesis draws them
"for each video" (l.932): ``negatives="sequence"`` (the default) takes the negative from another
tracklet of the anchor's sequence; ``"any"`` from any other tracklet (the released code's
window over all videos), where a fleet vehicle seen at another location is a wrong negative by
construction.

Against the truth (each detection's identity: the truth box it overlaps most in its frame, IoU
at least 0.5, else 0 for a false alarm), a triplet's label is wrong when its positive is not the
anchor's identity (a tracker's switch or a false alarm) or its negative is.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from .track import corners, iou_matrix


def truth_identity(tracks: pd.DataFrame, gt: pd.DataFrame, iou_min: float = 0.5) -> np.ndarray:
    """Each row's true identity (one-to-one per frame by the Hungarian method; 0: none)."""
    out = np.zeros(len(tracks), dtype=np.int64)
    g_by = dict(iter(gt.groupby("frame")))
    positions = {idx: k for k, idx in enumerate(tracks.index)}
    for frame, h in tracks.groupby("frame"):
        g = g_by.get(frame)
        if g is None:
            continue
        iou = iou_matrix(corners(h), corners(g))
        rows, cols = linear_sum_assignment(-iou)
        for r, c in zip(rows, cols, strict=True):
            if iou[r, c] >= iou_min:
                out[positions[h.index[r]]] = int(g["id"].iloc[c])
    return out


def crop(image: np.ndarray, box: np.ndarray, size: int) -> np.ndarray:
    """The box's pixels (0-based corners, clipped to the frame, at least one pixel) resized
    to ``size x size`` (area interpolation)."""
    import cv2

    h, w = image.shape[:2]
    x0 = min(max(int(np.floor(box[0])), 0), w - 1)
    y0 = min(max(int(np.floor(box[1])), 0), h - 1)
    x1 = max(min(int(np.ceil(box[2])), w), x0 + 1)
    y1 = max(min(int(np.ceil(box[3])), h), y0 + 1)
    return cv2.resize(np.ascontiguousarray(image[y0:y1, x0:x1]), (size, size),
                      interpolation=cv2.INTER_AREA)


def crops(frame_paths: list[str], boxes: np.ndarray, size: int) -> np.ndarray:
    """RGB crops ``(N, size, size, 3)`` uint8 of ``boxes`` (corners) in the frames named."""
    import cv2

    out = np.empty((len(boxes), size, size, 3), dtype=np.uint8)
    images: dict[str, np.ndarray] = {}
    for k, (path, box) in enumerate(zip(frame_paths, boxes, strict=True)):
        if path not in images:
            image = cv2.imread(path)
            if image is None:
                raise FileNotFoundError(path)
            images = {path: image[..., ::-1]}
        out[k] = crop(images[path], box, size)
    return out


def sample_triplets(labels: np.ndarray, groups: np.ndarray, n: int, seed: int, *,
                    negatives: str = "sequence") -> np.ndarray:
    """``n`` triplets ``(anchor, positive, negative)`` of row indices (Eq. 4.3): the anchor of a
    label with at least two rows, the positive another row of its label, the negative a row of
    another label (of the anchor's group when ``negatives="sequence"`` and the group has
    another label, else of any).

    Args:
        labels: each row's tracklet (or, for the supervised ceiling, identity).
        groups: each row's sequence.
    """
    if negatives not in ("sequence", "any"):
        raise ValueError(f"negatives must be 'sequence' or 'any', not {negatives!r}")
    rng = np.random.default_rng([seed, 227])
    labels = np.asarray(labels)
    groups = np.asarray(groups)
    by_label = {lab: np.nonzero(labels == lab)[0] for lab in np.unique(labels)}
    anchors_ok = np.nonzero([len(by_label[lab]) >= 2 for lab in labels])[0]
    if len(anchors_ok) == 0 or len(by_label) < 2:
        raise ValueError("triplets need a label with two rows and at least two labels")
    by_group = {g: np.nonzero(groups == g)[0] for g in np.unique(groups)}
    out = np.empty((n, 3), dtype=np.int64)
    for k in range(n):
        a = int(anchors_ok[rng.integers(len(anchors_ok))])
        same = by_label[labels[a]]
        p = int(same[rng.integers(len(same) - 1)])
        p = p if p != a else int(same[-1])
        pool = by_group[groups[a]] if negatives == "sequence" else None
        if pool is not None:
            pool = pool[labels[pool] != labels[a]]
        if pool is None or len(pool) == 0:
            pool = np.nonzero(labels != labels[a])[0]
        out[k] = (a, p, int(pool[rng.integers(len(pool))]))
    return out


def label_errors(triplets: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Shares of triplets whose positive (negative) label is wrong against the truth (module
    docstring), and of triplets with either wrong."""
    truth = np.asarray(truth)
    a, p, n = truth[triplets[:, 0]], truth[triplets[:, 1]], truth[triplets[:, 2]]
    wrong_pos = (a != p) | (a == 0) | (p == 0)
    wrong_neg = (a == n) & (a != 0)
    return {"triplets": int(len(triplets)), "wrong_positive": float(wrong_pos.mean()),
            "wrong_negative": float(wrong_neg.mean()),
            "wrong_any": float((wrong_pos | wrong_neg).mean())}


def purity(track_ids: np.ndarray, truth: np.ndarray) -> pd.DataFrame:
    """Per tracklet: detections, majority identity, the share of its detections of that
    identity (1: pure)."""
    frame = pd.DataFrame({"tracklet": track_ids, "truth": truth})
    rows = []
    for t, g in frame.groupby("tracklet"):
        counts = g["truth"].value_counts()
        rows.append({"tracklet": t, "detections": len(g), "identity": int(counts.index[0]),
                     "purity": float(counts.iloc[0] / len(g))})
    return pd.DataFrame(rows)
