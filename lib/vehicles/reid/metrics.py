"""Tracking quality against the truth and retrieval quality, from their definitions
(``motmetrics`` is not in the lock; the definitions are the CLEAR MOT ones of Bernardin and
Stiefelhagen 2008 and the identity measures of Ristani et al. 2016).

* **CLEAR MOT**, per frame: a truth object matched in the previous frame keeps its hypothesis
  while their IoU stays at least ``iou_min``; the rest are assigned by the Hungarian method on
  IoU (pairs below ``iou_min`` refused). Unmatched truth objects are misses (FN), unmatched
  hypotheses false positives (FP); a truth object matched to a hypothesis other than the one it
  was last matched to is an identity switch. MOTA = 1 - (FN + FP + IDSW) / (truth boxes).
* **IDF1**: one global one-to-one assignment of truth trajectories to hypothesis trajectories
  maximising the frames where the pair overlaps by at least ``iou_min`` (IDTP);
  IDF1 = 2 IDTP / (truth boxes + hypothesis boxes).
* **Retrieval**: each query's gallery ranked by distance; gallery entries from the query's own
  camera are left out (the standard re-id protocol); AP is the mean of the precisions at the
  ranks of the true matches; CMC at rank k is the share of queries with a true match in their
  first k; queries without any true match in their gallery are not scored.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from .track import corners, iou_matrix


def mot_metrics(gt: pd.DataFrame, hyp: pd.DataFrame, iou_min: float = 0.5) -> dict[str, float]:
    """MOTA, IDF1, identity switches, FN, FP of ``hyp`` against ``gt`` (MOT tables of one
    sequence: ``frame, id, left, top, width, height``)."""
    last: dict[int, int] = {}  # truth id -> hypothesis id it was last matched to
    fn = fp = switches = 0
    pairs: dict[tuple[int, int], int] = {}
    frames = sorted(set(gt["frame"]).union(hyp["frame"]))
    g_by = dict(iter(gt.groupby("frame")))
    h_by = dict(iter(hyp.groupby("frame")))
    previous: dict[int, int] = {}
    for frame in frames:
        g = g_by.get(frame, gt.iloc[:0])
        h = h_by.get(frame, hyp.iloc[:0])
        g_ids, h_ids = g["id"].to_numpy(), h["id"].to_numpy()
        iou = iou_matrix(corners(g), corners(h))
        matched: dict[int, int] = {}
        # keep last frame's matches that still overlap
        for gi, g_id in enumerate(g_ids):
            if int(g_id) in previous:
                hits = np.nonzero(h_ids == previous[int(g_id)])[0]
                if len(hits) and iou[gi, hits[0]] >= iou_min:
                    matched[gi] = int(hits[0])
        free_g = [i for i in range(len(g_ids)) if i not in matched]
        free_h = [j for j in range(len(h_ids)) if j not in matched.values()]
        if free_g and free_h:
            sub = iou[np.ix_(free_g, free_h)]
            rows, cols = linear_sum_assignment(-sub)
            for r, c in zip(rows, cols, strict=True):
                if sub[r, c] >= iou_min:
                    matched[free_g[r]] = free_h[c]
        current: dict[int, int] = {}
        for gi, hj in matched.items():
            g_id, h_id = int(g_ids[gi]), int(h_ids[hj])
            if g_id in last and last[g_id] != h_id:
                switches += 1
            last[g_id] = h_id
            current[g_id] = h_id
        previous = current
        fn += len(g_ids) - len(matched)
        fp += len(h_ids) - len(matched)
        # IDF1's overlaps: every (truth, hypothesis) pair above the threshold in this frame
        for gi, hj in zip(*np.nonzero(iou >= iou_min), strict=True):
            key = (int(g_ids[gi]), int(h_ids[hj]))
            pairs[key] = pairs.get(key, 0) + 1
    n_gt, n_hyp = len(gt), len(hyp)
    g_list = sorted(set(gt["id"]))
    h_list = sorted(set(hyp["id"]))
    idtp = 0
    if g_list and h_list and pairs:
        overlap = np.zeros((len(g_list), len(h_list)))
        gi = {g: k for k, g in enumerate(g_list)}
        hi = {h: k for k, h in enumerate(h_list)}
        for (g, h), count in pairs.items():
            overlap[gi[g], hi[h]] = count
        rows, cols = linear_sum_assignment(-overlap)
        idtp = int(overlap[rows, cols].sum())
    mota = 1.0 - (fn + fp + switches) / n_gt if n_gt else float("nan")
    idf1 = 2 * idtp / (n_gt + n_hyp) if n_gt + n_hyp else float("nan")
    return {"truth_boxes": n_gt, "hypothesis_boxes": n_hyp, "fn": fn, "fp": fp,
            "id_switches": switches, "mota": mota, "idtp": idtp, "idf1": idf1}


def retrieval_scores(dist: np.ndarray, ids: np.ndarray, cameras: np.ndarray,
                     ranks: tuple[int, ...] = (1, 5, 10)) -> pd.DataFrame:
    """Per query (every row of the square ``dist``): ``ap`` and ``rank<k>`` hits (module
    docstring); ``ids`` <= 0 are distractors (never a true match, never a query).

    Returns:
        One row per scored query: ``query`` (its index), ``ap``, ``rank1``, ...
    """
    dist = np.asarray(dist, float)
    ids = np.asarray(ids)
    cameras = np.asarray(cameras)
    rows = []
    for q in range(len(ids)):
        if ids[q] <= 0:
            continue
        gallery = np.nonzero(cameras != cameras[q])[0]
        match = ids[gallery] == ids[q]
        if not match.any():
            continue
        order = np.argsort(dist[q, gallery], kind="stable")
        hits = match[order]
        positions = np.nonzero(hits)[0] + 1  # 1-based ranks of the true matches
        ap = float(np.mean(np.arange(1, len(positions) + 1) / positions))
        first = int(positions[0])
        rows.append({"query": q, "ap": ap, **{f"rank{k}": float(first <= k) for k in ranks}})
    return pd.DataFrame(rows, columns=["query", "ap", *[f"rank{k}" for k in ranks]])


def bootstrap_means(scores: pd.DataFrame, columns: list[str], draws: int, seed: int
                    ) -> dict[str, tuple[float, float, float]]:
    """Mean and 95% percentile bootstrap interval (queries resampled) of each column."""
    rng = np.random.default_rng([seed, 223])
    out = {}
    n = len(scores)
    for c in columns:
        v = scores[c].to_numpy(float)
        if n == 0:
            out[c] = (float("nan"),) * 3
            continue
        means = v[rng.integers(0, n, size=(draws, n))].mean(axis=1)
        out[c] = (float(v.mean()), float(np.percentile(means, 2.5)),
                  float(np.percentile(means, 97.5)))
    return out
