"""Car trajectory from speed and course: still / straight / curving (thesis Table 3.5).

Rule: ``still`` where speed < 5 km/h; otherwise ``curving`` where the absolute course rate,
smoothed by a centred 1 s moving average, exceeds 5 deg/s; otherwise ``straight``. It reads only
what ``speed_course_coord.txt`` holds, so it applies to the real release and to the synthetic
world alike (the generator labels its own truth with the same function).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pandas as pd
from scipy.ndimage import uniform_filter1d

from .. import thesis
from ..data import GARMIN_FPS, LANDSCAPES, Dataset

#: Still rule: speed below this (km/h).
STILL_KMH = 5.0
#: Curving rule: |course rate| smoothed over ``CURVE_SMOOTH_S`` seconds above this (deg/s).
CURVE_DEG_S = 5.0
CURVE_SMOOTH_S = 1.0
#: The labels, in the column order of thesis Table 3.5.
TRAJECTORIES = ("still", "straight", "curving")


def _fill_nan(a: np.ndarray) -> np.ndarray:
    bad = ~np.isfinite(a)
    if bad.all():
        return np.zeros_like(a)
    if bad.any():
        idx = np.arange(a.size)
        a = a.copy()
        a[bad] = np.interp(idx[bad], idx[~bad], a[~bad])
    return a


def trajectory_labels(speed_kmh: np.ndarray, course_deg: np.ndarray, fps: float = GARMIN_FPS, *,
                      still_kmh: float = STILL_KMH, curve_deg_s: float = CURVE_DEG_S,
                      smooth_s: float = CURVE_SMOOTH_S) -> np.ndarray:
    """Label every frame ``'still'``, ``'straight'`` or ``'curving'``.

    Args:
        speed_kmh, course_deg: (N,) per-frame speed (km/h) and course (degrees from North, any
            wrap). NaNs are filled by linear interpolation first.
        fps: frames per second of the series.
    Returns:
        (N,) array of str.
    """
    speed = _fill_nan(np.asarray(speed_kmh, dtype=float))
    course = _fill_nan(np.asarray(course_deg, dtype=float))
    n = speed.size
    labels = np.full(n, "straight", dtype="<U8")
    if n == 0:
        return labels
    unwrapped = np.rad2deg(np.unwrap(np.deg2rad(course)))
    rate = np.gradient(unwrapped) * fps if n > 1 else np.zeros(1)
    width = max(1, int(round(smooth_s * fps)))
    rate = uniform_filter1d(rate, size=width, mode="nearest")
    labels[np.abs(rate) > curve_deg_s] = "curving"
    labels[speed < still_kmh] = "still"
    return labels


def trajectory_shares(labels: np.ndarray, groups: np.ndarray) -> pd.DataFrame:
    """Percent of still / straight / curving frames per group.

    Args:
        labels, groups: (N,) per-frame trajectory label and group (e.g. landscape).
    Returns:
        DataFrame indexed by group, columns ``still, straight, curving`` (percent, rows sum to
        100) and ``frames``.
    """
    table = pd.crosstab(pd.Series(np.asarray(groups), name="group"),
                        pd.Series(np.asarray(labels), name="trajectory"))
    table = table.reindex(columns=list(TRAJECTORIES), fill_value=0)
    frames = table.sum(axis=1)
    out = table.div(frames, axis=0) * 100.0
    out["frames"] = frames
    out.columns.name = None
    return out


def run_trajectories(dataset: Dataset, runs: Iterable[int] | None = None) -> pd.DataFrame:
    """Per garmin frame of every run: ``run, frame, speed_kmh, course_deg, trajectory`` and the
    run's design (``landscape, time_of_day, weather, driver``), from ``speed_course_coord.txt``."""
    parts = []
    for n in dataset.runs if runs is None else runs:
        run = dataset.run(n)
        sc = run.speed_course()
        labels = trajectory_labels(sc["speed_kmh"].to_numpy(), sc["course_deg"].to_numpy(),
                                   GARMIN_FPS)
        design = run.design
        parts.append(pd.DataFrame({
            "run": n, "frame": sc["frame"].to_numpy(), "speed_kmh": sc["speed_kmh"].to_numpy(),
            "course_deg": sc["course_deg"].to_numpy(), "trajectory": labels,
            "landscape": design.landscape, "time_of_day": design.time_of_day,
            "weather": design.weather, "driver": design.driver}))
    return pd.concat(parts, ignore_index=True)


def _t_half_width(values: np.ndarray, level: float = 0.95) -> float:
    """Half-width of the ``level`` t interval of the mean of ``values``; NaN below two."""
    from scipy import stats

    n = int(values.size)
    if n < 2:
        return float("nan")
    return float(stats.t.ppf(0.5 + level / 2, n - 1) * values.std(ddof=1) / np.sqrt(n))


def trajectory_table(trajectories: pd.DataFrame) -> pd.DataFrame:
    """Thesis Table 3.5: percent of still / straight / curving frames per landscape, with the
    thesis's values beside in ``thesis_*`` columns (references, not results).

    Args:
        trajectories: as :func:`run_trajectories` (columns ``landscape``, ``trajectory``;
            with ``run``, also ``runs`` per landscape and ``straight_ci95_pp``, the half-width
            (percentage points) of the 95% t interval of the mean of the runs' straight shares,
            NaN with fewer than two runs: how far a landscape's share could move with other
            runs of it, the runs being its independent units).
    """
    ours = trajectory_shares(trajectories["trajectory"].to_numpy(),
                             trajectories["landscape"].to_numpy())
    ours = ours.reindex([g for g in LANDSCAPES if g in ours.index])
    ours.index.name = "landscape"
    if "run" in trajectories.columns:
        per_run = trajectories.assign(straight=trajectories["trajectory"] == "straight") \
            .groupby(["landscape", "run"])["straight"].mean() * 100.0
        ours["runs"] = [int(per_run[g].size) for g in ours.index]
        ours["straight_ci95_pp"] = [_t_half_width(per_run[g].to_numpy()) for g in ours.index]
    for k in TRAJECTORIES:
        ours[f"thesis_{k}"] = [thesis.TRAJECTORY_SHARES_PERCENT[g][k] for g in ours.index]
    return ours
