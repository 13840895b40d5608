"""Sec. 4.2.2's post-processing: the discriminator f(e(t)) -> {0, 1} (Eq. 4.7) that keeps a
candidate's boxes only when they look reliable, and D(t) (Eq. 4.8), the candidates it keeps.

The thesis's filter is "a rule-based ontology which leverages entity information (vehicle
model, distance, ...)"; its rules are not published. Ours read only what the released list
holds (the frontal box, distance, model id; never the world's truth):

* ``inside``: the frontal box keeps ``margin_px`` pixels from every border of the frame (a box
  that touches it is cut by the frame);
* ``size``: the box's height times the distance, against the median of that product over the
  candidates of the same model (the pinhole camera makes it about constant per model): below
  ``size_ratio`` of it, part of the vehicle is hidden;
* ``ground``: the box's bottom row against the row where the road lies at that distance, a
  robust fit ``y_max = a + b / distance`` over all candidates: a bottom more than ``ground_tol``
  (fraction of the frame's height) above it means the wheels are hidden;
* ``area``: at least ``min_area_px`` pixels.

:func:`filter_quality` measures the filter against the truth (occluded or truncated):
precision and recall of the rejections, per rule and together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .pairs import FRONTAL


@dataclass(frozen=True)
class FilterSettings:
    """The rules' parameters (module docstring).

    Attributes:
        margin_px: pixels a frontal box keeps from the frame's borders.
        size_ratio: least height x distance, as a share of the model's median.
        ground_tol: largest rise of the box's bottom above the road's row (share of the height).
        min_area_px: least frontal box area (pixels).
        min_model_boxes: a model with fewer candidates is judged against all models' median.
    """

    margin_px: float = 1.0
    size_ratio: float = 0.7
    ground_tol: float = 0.03
    min_area_px: float = 12.0
    min_model_boxes: int = 5


def _ground_fit(inv_distance: np.ndarray, bottom: np.ndarray, rounds: int = 3
                ) -> np.ndarray:
    """``(a, b)`` of ``bottom = a + b * inv_distance``: least squares, refitted ``rounds`` times
    on the points within 2.5 robust deviations (MAD) of the last fit."""
    keep = np.ones(len(bottom), dtype=bool)
    coef = np.zeros(2)
    design = np.c_[np.ones(len(bottom)), inv_distance]
    for _ in range(rounds):
        if keep.sum() < 2:
            break
        coef = np.linalg.lstsq(design[keep], bottom[keep], rcond=None)[0]
        residual = bottom - design @ coef
        mad = np.median(np.abs(residual[keep] - np.median(residual[keep]))) * 1.4826
        keep = np.abs(residual) <= 2.5 * max(mad, 1e-6)
    return coef


def discriminate(pairs: pd.DataFrame, frame: tuple[int, int],
                 s: FilterSettings = FilterSettings()) -> pd.DataFrame:
    """Each rule's verdict on every candidate and f(e(t)) (all rules passed).

    Args:
        pairs: candidates with the list's columns (frontal box fractions, distance, model_id).
        frame: the frontal frame's (width, height), pixels.
    Returns:
        one row per candidate (``pairs``' index): booleans ``inside``, ``size``, ``ground``,
        ``area`` (True: the rule accepts) and ``keep``.
    """
    w, h = frame
    box = pairs[FRONTAL].to_numpy(dtype=float) * np.array([w, h, w, h], dtype=float)
    distance = pairs["distance"].to_numpy(dtype=float)
    m = s.margin_px
    inside = (box[:, 0] >= m) & (box[:, 1] >= m) & (box[:, 2] <= w - m) & (box[:, 3] <= h - m)
    height = box[:, 3] - box[:, 1]
    product = height * distance
    reference = np.full(len(pairs), np.median(product[inside]) if inside.any()
                        else np.median(product))
    models = pairs["model_id"].to_numpy()
    for model in np.unique(models):
        sel = (models == model) & inside
        if sel.sum() >= s.min_model_boxes:
            reference[models == model] = np.median(product[sel])
    size = product >= s.size_ratio * reference
    bottom = box[:, 3] / h
    a, b = _ground_fit(1.0 / distance[inside], bottom[inside]) if inside.sum() >= 2 else (0, 0)
    ground = bottom >= a + b / distance - s.ground_tol
    area = (box[:, 2] - box[:, 0]) * height >= s.min_area_px
    out = pd.DataFrame({"inside": inside, "size": size, "ground": ground, "area": area},
                       index=pairs.index)
    out["keep"] = out.all(axis=1)
    return out


def filter_quality(verdicts: pd.DataFrame, bad: pd.Series) -> pd.DataFrame:
    """Precision and recall of the rejections against the truth ``bad`` (occluded or truncated).

    Returns:
        one row per rule and one for the whole filter (``rule``): ``rejected``, ``bad`` (in
        the truth), ``true_rejections``, ``precision`` (of the rejections), ``recall`` (of the
        bad candidates), and ``bad_share_kept`` (the bad share among the candidates it keeps).
    """
    rows = []
    bad = bad.astype(bool).to_numpy()
    for rule in ("inside", "size", "ground", "area", "keep"):
        rejected = ~verdicts[rule].to_numpy()
        hits = int((rejected & bad).sum())
        rows.append({"rule": "filter (all rules)" if rule == "keep" else rule,
                     "rejected": int(rejected.sum()), "bad": int(bad.sum()),
                     "true_rejections": hits,
                     "precision": hits / rejected.sum() if rejected.any() else np.nan,
                     "recall": hits / bad.sum() if bad.any() else np.nan,
                     "bad_share_kept": bad[~rejected].mean() if (~rejected).any() else np.nan})
    return pd.DataFrame(rows)


def size_ratio_sweep(pairs: pd.DataFrame, frame: tuple[int, int], ratios: np.ndarray,
                     s: FilterSettings = FilterSettings()) -> pd.DataFrame:
    """The whole filter's precision and recall as ``size_ratio`` varies (the other rules as
    ``s``).

    Returns:
        one row per ratio: ``size_ratio``, ``precision``, ``recall``, ``kept``.
    """
    import dataclasses

    rows = []
    for ratio in ratios:
        v = discriminate(pairs, frame, dataclasses.replace(s, size_ratio=float(ratio)))
        q = filter_quality(v, pairs["truth_bad"]).iloc[-1]
        rows.append({"size_ratio": float(ratio), "precision": q["precision"],
                     "recall": q["recall"], "kept": int(v["keep"].sum())})
    return pd.DataFrame(rows)
