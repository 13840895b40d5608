"""Matching (Fig. 4.6, Eq. 4.5): one vector per tracklet, the thesis's threshold rule across
locations, the colour-histogram baseline and a challenge-like score.

* Each tracklet is represented by the detection of its median frame (the middle one of its
  frames in order; Fig. 4.6).
* The rule (l.979-987), as the thesis states it: tracklets grouped by location; visiting them in
  order, a tracklet not yet assigned seeds a group and is assigned; at every other location the
  nearest tracklet not yet assigned (Euclidean, Eq. 4.5) joins the group when its distance is
  below theta, and is assigned. A group's score is the mean distance among its members,
  confidence = 1 - score / (the largest score), so the best group has the highest confidence.
  (The released code instead takes the nearest of all tracklets, assigned ones included, and
  drops the match when that one is assigned.) The challenge keeps groups with a member at every
  location.
* Challenge-like score (a reconstruction, see the reference): TDR, the share of fleet
  identities for which a kept group holds a tracklet of that identity at every location and
  nothing else.
"""

from __future__ import annotations

import numpy as np
import pandas as pd


def median_rows(tracklets: pd.DataFrame) -> np.ndarray:
    """Row positions (into ``tracklets``) of each tracklet's median-frame detection, in the
    order of the tracklet ids."""
    out = []
    frame = tracklets.reset_index(drop=True)
    for _, g in frame.groupby("tracklet", sort=True):
        g = g.sort_values("frame", kind="stable")
        out.append(int(g.index[(len(g) - 1) // 2]))
    return np.array(out, dtype=np.int64)


def tracklet_means(vectors: np.ndarray, tracklet_ids: np.ndarray) -> np.ndarray:
    """Each tracklet's mean vector, renormalised to unit length, in the order of the tracklet
    ids (as :func:`median_rows`)."""
    ids, inverse = np.unique(np.asarray(tracklet_ids), return_inverse=True)
    sums = np.zeros((len(ids), vectors.shape[1]))
    np.add.at(sums, inverse, vectors)
    return sums / np.maximum(np.linalg.norm(sums, axis=1, keepdims=True), 1e-12)


def colour_histograms(crops: np.ndarray, bins: int = 8) -> np.ndarray:
    """A joint RGB histogram of each crop's central half (the vehicle, less of the road),
    L1-normalised and square-rooted (Euclidean distance is then the Hellinger distance)."""
    n, s = crops.shape[:2]
    lo, hi = s // 4, s - s // 4
    centre = crops[:, lo:hi, lo:hi].reshape(n, -1, 3).astype(np.int64) * bins // 256
    codes = (centre[..., 0] * bins + centre[..., 1]) * bins + centre[..., 2]
    hist = np.stack([np.bincount(c, minlength=bins ** 3) for c in codes]).astype(np.float32)
    return np.sqrt(hist / np.maximum(hist.sum(1, keepdims=True), 1))


def distances(vectors: np.ndarray) -> np.ndarray:
    """Euclidean distances between every pair of rows (Eq. 4.5)."""
    v = np.asarray(vectors, np.float64)
    sq = (v ** 2).sum(1)
    return np.sqrt(np.clip(sq[:, None] + sq[None, :] - 2 * v @ v.T, 0, None))


def threshold_groups(dist: np.ndarray, locations: np.ndarray, theta: float) -> pd.DataFrame:
    """The thesis's rule (module docstring) on tracklets of ``locations``.

    Returns:
        One row per group: ``members`` (tracklet positions, tuple), ``locations`` (how many),
        ``score`` (mean distance among members, NaN for a single member), ``confidence``,
        sorted by confidence (highest first).
    """
    locations = np.asarray(locations)
    assigned = np.zeros(len(locations), dtype=bool)
    groups = []
    for i in range(len(locations)):
        if assigned[i]:
            continue
        assigned[i] = True
        members = [i]
        for loc in np.unique(locations):
            if loc == locations[i]:
                continue
            free = np.nonzero((locations == loc) & ~assigned)[0]
            if len(free) == 0:
                continue
            j = int(free[np.argmin(dist[i, free])])
            if dist[i, j] < theta:
                members.append(j)
                assigned[j] = True
        sub = dist[np.ix_(members, members)]
        score = float(sub[np.triu_indices(len(members), 1)].mean()) if len(members) > 1 \
            else float("nan")
        groups.append({"members": tuple(members), "locations": len(members), "score": score})
    table = pd.DataFrame(groups, columns=["members", "locations", "score"])
    top = table["score"].max()
    table["confidence"] = 1.0 - table["score"] / top if np.isfinite(top) and top > 0 else 1.0
    return table.sort_values("confidence", ascending=False, kind="stable",
                             na_position="last").reset_index(drop=True)


def challenge_score(groups: pd.DataFrame, identities: np.ndarray, fleet: set[int],
                    n_locations: int, top_k: int | None = None) -> dict[str, float]:
    """TDR of the complete groups (a member at every location), the top ``top_k`` by
    confidence, and the share of those groups that are right (module docstring)."""
    full = groups[groups["locations"] == n_locations]
    if top_k is not None:
        full = full.head(top_k)
    found = set()
    right = 0
    for members in full["members"]:
        ids = {int(identities[m]) for m in members}
        if len(ids) == 1 and next(iter(ids)) in fleet:
            found.add(next(iter(ids)))
            right += 1
    return {"groups": int(len(full)), "right_groups": right,
            "group_precision": right / len(full) if len(full) else float("nan"),
            "tdr": len(found) / len(fleet) if fleet else float("nan")}
