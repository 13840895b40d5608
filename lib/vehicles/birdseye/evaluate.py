"""Table 4.2, Fig. 4.11's distance bins, the split by family and orientation, and the thesis's
statements checked on our numbers.

Every score is a mean over test pairs of a :mod:`.metrics` function on pixel boxes of the
1920x1080 bird's-eye frame (:data:`vehicles.birdseye.THESIS_FRAME`; our frames are smaller and
16:9 too, so fractions scale to it). Intervals: 95% percentile bootstrap over the test pairs
(``draws`` resamples, seeded); differences between two models are bootstrapped paired (the same
resample for both).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from dreyeve.study import statements as decide

from . import THESIS_FRAME
from .metrics import METRICS, fractions_to_pixels, ordered

#: Table 4.2 (l.1092-1098), the thesis's values: model -> metric -> value.
TABLE_4_2_THESIS: dict[str, dict[str, float]] = {
    "homo": {"iou": 0.13, "cd_px": 191.8, "he": 0.28, "we": 0.34, "are": 0.38},
    "grid": {"iou": 0.18, "cd_px": 154.3, "he": 0.74, "we": 0.70, "are": 1.30},
    "mlp": {"iou": 0.32, "cd_px": 96.5, "he": 0.25, "we": 0.25, "are": 0.29},
    "sdpn": {"iou": 0.37, "cd_px": 78.0, "he": 0.21, "we": 0.24, "are": 0.29},
}
#: The models' names in sentences.
NAMES: dict[str, str] = {"homo": "homography", "grid": "grid", "mlp": "MLP", "sdpn": "SDPN"}
#: Fig. 4.11's bins of distance, metres.
DISTANCE_BINS: tuple[float, ...] = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0)


def scores(pred: np.ndarray, true: np.ndarray) -> tuple[pd.DataFrame, int]:
    """Every metric per pair.

    Args:
        pred, true: ``(N, 4)`` bird's-eye boxes, fractions.
    Returns:
        one row per pair, a column per metric (:data:`vehicles.birdseye.metrics.METRICS`), and
        how many predictions had to be ordered.
    """
    p, swapped = ordered(fractions_to_pixels(pred, THESIS_FRAME))
    t = fractions_to_pixels(true, THESIS_FRAME)
    return pd.DataFrame({name: fn(p, t) for name, (fn, _) in METRICS.items()}), swapped


def bootstrap_means(values: np.ndarray, draws: int, seed: int) -> np.ndarray:
    """Means of ``draws`` resamples (with replacement) of the rows of ``values`` ``(N, K)``.

    Returns:
        ``(draws, K)``.
    """
    values = np.asarray(values, dtype=float)
    idx = np.random.default_rng([seed, 97]).integers(0, len(values), (draws, len(values)))
    return values[idx].mean(axis=1)


def table_4_2(per_pair: dict[str, pd.DataFrame], swapped: dict[str, int], *,
              draws: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Table 4.2: per model the mean of each metric with ``<metric>_lo`` / ``<metric>_hi`` (95%
    bootstrap) and the thesis's value as ``<metric>_thesis``; ``pairs`` scored and ``ordered``
    (predictions whose corners had to be swapped)."""
    rows = []
    for model, table in per_pair.items():
        boot = bootstrap_means(table.to_numpy(), draws, seed)
        row: dict = {"model": model, "pairs": len(table), "ordered": swapped.get(model, 0)}
        for k, name in enumerate(table.columns):
            row[name] = float(table[name].mean())
            row[f"{name}_lo"], row[f"{name}_hi"] = np.percentile(boot[:, k], [2.5, 97.5])
            row[f"{name}_thesis"] = TABLE_4_2_THESIS.get(model, {}).get(name, np.nan)
        rows.append(row)
    return pd.DataFrame(rows).set_index("model")


def by_distance(per_pair: dict[str, pd.DataFrame], distance: np.ndarray, *,
                bins: tuple[float, ...] = DISTANCE_BINS, draws: int = 1000,
                seed: int = 0, metric: str = "iou") -> pd.DataFrame:
    """Fig. 4.11: ``metric`` per model and distance bin, with 95% bootstrap intervals.

    Returns:
        one row per (model, bin): ``model``, ``bin_lo``, ``bin_hi`` (m), ``pairs``, ``iou``,
        ``iou_lo``, ``iou_hi`` (named after ``metric``).
    """
    edges = np.asarray(bins)
    which = np.digitize(distance, edges[1:-1])
    rows = []
    for model, table in per_pair.items():
        for b in range(len(edges) - 1):
            sel = which == b
            v = table.loc[sel, metric].to_numpy()
            row = {"model": model, "bin_lo": edges[b], "bin_hi": edges[b + 1],
                   "pairs": int(sel.sum()), metric: v.mean() if len(v) else np.nan}
            if len(v):
                boot = bootstrap_means(v[:, None], draws, seed)[:, 0]
                row[f"{metric}_lo"], row[f"{metric}_hi"] = np.percentile(boot, [2.5, 97.5])
            else:
                row[f"{metric}_lo"] = row[f"{metric}_hi"] = np.nan
            rows.append(row)
    return pd.DataFrame(rows)


def by_group(per_pair: dict[str, pd.DataFrame], groups: pd.Series) -> pd.DataFrame:
    """Every metric's mean per model and value of ``groups`` (family, orientation, ...).

    Returns:
        one row per (model, group): ``model``, the group's name, ``pairs``, the metrics.
    """
    rows = []
    name = groups.name or "group"
    for model, table in per_pair.items():
        for value, sel in table.groupby(groups.to_numpy()).groups.items():
            sub = table.loc[sel]
            rows.append({"model": model, name: value, "pairs": len(sub),
                         **sub.mean().to_dict()})
    return pd.DataFrame(rows)


def paired_difference(a: pd.Series, b: pd.Series, draws: int, seed: int
                      ) -> tuple[float, float, float]:
    """Mean of ``a - b`` over the same pairs and its 95% bootstrap interval."""
    d = (a.to_numpy() - b.to_numpy())[:, None]
    boot = bootstrap_means(d, draws, seed)[:, 0]
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(d.mean()), float(lo), float(hi)


def _gap_slope(curve: pd.DataFrame, a: str, b: str) -> tuple[float, pd.Series]:
    """Least-squares slope (per metre) of ``iou(a) - iou(b)`` over the bins' centres."""
    pa = curve[curve["model"] == a].set_index("bin_lo")
    pb = curve[curve["model"] == b].set_index("bin_lo")
    gap = (pa["iou"] - pb["iou"]).dropna()
    centres = gap.index.to_numpy() + (pa["bin_hi"] - pa.index).loc[gap.index].to_numpy() / 2
    slope = float(np.polyfit(centres, gap.to_numpy(), 1)[0]) if len(gap) >= 2 else np.nan
    return slope, gap


def statements(per_pair: dict[str, pd.DataFrame], table: pd.DataFrame, curve: pd.DataFrame,
               *, draws: int = 1000, seed: int = 0) -> pd.DataFrame:
    """The thesis's claims of Sec. 4.2.4 on our numbers (``claim, thesis, ours, holds,
    decidable, reason``, :mod:`dreyeve.study.statements`).

    A "beats" claim holds when the paired bootstrap interval of the IoU difference lies above
    zero, and is decided when that interval excludes zero; "the largest errors" is decided when
    the largest model's 95% interval is disjoint from the runner-up's; "degrades" holds when
    each model's farthest bin scores a lower IoU than its nearest, decided when the two bins'
    intervals are disjoint for every model; "the gap widens" holds when SDPN leads the MLP in
    the farthest bin and the SDPN - MLP IoU gap grows with distance (positive least-squares
    slope over the bins), decided by the trend rule over the bins."""
    th = TABLE_4_2_THESIS
    rows = []

    def beats(a: str, b: str) -> None:
        d, lo, hi = paired_difference(per_pair[a]["iou"], per_pair[b]["iou"], draws, seed)
        rows.append({"claim": f"{NAMES[a]} beats {NAMES[b]} on IoU (l.1140, Table 4.2)",
                     "thesis": f"IoU {th[a]['iou']:.2f} vs {th[b]['iou']:.2f}",
                     "ours": f"IoU {table.loc[a, 'iou']:.3f} vs {table.loc[b, 'iou']:.3f}; "
                             f"difference {d:+.3f} [{lo:+.3f}, {hi:+.3f}]",
                     "holds": bool(lo > 0),
                     "decision": (True, "") if (lo > 0 or hi < 0) else
                     (False, f"the paired 95% interval [{lo:+.3f}, {hi:+.3f}] of the IoU "
                             "difference contains 0")})

    beats("sdpn", "mlp")
    beats("mlp", "grid")
    beats("mlp", "homo")
    sizes = table[["he", "we"]]
    worst = sizes.idxmax()
    rows.append({"claim": "grid has the largest height and width errors (l.1140)",
                 "thesis": "hE 0.74, wE 0.70 (others at most 0.28, 0.34)",
                 "ours": f"largest hE: {worst['he']} ({sizes['he'].max():.3f}), "
                         f"largest wE: {worst['we']} ({sizes['we'].max():.3f})",
                 "holds": bool(worst["he"] == "grid" and worst["we"] == "grid"),
                 "decision": decide.all_decide(_largest_decides(table, m) for m in ("he", "we"))})
    near, far = curve["bin_lo"].min(), curve["bin_lo"].max()
    ends = curve[curve["bin_lo"].isin([near, far])].pivot(index="model", columns="bin_lo",
                                                           values="iou")
    degrade = ends[near] > ends[far]
    rows.append({"claim": "every model's IoU degrades with distance (l.1151, Fig. 4.11)",
                 "thesis": "all models degrade (values only in the figure)",
                 "ours": "; ".join(f"{m} {ends.loc[m, near]:.3f} -> {ends.loc[m, far]:.3f}"
                                   for m in ends.index),
                 "holds": bool(degrade.all()),
                 "decision": decide.all_decide(
                     decide.intervals_decide(_bin_interval(curve, m, near),
                                             _bin_interval(curve, m, far), m)
                     for m in ends.index)})
    slope, gap = _gap_slope(curve, "sdpn", "mlp")
    rows.append({"claim": "the SDPN - MLP gap widens with distance (l.1151, Fig. 4.11)",
                 "thesis": "wider at larger distance (values only in the figure)",
                 "ours": "gap per bin " + ", ".join(f"{g:+.3f}" for g in gap)
                         + f"; slope {slope:+.4f} per m",
                 "holds": bool(np.isfinite(slope) and slope > 0 and len(gap) > 0
                               and gap.iloc[-1] > 0),
                 "decision": decide.trend_decides(gap.to_numpy(), "distance bins")})
    return decide.statements_table(
        [(r["claim"], r["thesis"], r["ours"], r["holds"], r["decision"]) for r in rows])


def _largest_decides(table: pd.DataFrame, metric: str) -> decide.Decision:
    """Whether the model with the largest ``metric`` is larger beyond the noise: its 95%
    interval disjoint from the runner-up's."""
    first, second = table[metric].sort_values(ascending=False).index[:2]
    return decide.intervals_decide(decide.table_interval(table, first, metric),
                                   decide.table_interval(table, second, metric),
                                   f"{metric}: {first} vs {second}")


def _bin_interval(curve: pd.DataFrame, model: str, bin_lo: float) -> tuple[float, float]:
    """The 95% interval of ``model``'s IoU in the distance bin starting at ``bin_lo``."""
    row = curve[(curve["model"] == model) & (curve["bin_lo"] == bin_lo)].iloc[0]
    return float(row["iou_lo"]), float(row["iou_hi"])
