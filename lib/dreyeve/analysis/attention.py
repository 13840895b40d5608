"""Where drivers look: the attention analyses of thesis Sec. 3.1.3 (Figs. 3.6, 3.7, 3.9).

Pure functions on arrays and one pass over a release (:func:`collect`) that reads what the
analyses need through :mod:`dreyeve.data`, so everything runs on the real release or on the
synthetic world alike. The vanishing point is in :mod:`.vanishing_point`, the car's trajectory
(Table 3.5) in :mod:`.trajectory`, the segmentation sources in :mod:`.segmentation`.

Conventions:

* Images and maps are (H, W) arrays at the *analysis size* (height, width) in pixels; points are
  ``(x, y)`` in pixels of that size, x to the right, y down, pixel centres at integer positions.
* A fixation map seen as a distribution: ``p = map / map.sum()``; its moment-matched 2-D
  Gaussian has mean ``mu = sum p (x, y)`` (px) and covariance ``Sigma = sum p (q - mu)(q - mu)^T``
  (px^2), so ``det(Sigma)`` is in px^4.
* Speed ranges are left-closed ``[lo, hi)`` km/h (:data:`SPEED_EDGES_KMH`).
* Semantic classes are the 19 Cityscapes train ids (:data:`dreyeve.data.CITYSCAPES_CLASSES`);
  any other value (e.g. 255, "ignore") is left out of every histogram.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np
import pandas as pd
from scipy import stats as sps

from .. import data, thesis
from ..data import CITYSCAPES_CLASSES, LANDSCAPES
from ..study import cache, statements
from ..study.pickle_codec import PICKLE_CODEC
from ..study.progress import progress_bar
from ..viz import normalise_max
from .segmentation import SegmentationSource
from .trajectory import run_trajectories

# ------------------------------------------------------------------------------------------
# constants and thesis references

#: Speed-range edges (km/h) of the Fig. 3.7 analysis: [0, 10), [10, 30), [30, 50), [50, 70),
#: [70, inf). Five ranges, as the five panels (a)-(e) of thesis Fig. 3.7.
SPEED_EDGES_KMH: tuple[float, ...] = (0.0, 10.0, 30.0, 50.0, 70.0, math.inf)

#: The nine thresholds of thesis Fig. 3.9 (dreyeve-dataset-and-protocol.md, section 6).
THRESHOLDS: tuple[float, ...] = (0.00, 0.12, 0.25, 0.37, 0.50, 0.62, 0.75, 0.87, 1.00)

#: Tolerance of the thresholding: mask = map >= level - THRESHOLD_TOL, so the 1.00 level keeps
#: the pixels at the map's maximum (after normalisation to max 1) and is never empty.
THRESHOLD_TOL = 1e-6

#: Kendall-tau cut of the trend test (see :func:`classify_trends`).
TREND_TAU_CUT = 0.5


# ------------------------------------------------------------------------------------------
# maps as distributions


def normalise_sum(fmap: np.ndarray) -> np.ndarray:
    """(H, W) map scaled to sum 1 (float64); an all-zero map gives zeros."""
    m = np.asarray(fmap, dtype=np.float64)
    total = float(m.sum())
    return m / total if total > 0 else np.zeros_like(m)


def map_moments(fmap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of a non-negative (H, W) map seen as a distribution over pixels.

    Returns:
        mu (2,) ``(x, y)`` in px, Sigma (2, 2) in px^2 (order x, y). NaNs for an all-zero map.
    """
    p = normalise_sum(fmap)
    if not p.any():
        return np.full(2, np.nan), np.full((2, 2), np.nan)
    h, w = p.shape
    px = p.sum(axis=0)  # (W,) marginal over x
    py = p.sum(axis=1)  # (H,) marginal over y
    xs = np.arange(w, dtype=np.float64)
    ys = np.arange(h, dtype=np.float64)
    mx, my = px @ xs, py @ ys
    vxx = px @ (xs - mx) ** 2
    vyy = py @ (ys - my) ** 2
    vxy = (ys - my) @ p @ (xs - mx)
    return np.array([mx, my]), np.array([[vxx, vxy], [vxy, vyy]])


def det_sigma(fmap: np.ndarray) -> float:
    """det of the covariance of the moment-matched Gaussian of an (H, W) map, px^4."""
    _, cov = map_moments(fmap)
    return float(np.linalg.det(cov)) if np.isfinite(cov).all() else math.nan


def gaussian_image(size: tuple[int, int], mu: Sequence[float], cov: np.ndarray) -> np.ndarray:
    """An (H, W) anisotropic Gaussian N(mu, cov) sampled at pixel centres (max 1).

    mu ``(x, y)`` px, cov (2, 2) px^2 (order x, y). Used to draw the fitted Gaussians.
    """
    h, w = size
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    d = np.stack([xx - mu[0], yy - mu[1]], axis=-1)
    inv = np.linalg.inv(np.asarray(cov, dtype=np.float64))
    q = np.einsum("...i,ij,...j->...", d, inv, d)
    return np.exp(-0.5 * q)


def peak_xy(fmap: np.ndarray, blur_px: float = 2.0) -> tuple[float, float]:
    """``(x, y)`` px of the maximum of an (H, W) map after a Gaussian blur of ``blur_px``."""
    m = np.asarray(fmap, dtype=np.float64)
    if blur_px > 0:
        m = cv2.GaussianBlur(m, (0, 0), blur_px)
    y, x = np.unravel_index(int(np.argmax(m)), m.shape)
    return float(x), float(y)


# ------------------------------------------------------------------------------------------
# speed, trajectory, conditions


def speed_bin_names(edges: Sequence[float] = SPEED_EDGES_KMH) -> list[str]:
    """Names ``"lo-hi"`` km/h (``"lo+"`` for the open last range) of the ranges ``edges``."""
    names = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        names.append(f"{lo:g}+" if math.isinf(hi) else f"{lo:g}-{hi:g}")
    return names


def speed_bins(speed_kmh: np.ndarray, edges: Sequence[float] = SPEED_EDGES_KMH) -> np.ndarray:
    """(N,) int index of the left-closed range ``[edges[i], edges[i+1])`` of each speed (km/h).

    -1 for NaN or speeds outside ``[edges[0], edges[-1])``.
    """
    s = np.asarray(speed_kmh, dtype=np.float64)
    idx = np.searchsorted(np.asarray(edges, dtype=np.float64), s, side="right") - 1
    bad = ~np.isfinite(s) | (idx < 0) | (idx >= len(edges) - 1)
    return np.where(bad, -1, idx).astype(np.int64)


# ------------------------------------------------------------------------------------------
# semantic classes inside the thresholded map


def class_histograms(labels: np.ndarray, fmap: np.ndarray,
                     thresholds: Sequence[float] = THRESHOLDS,
                     n_classes: int = len(CITYSCAPES_CLASSES), tol: float = THRESHOLD_TOL) -> np.ndarray:
    """Pixel counts of each class inside the thresholded map, one row per threshold.

    labels: (H, W) integer class ids (values outside 0..n_classes-1 ignored); fmap: (H, W)
    non-negative map, normalised here to max 1; mask_t = map >= t - tol. An all-zero map gives
    zeros. Returns: (T, n_classes) int64 counts.
    """
    lab = np.asarray(labels).ravel().astype(np.int64)
    m = normalise_max(fmap).ravel()
    if lab.shape != m.shape:
        raise ValueError(f"labels {np.shape(labels)} and map {np.shape(fmap)} differ in shape")
    out = np.zeros((len(thresholds), n_classes), dtype=np.int64)
    if not m.any():
        return out
    valid = (lab >= 0) & (lab < n_classes)
    for i, t in enumerate(thresholds):
        sel = valid & (m >= t - tol)
        out[i] = np.bincount(lab[sel], minlength=n_classes)
    return out


def class_shares(counts: np.ndarray) -> np.ndarray:
    """(T, C) counts -> (T, C) shares, each row summing to 1 (NaN rows where a row is empty)."""
    c = np.asarray(counts, dtype=np.float64)
    total = c.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, c / total, np.nan)


def classify_trends(shares: np.ndarray, thresholds: Sequence[float] = THRESHOLDS,
                    names: Sequence[str] = CITYSCAPES_CLASSES, *,
                    tau_cut: float = TREND_TAU_CUT) -> pd.DataFrame:
    """Trend of each class's share across the thresholds.

    Test: Kendall's tau between threshold and share (with its two-sided ``p_value``, 1 for a
    constant share); ``rising`` (true focus) where
    tau >= ``tau_cut``, ``falling`` (circumstantial) where tau <= -``tau_cut``, else ``flat``;
    ``absent`` where the class never falls inside a mask. Also reports the least-squares slope
    (share per unit threshold) and the share at the lowest and highest threshold.

    shares: (T, C) as :func:`class_shares`. Returns DataFrame indexed by class name.
    """
    s = np.asarray(shares, dtype=np.float64)
    t = np.asarray(thresholds, dtype=np.float64)
    rows = []
    for j, name in enumerate(names):
        y = s[:, j]
        ok = np.isfinite(y)
        if ok.sum() < 2 or not np.any(y[ok] > 0):
            rows.append((name, math.nan, math.nan, math.nan, y[0], y[-1], "absent"))
            continue
        slope = float(np.polyfit(t[ok], y[ok], 1)[0])
        test = sps.kendalltau(t[ok], y[ok])
        tau, p = float(test.statistic), float(test.pvalue)
        tau, p = (0.0, 1.0) if not math.isfinite(tau) else (tau, p)
        trend = "rising" if tau >= tau_cut else "falling" if tau <= -tau_cut else "flat"
        rows.append((name, tau, p, slope, y[0], y[-1], trend))
    return pd.DataFrame(rows, columns=["class", "kendall_tau", "p_value", "slope",
                                       "share_at_min", "share_at_max", "trend"]
                        ).set_index("class")


# ------------------------------------------------------------------------------------------
# one pass over the release


@dataclass
class AttentionData:
    """What :func:`collect` gathers (maps at the analysis size (H, W), float64).

    frames: one row per analysed frame: ``run, frame, speed_kmh, trajectory, speed_bin`` (index
      into ``speed_names``, -1 outside), design columns, ``det_sigma`` (px^4), ``mu_x, mu_y``
      (px), ``var_x, var_y`` (px^2) of the frame's own map.
    run_maps: run -> mean of the sum-normalised maps of its analysed frames.
    run_frames: run -> the run's mean roof frame (H, W, 3) uint8.
    bin_maps: (B, H, W) mean sum-normalised map per speed range (zeros where empty).
    class_counts: (T, C) class pixel counts inside the thresholded maps, or None.
    """

    size: tuple[int, int]
    frames: pd.DataFrame
    run_maps: dict[int, np.ndarray]
    run_frames: dict[int, np.ndarray]
    bin_maps: np.ndarray
    speed_names: list[str]
    class_counts: np.ndarray | None = None
    thresholds: tuple[float, ...] = THRESHOLDS
    notes: list[str] = field(default_factory=list)


def _run_maps(run: data.Run, frames: np.ndarray, size: tuple[int, int], map_source: str,
              step: int, gaze_params=None):
    if frames.size == 0:
        return
    if map_source == "release":
        wanted = set(int(f) for f in frames)
        for i, m in run.saliency_frames(0, int(frames.max()) + 1, step, size):
            if i in wanted:
                yield i, m.astype(np.float64)
    elif map_source == "pipeline":
        from ..fixmaps import pipeline  # torch, only when the pipeline's maps are asked for

        params = gaze_params if gaze_params is not None else pipeline.GazeParams()
        yield from zip(frames.tolist(), pipeline.fixation_maps(run, frames, size, params),
                       strict=True)
    else:
        raise ValueError(f"unknown map source {map_source!r} (release or pipeline)")


def collect(dataset: data.Dataset, *, size: tuple[int, int], frame_step: int,
            map_source: str = "release", runs: Iterable[int] | None = None,
            segmentation: SegmentationSource | None = None,
            speed_edges: Sequence[float] = SPEED_EDGES_KMH,
            thresholds: Sequence[float] = THRESHOLDS, progress: bool = False,
            gaze_params=None) -> AttentionData:
    """Read every ``frame_step``-th frame's fixation map (and labels) of ``runs`` once.

    Frames listed in ``missing_gt.txt`` and all-zero maps are left out. ``size``: analysis
    (height, width) px; ``map_source``: ``"release"`` (``video_saliency.avi``) or
    ``"pipeline"`` (:func:`dreyeve.fixmaps.pipeline.fixation_maps` with ``gaze_params``, a
    :class:`dreyeve.fixmaps.pipeline.GazeParams`; default: the pipeline's defaults).

    Cached under ``data/cache/attention/``, keyed by the dataset's identity (its files' names,
    sizes and times), every argument (the segmentation by its source's ``version``, which
    covers its files; the gaze parameters field by field) and this module's code, which covers
    the pipeline's when the maps are the pipeline's.
    """
    size = (int(size[0]), int(size[1]))
    runs = [int(n) for n in (dataset.runs if runs is None else runs)]
    key = cache.make_key(
        code=(sys.modules[__name__],), dataset=dataset.identity()["sha256"], size=list(size),
        frame_step=int(frame_step), map_source=map_source, runs=runs,
        segmentation=None if segmentation is None else segmentation.probability_source.version,
        speed_edges=[float(e) for e in speed_edges], thresholds=[float(t) for t in thresholds],
        gaze_params=None if map_source != "pipeline" or gaze_params is None
        else asdict(gaze_params))

    def check(value) -> str | None:
        if not isinstance(value, AttentionData) or value.size != size:
            return f"is not the attention data of {size[0]} x {size[1]} maps"
        return None

    return cache.cached_value(
        "attention", key, lambda: _collect(dataset, size, frame_step, map_source, runs,
                                           segmentation, speed_edges, thresholds, progress,
                                           gaze_params),
        codec=PICKLE_CODEC, check=check)


def _collect(dataset: data.Dataset, size: tuple[int, int], frame_step: int, map_source: str,
             runs: list[int], segmentation: SegmentationSource | None,
             speed_edges: Sequence[float], thresholds: Sequence[float], progress: bool,
             gaze_params) -> AttentionData:
    """:func:`collect`, computed."""
    traj = run_trajectories(dataset, runs)
    missing = dataset.missing_gt()
    names = speed_bin_names(speed_edges)
    bin_sum = np.zeros((len(names), *size))
    bin_n = np.zeros(len(names))
    counts = None if segmentation is None else np.zeros((len(thresholds), len(CITYSCAPES_CLASSES)),
                                                        dtype=np.int64)
    rows, run_maps, run_frames, skipped = [], {}, {}, 0
    for n in progress_bar(runs, enabled=progress, desc="runs"):
        run = dataset.run(n)
        t = traj[traj["run"] == n].set_index("frame")
        n_frames = min(run.n_frames, len(t))
        bad = set(missing.loc[missing["run"] == n, "frame"].tolist())
        frames = np.array([f for f in range(0, n_frames, frame_step) if f not in bad])
        acc, k = np.zeros(size), 0
        for f, m in _run_maps(run, frames, size, map_source, frame_step, gaze_params):
            p = normalise_sum(m)
            if not p.any():
                skipped += 1
                continue
            mu, cov = map_moments(p)
            b = int(speed_bins(np.array([t.at[f, "speed_kmh"]]), speed_edges)[0])
            if b >= 0:
                bin_sum[b] += p
                bin_n[b] += 1
            acc += p
            k += 1
            if counts is not None:
                counts += class_histograms(segmentation.labels(n, f, size), m, thresholds)
            rows.append((n, f, t.at[f, "speed_kmh"], t.at[f, "trajectory"], b,
                         float(np.linalg.det(cov)), mu[0], mu[1], cov[0, 0], cov[1, 1]))
        run_maps[n] = acc / max(k, 1)
        run_frames[n] = run.mean_frame(size)
        run.close()
    frames_df = pd.DataFrame(rows, columns=["run", "frame", "speed_kmh", "trajectory",
                                            "speed_bin", "det_sigma", "mu_x", "mu_y", "var_x",
                                            "var_y"])
    design = dataset.design_table().set_index("run")
    frames_df = frames_df.join(design[["landscape", "time_of_day", "weather", "driver"]],
                               on="run")
    bin_maps = bin_sum / np.maximum(bin_n, 1)[:, None, None]
    notes = [f"{skipped} all-zero maps left out"] if skipped else []
    return AttentionData(size, frames_df, run_maps, run_frames, bin_maps, names, counts,
                         tuple(thresholds), notes)


# ------------------------------------------------------------------------------------------
# tables from the collected data


def mean_of(maps: Iterable[np.ndarray]) -> np.ndarray:
    """Mean of equally shaped arrays (float64)."""
    maps = [np.asarray(m, dtype=np.float64) for m in maps]
    return np.mean(maps, axis=0)


def speed_table(att: AttentionData) -> pd.DataFrame:
    """Fig. 3.7 numbers per speed range: frames, Gaussian mean/covariance of the range's mean map
    (px, px^2 at the analysis size), det(Sigma) (px^4) and the landscape shares (percent)."""
    f = att.frames[att.frames["speed_bin"] >= 0]
    rows = []
    for b, name in enumerate(att.speed_names):
        sel = f[f["speed_bin"] == b]
        row: dict[str, object] = {"speed_range_kmh": name, "frames": len(sel)}
        mu, cov = map_moments(att.bin_maps[b])
        row.update(mu_x=mu[0], mu_y=mu[1], sigma_xx=cov[0, 0], sigma_yy=cov[1, 1],
                   sigma_xy=cov[0, 1],
                   det_sigma=float(np.linalg.det(cov)) if np.isfinite(cov).all() else math.nan)
        for g in LANDSCAPES:
            row[f"share_{g.lower()}_pct"] = 100.0 * float((sel["landscape"] == g).mean()) \
                if len(sel) else math.nan
        rows.append(row)
    table = pd.DataFrame(rows).set_index("speed_range_kmh")
    table["thesis_det_trend"] = thesis.SPREAD_TREND_WITH_SPEED
    return table


def condition_variance(frames: pd.DataFrame,
                       conditions: Sequence[str] = ("time_of_day", "weather", "landscape",
                                                    "driver")) -> pd.DataFrame:
    """Spread of the per-frame maps aggregated by condition.

    frames: :attr:`AttentionData.frames`. Returns long table (condition, value) with ``frames``,
    median and mean of log10 det(Sigma) (px^4), and the mean per-frame variance along x and y
    (px^2).
    """
    f = frames[np.isfinite(frames["det_sigma"]) & (frames["det_sigma"] > 0)].copy()
    f["log10_det"] = np.log10(f["det_sigma"])
    parts = []
    for c in conditions:
        g = f.groupby(c).agg(frames=("det_sigma", "size"), median_det_sigma=("det_sigma", "median"),
                             mean_log10_det=("log10_det", "mean"), mean_var_x=("var_x", "mean"),
                             mean_var_y=("var_y", "mean"))
        g.index = pd.MultiIndex.from_product([[c], g.index], names=["condition", "value"])
        parts.append(g)
    return pd.concat(parts)


def semantic_table(att: AttentionData, tau_cut: float = TREND_TAU_CUT) -> pd.DataFrame:
    """Fig. 3.9 numbers: share (percent) of each class per threshold, trend, thesis reference."""
    shares = class_shares(att.class_counts)
    table = pd.DataFrame(100.0 * shares.T, index=pd.Index(CITYSCAPES_CLASSES, name="class"),
                         columns=[f"share_pct_t{t:.2f}" for t in att.thresholds])
    trends = classify_trends(shares, att.thresholds, tau_cut=tau_cut)
    table = table.join(trends[["kendall_tau", "p_value", "slope", "trend"]])
    table["thesis_trend"] = ["rising" if c in thesis.RISING_CLASSES else "" for c in CITYSCAPES_CLASSES]
    return table


# ------------------------------------------------------------------------------------------
# the closing check


def spread_shrinks_with_speed(det_sigma: pd.Series) -> tuple[str, bool]:
    """Whether a map's spread shrinks with speed (Figs. 3.7 and 3.22): ``det_sigma`` indexed by
    speed range in increasing speed (NaN: an empty range). Holds when Kendall's tau of det(Sigma)
    against the range is negative and the fastest non-empty range has a smaller det than the
    slowest. Returns the values as text (with tau) and whether it holds."""
    det = det_sigma.to_numpy(dtype=np.float64)
    ok = np.isfinite(det)
    if ok.sum() >= 2:
        tau = float(sps.kendalltau(np.arange(ok.sum()), det[ok]).statistic)
        holds = bool(tau < 0 and det[ok][-1] < det[ok][0])
    else:
        tau, holds = math.nan, False
    shown = ", ".join(f"{k}: {v:.3g}" for k, v in zip(det_sigma.index[ok], det[ok], strict=True))
    return f"{shown} (tau {tau:.2f})", holds


#: Runs of a landscape below which its Table 3.5 shares are not compared with the thesis's: the
#: runs are the independent units (stops and curves last 60-140 frames, a large part of a short
#: run), and a t interval of their mean rests on their standard deviation, which fewer than five
#: (four degrees of freedom) do not estimate.
MIN_SHARE_RUNS = 5


def _share_decision(trajectory: pd.DataFrame, g: str, tolerance_pp: float) -> tuple[bool, str]:
    """Whether landscape ``g``'s straight share is settled to ``tolerance_pp`` by its runs."""
    if "runs" not in trajectory.columns:
        return False, "the number of runs behind the share is not known"
    decision = statements.count_decides(int(trajectory.at[g, "runs"]), MIN_SHARE_RUNS,
                                        f"runs of {g}")
    if not decision[0]:
        return decision
    half = float(trajectory.at[g, "straight_ci95_pp"])
    if not half <= tolerance_pp:
        return False, (f"the runs' 95% interval of {g}'s straight share is +-{half:.1f} pp, "
                       f"wider than the {tolerance_pp:g} pp tolerance")
    return statements.DECIDED


def check_statements(speed: pd.DataFrame, trends: pd.DataFrame, trajectory: pd.DataFrame,
                     peak_vp_frac: float, *, tolerance_pp: float = 10.0,
                     vp_cut_frac: float = 0.1) -> pd.DataFrame:
    """The thesis's Sec. 3.1.3 statements against this run's numbers.

    speed: :func:`speed_table` (``det_sigma`` per range, ranges in increasing speed);
    trends: :func:`classify_trends` (``trend``, ``kendall_tau``, ``p_value`` by class);
    trajectory: :func:`~dreyeve.analysis.trajectory.trajectory_table` (with ``runs`` and
    ``straight_ci95_pp``); peak_vp_frac: distance of the whole-dataset mean map's peak from the
    vanishing point as a fraction of the image width.

    Rules: the spread shrinks with speed when Kendall's tau of det(Sigma) vs range is negative
    and the fastest non-empty range has a smaller det than the slowest; a class is a true focus
    when its trend is ``rising``; a landscape's straight share holds within ``tolerance_pp``
    percentage points; the attraction holds when the peak lies within ``vp_cut_frac`` of the
    width of the vanishing point.

    Decidable (:mod:`dreyeve.study.statements`): a trend (spread by speed range, a class's
    share by threshold) where its Kendall's tau is significant at 5%; a share where its
    landscape has :data:`MIN_SHARE_RUNS` runs or more and their 95% interval lies within the
    tolerance (the highway comparison: every landscape's); the vanishing point always (one
    mean map over every frame).

    Returns: DataFrame ``claim, thesis, ours, holds, decidable, reason``, the results page's
    statement convention.
    """
    rows = []
    measured, holds = spread_shrinks_with_speed(speed["det_sigma"])
    rows.append(("spread of the mean map shrinks as speed grows (Fig. 3.7)",
                 "det(Sigma) decreases with speed", measured, holds,
                 statements.trend_decides(speed["det_sigma"], "speed ranges with frames")))
    rows.append(("gaze is attracted to the vanishing point (Fig. 3.6)",
                 "mean map peaks at the vanishing point",
                 f"peak at {100 * peak_vp_frac:.1f}% of the width from it",
                 bool(peak_vp_frac <= vp_cut_frac), statements.DECIDED))
    for c in thesis.RISING_CLASSES:
        trend = trends["trend"].get(c, "absent")
        p = trends["p_value"].get(c, math.nan) if "p_value" in trends.columns else math.nan
        decision = statements.DECIDED if p < statements.TREND_ALPHA else (
            False, f"Kendall's tau over the thresholds not significant (p = {p:.2g})")
        rows.append((f"{c} is a true focus of attention (Fig. 3.9)", "rising share",
                     f"{trend} (tau {trends['kendall_tau'].get(c, math.nan):.2f})",
                     trend == "rising", decision))
    for g in trajectory.index:
        ref, got = trajectory.at[g, "thesis_straight"], trajectory.at[g, "straight"]
        rows.append((f"{g}: the car goes straight most of the time (Table 3.5)",
                     f"{ref:.0f}% straight", f"{got:.1f}% straight",
                     bool(abs(got - ref) <= tolerance_pp),
                     _share_decision(trajectory, g, tolerance_pp)))
    if "Highway" in trajectory.index:
        hw, top = trajectory.at["Highway", "straight"], trajectory["straight"].max()
        rows.append(("highway runs go straight the most (up to 98%, Table 3.5)",
                     "Highway has the largest straight share",
                     f"Highway {hw:.1f}%, largest {top:.1f}%", bool(hw >= top),
                     statements.all_decide(_share_decision(trajectory, g, tolerance_pp)
                                           for g in trajectory.index)))
    return statements.statements_table(rows)


def strip_frames(n_frames: int, rows: int, step: int) -> list[int]:
    """Garmin frames of a Fig. 3.8 strip: ``rows`` frames ``step`` apart, the step shrunk to fit
    a run of ``n_frames`` frames."""
    step = max(1, min(int(step), (n_frames - 1) // max(rows - 1, 1)))
    return [k * step for k in range(rows) if k * step < n_frames]


