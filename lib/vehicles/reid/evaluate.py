"""The comparison table (mAP and CMC with 95% bootstrap intervals, per method) and the thesis's
statements that can be checked on the synthetic world.

Every method is scored on the same queries: each kept tracklet, represented by its median frame,
labelled with its majority true identity (tracklets that are mostly false alarms are
distractors), against the tracklets of the other cameras (:func:`.metrics.retrieval_scores`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from dreyeve.study.statements import (
    all_decide,
    count_decides,
    intervals_decide,
    statements_table,
    table_interval,
    trend_decides,
)

from .match import distances
from .metrics import bootstrap_means, retrieval_scores

RANKS: tuple[int, ...] = (1, 5, 10)
MEASURES: tuple[str, ...] = ("map", *[f"rank{k}" for k in RANKS])


def retrieval_table(vectors: dict[str, np.ndarray], identities: np.ndarray,
                    cameras: np.ndarray, draws: int, seed: int) -> pd.DataFrame:
    """One row per method (``vectors``: method -> one vector per tracklet): ``queries``,
    ``map``, ``rank1/5/10``, each with ``_lo``/``_hi`` (95%, queries resampled)."""
    rows = []
    for method, v in vectors.items():
        scores = retrieval_scores(distances(v), identities, cameras, RANKS).rename(
            columns={"ap": "map"})
        stats = bootstrap_means(scores, list(MEASURES), draws, seed)
        row: dict = {"method": method, "queries": len(scores)}
        for m in MEASURES:
            row[m], row[f"{m}_lo"], row[f"{m}_hi"] = stats[m]
        rows.append(row)
    return pd.DataFrame(rows).set_index("method")


def statements(table: pd.DataFrame, errors: dict[str, float], quality: pd.DataFrame,
               median_vs_mean: pd.DataFrame, unsupervised: str, untrained: str,
               histogram: str, matching: pd.DataFrame | None = None) -> pd.DataFrame:
    """The thesis's checkable claims (claim, thesis, ours, holds, decidable, reason);
    ``matching``: the threshold sweep (``theta``, ``group_precision``), ascending theta."""
    rows = []
    u, r, h = (table.loc[m, "map"] for m in (unsupervised, untrained, histogram))
    iu = table_interval(table, unsupervised, "map")
    rows.append(("tracklet labels are good enough to learn a useful embedding: the trained "
                 "network's mAP above the untrained one's", "l.953 (no number)",
                 f"{u:.3f} vs {r:.3f}", bool(u > r),
                 intervals_decide(iu, table_interval(table, untrained, "map"), "mAP")))
    rows.append(("... and above a colour histogram's (not a thesis claim; the issue's bar)",
                 "-", f"{u:.3f} vs {h:.3f}", bool(u > h),
                 intervals_decide(iu, table_interval(table, histogram, "map"), "mAP")))
    switches = int(quality["id_switches"].sum())
    rows.append(("the tracker is not always correct: the labels hold errors", "l.953",
                 f"{errors['wrong_any']:.3%} wrong triplets, {switches} identity switches",
                 bool(errors["wrong_any"] > 0 or switches > 0),
                 count_decides(errors["triplets"], 100, "triplets")))
    mm = median_vs_mean.set_index("representation")
    med, mean = mm.loc["median frame", "map"], mm.loc["tracklet mean", "map"]
    rows.append(("frames of a tracklet are redundant: its median frame represents it about as "
                 "well as all its frames (mAP within the mean embedding's 95% interval)",
                 "l.979", f"{med:.3f} vs {mean:.3f}",
                 bool(mm.loc["tracklet mean", "map_lo"] <= med <= mm.loc["tracklet mean",
                                                                          "map_hi"]),
                 all_decide([count_decides(float(table.loc[unsupervised, "queries"]), 30,
                                           "queries")])))
    if matching is not None:
        sweep = matching.sort_values("theta")
        precision = sweep["group_precision"].to_numpy(float)
        finite = precision[np.isfinite(precision)]
        falls = bool(len(finite) >= 2 and finite[0] > finite[-1] and
                     np.all(np.diff(finite) <= 1e-12))
        rows.append(("validating matches only below theta keeps the right ones: the share of "
                     "right groups falls as theta grows", "l.983",
                     " / ".join(f"{p:.2f}" for p in precision), falls,
                     trend_decides(-precision, "thresholds")))
    return statements_table(rows)


def verdict(table: pd.DataFrame, unsupervised: str, others: list[str]) -> str:
    """One sentence per other method: whether the unsupervised network's mAP is ahead of it,
    behind it, or not told apart (95% intervals overlapping), with the numbers."""
    u = table.loc[unsupervised]
    parts = []
    for other in others:
        o = table.loc[other]
        if u["map_lo"] > o["map_hi"]:
            word = "ahead of"
        elif u["map_hi"] < o["map_lo"]:
            word = "behind"
        else:
            word = "not told apart from (95% intervals overlap)"
        parts.append(f"- the unsupervised network (mAP {u['map']:.3f}, [{u['map_lo']:.3f}, "
                     f"{u['map_hi']:.3f}]) is **{word}** the {other} ({o['map']:.3f}, "
                     f"[{o['map_lo']:.3f}, {o['map_hi']:.3f}])")
    return "\n".join(parts)
