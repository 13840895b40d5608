"""Dataset overview: thesis Tables 3.1, 3.3/3.4 and Fig. 3.1 recomputed from a release on disk.

Everything here reads through :mod:`dreyeve.data`, so it runs on the real release and on the
synthetic world alike. Frames inside annotated sub-sequences are counted once each, by
:func:`dreyeve.data.annotated_frame_counts`.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .. import data, thesis
from ..study.progress import progress_bar

#: Nominal per-run counts of the release (dreyeve-dataset-and-protocol.md, section 1).
NOMINAL_SAMPLES_PER_GARMIN_FRAME = data.GAZE_HZ / data.GARMIN_FPS  # 2.4


def run_statistics(dataset: data.Dataset, *, progress: bool = True) -> pd.DataFrame:
    """Per-run counts: frames of each video, gaze samples and their rates.

    Returns:
        One row per run present, columns ``run, landscape, split, garmin_frames, etg_frames,
        saliency_frames, minutes, gaze_samples, samples_per_garmin_frame, gaze_hz,
        etg_fps_ratio, nan_share`` plus one ``events_<type>`` share per gaze event type.
        ``gaze_hz`` assumes the roof camera's 25 fps clock; ``etg_fps_ratio`` is glasses frames
        per garmin frame (1.2 in the release).
    """
    rows = []
    for number in progress_bar(dataset.runs, desc="runs", enabled=progress):
        run = dataset.run(number)
        gaze = run.gaze()
        n_gar = run.n_frames
        n_etg = run.n_etg_frames
        n_sal = run.video(data.SALIENCY_VIDEO).n_frames
        seconds = n_gar / data.GARMIN_FPS
        events = gaze["event"].value_counts(normalize=True)
        row = {
            "run": number,
            "landscape": run.design.landscape,
            "split": run.design.split,
            "garmin_frames": n_gar,
            "etg_frames": n_etg,
            "saliency_frames": n_sal,
            "minutes": seconds / 60,
            "gaze_samples": len(gaze),
            "samples_per_garmin_frame": len(gaze) / max(n_gar, 1),
            "gaze_hz": len(gaze) / seconds if seconds else np.nan,
            "etg_fps_ratio": n_etg / max(n_gar, 1),
            "nan_share": float(gaze["x"].isna().mean()) if len(gaze) else np.nan,
        }
        for event in data.GAZE_EVENTS:
            row[f"events_{event if event != '-' else 'none'}"] = float(events.get(event, 0.0))
        rows.append(row)
        run.close()
    return pd.DataFrame(rows)


def release_summary(dataset: data.Dataset, stats: pd.DataFrame) -> pd.DataFrame:
    """Thesis Table 3.1 recomputed, with the thesis's values in a separate reference column."""
    design = dataset.design_table()
    annotated = int(annotated_counts(dataset, stats)["annotated"].sum())
    total_frames = int(stats["garmin_frames"].sum())
    ours = {
        "videos": len(dataset.runs),
        "frames": total_frames,
        "hours": round(total_frames / data.GARMIN_FPS / 3600, 4),
        "drivers": design["driver"].nunique(),
        "weathers": ", ".join(sorted(design["weather"].unique())),
        "lighting": ", ".join(sorted(design["time_of_day"].unique())),
        "landscapes": ", ".join(sorted(design["landscape"].unique())),
        "gaze_samples": int(stats["gaze_samples"].sum()),
        "annotated_subsequence_frames": annotated,
        "annotated_share": round(annotated / total_frames, 4) if total_frames else np.nan,
    }
    reference = {
        "videos": thesis.RELEASE_SUMMARY["videos"],
        "frames": thesis.RELEASE_SUMMARY["frames"],
        "hours": thesis.RELEASE_SUMMARY["videos"] * thesis.RELEASE_SUMMARY["minutes_per_video"]
        / 60,
        "drivers": thesis.RELEASE_SUMMARY["drivers"],
        "weathers": ", ".join(sorted(data.WEATHERS)),
        "lighting": ", ".join(sorted(data.TIMES_OF_DAY)),
        "landscapes": ", ".join(sorted(data.LANDSCAPES)),
        "gaze_samples": np.nan,
        "annotated_subsequence_frames": thesis.RELEASE_SUMMARY["annotated_subsequence_frames"],
        "annotated_share": round(thesis.RELEASE_SUMMARY["annotated_subsequence_frames"]
                                 / thesis.RELEASE_SUMMARY["frames"], 4),
    }
    return pd.DataFrame({"this_dataset": pd.Series(ours, dtype=object),
                         "thesis_reference": pd.Series(reference, dtype=object)})


def design_comparison(dataset: data.Dataset) -> pd.DataFrame:
    """Tables 3.3/3.4: the design file of the runs present beside the thesis's per-run values.

    Column ``matches_thesis`` is True where all five conditions agree.
    """
    ours = dataset.design_table().set_index("run")
    ref = thesis.design_table().set_index("run").add_prefix("thesis_")
    table = ours.join(ref, how="left")
    cols = ["time_of_day", "weather", "landscape", "driver", "split"]
    table["matches_thesis"] = np.all(
        [table[c].to_numpy() == table[f"thesis_{c}"].to_numpy() for c in cols], axis=0)
    return table


def condition_counts(dataset: data.Dataset) -> pd.DataFrame:
    """Number of runs per condition value and split (the balance of the design)."""
    design = dataset.design_table()
    parts = []
    for column in ("time_of_day", "weather", "landscape", "driver"):
        counts = design.groupby([column, "split"]).size().unstack(fill_value=0)
        counts.index = pd.MultiIndex.from_product([[column], counts.index],
                                                  names=["condition", "value"])
        parts.append(counts)
    return pd.concat(parts).reindex(columns=["train", "test"], fill_value=0)


def annotated_counts(dataset: data.Dataset, stats: pd.DataFrame | None = None) -> pd.DataFrame:
    """:func:`dreyeve.data.annotated_frame_counts` of the runs present; their frame counts come
    from ``stats`` (:func:`run_statistics`) when given, else from the videos."""
    if stats is not None:
        n_frames = dict(zip(stats["run"].astype(int), stats["garmin_frames"].astype(int),
                            strict=True))
    else:
        n_frames = {n: dataset.run(n).n_frames for n in dataset.runs}
    return data.annotated_frame_counts(dataset.subsequences(), n_frames)


def subsequence_summary(dataset: data.Dataset, stats: pd.DataFrame) -> pd.DataFrame:
    """Annotated sub-sequences of the runs present: count, frames and frame share per type.

    ``frames`` counts each frame once per type; the ``total`` row counts a frame once however
    many sub-sequences cover it.
    """
    table = dataset.subsequences()
    table = table[table["run"].isin(dataset.runs)]
    counts = annotated_counts(dataset, stats)
    summary = pd.DataFrame({
        "subsequences": table.groupby("type").size().reindex(list(data.SUBSEQUENCE_TYPES),
                                                             fill_value=0),
        "frames": counts[list(data.SUBSEQUENCE_TYPES)].sum()})
    summary.index.name = "type"
    summary.loc["total"] = [len(table), int(counts["annotated"].sum())]
    summary["share_of_frames"] = summary["frames"] / max(int(counts["frames"].sum()), 1)
    return summary


def sample_runs(dataset: data.Dataset, n: int) -> list[int]:
    """Up to ``n`` runs spread over landscapes and times of day (deterministic)."""
    design = dataset.design_table()
    picked: list[int] = []
    for _, group in design.groupby(["landscape", "time_of_day"], sort=True):
        picked.append(int(group["run"].iloc[0]))
    for run in design["run"]:
        if run not in picked:
            picked.append(int(run))
    return sorted(picked[:n])


def annotated_shares(dataset: data.Dataset, stats: pd.DataFrame | None = None) -> pd.DataFrame:
    """Share of the garmin frames of the runs present inside annotated sub-sequences, per type
    (k, i, u, e) and in total (a frame counted once). Columns ``frames``, ``share``, indexed by
    ``type``."""
    counts = annotated_counts(dataset, stats).sum()
    total = int(counts["frames"])
    rows = [{"type": t, "frames": int(counts[t])} for t in data.SUBSEQUENCE_TYPES]
    rows.append({"type": "total", "frames": int(counts["annotated"])})
    table = pd.DataFrame(rows).set_index("type")
    table["share"] = table["frames"] / total if total else math.nan
    return table


def subsequence_shares_by_weather(dataset: data.Dataset,
                                  stats: pd.DataFrame | None = None) -> pd.DataFrame:
    """Percent of each weather's frames inside annotated sub-sequences of each type.

    Returns: DataFrame indexed by weather, one column per type (``k`` acting, ``i`` inattentive,
    ``u`` uninteresting, ``e`` error; percent of all frames of the weather), ``annotated``
    (percent in any sub-sequence, a frame counted once) and ``frames``.
    """
    counts = annotated_counts(dataset, stats)
    counts["weather"] = [dataset.design[n].weather for n in counts.index]
    sums = counts.groupby("weather").sum().reindex(list(data.WEATHERS), fill_value=0)
    columns = [*data.SUBSEQUENCE_TYPES, "annotated"]
    with np.errstate(invalid="ignore", divide="ignore"):
        table = 100.0 * sums[columns].div(sums["frames"].where(sums["frames"] > 0), axis=0)
    table["frames"] = sums["frames"]
    return table
