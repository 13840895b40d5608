"""Dataset overview: thesis Tables 3.1, 3.3/3.4 and Fig. 3.1 recomputed from a release on disk.

Everything here reads through :mod:`dreyeve.data`, so it runs on the real release and on the
synthetic world alike.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from . import data, thesis

#: Nominal per-run counts of the release (shared reference, section 1).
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
    for number in tqdm(dataset.runs, desc="runs", disable=not progress):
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
    subsequences = dataset.subsequences()
    present = subsequences[subsequences["run"].isin(dataset.runs)]
    annotated = int((present["end"] - present["start"] + 1).sum())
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
        "weathers": "Cloudy, Rainy, Sunny",
        "lighting": "Evening, Morning, Night",
        "landscapes": "Countryside, Downtown, Highway",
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


def subsequence_summary(dataset: data.Dataset, stats: pd.DataFrame) -> pd.DataFrame:
    """Annotated sub-sequences of the runs present: count, frames and frame share per type."""
    table = dataset.subsequences()
    table = table[table["run"].isin(dataset.runs)]
    frames = table.assign(frames=table["end"] - table["start"] + 1)
    summary = frames.groupby("type").agg(subsequences=("run", "size"), frames=("frames", "sum"))
    summary = summary.reindex(list(data.SUBSEQUENCE_TYPES), fill_value=0)
    summary.loc["total"] = summary.sum()
    summary["share_of_frames"] = summary["frames"] / max(int(stats["garmin_frames"].sum()), 1)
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


def plot_sample_grid(dataset: data.Dataset, runs: list[int], *, frame_fraction: float = 0.5):
    """Thesis Fig. 3.1 for a few runs: roof frame, glasses frame with its gaze, fixation-map
    overlay on the roof frame, and the GPS course with the frame's position.

    Returns:
        The matplotlib figure (one row per run).
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(runs), 4, figsize=(16, 2.8 * len(runs)), squeeze=False)
    for row, number in zip(axes, runs, strict=True):
        run = dataset.run(number)
        i = int(round(frame_fraction * (run.n_frames - 1)))
        roof = run.garmin_frame(i)
        e = run.etg_index_for_garmin(i)
        glasses = run.etg_frame(e)
        gaze = run.gaze()
        here = gaze[gaze["frame_gar"] == i]
        fmap = run.saliency_frame(i, size=roof.shape[:2])
        course = run.speed_course()
        d = run.design
        row[0].imshow(roof)
        row[0].set_title(f"run {number:02d} roof camera, frame {i}\n{d.landscape}, "
                         f"{d.time_of_day}, {d.weather}", fontsize=9)
        row[1].imshow(glasses)
        row[1].scatter(here["x"], here["y"], s=40, facecolors="none", edgecolors="lime",
                       linewidths=1.5)
        row[1].set_title(f"glasses frame {e}: {here['x'].notna().sum()} gaze samples", fontsize=9)
        row[2].imshow(roof)
        row[2].imshow(fmap, cmap="jet", alpha=0.45, vmin=0, vmax=255)
        row[2].set_title("released fixation map over the roof frame", fontsize=9)
        gps = course.dropna(subset=["lat", "lon"])
        if len(gps):
            row[3].plot(gps["lon"], gps["lat"], "-", color="0.4")
            near = gps.iloc[int(np.argmin(np.abs(gps["frame"].to_numpy() - i)))]
            row[3].plot(near["lon"], near["lat"], "o", color="red")
            row[3].set_aspect("equal", adjustable="datalim")
            row[3].ticklabel_format(useOffset=False)
        row[3].set_title(f"GPS course ({speed_text(course, i)})", fontsize=9)
        for ax in row[:3]:
            ax.axis("off")
        row[3].tick_params(labelsize=7)
        run.close()
    fig.tight_layout()
    return fig


def speed_text(course: pd.DataFrame, i: int) -> str:
    row = course.iloc[min(i, len(course) - 1)]
    return f"{row['speed_kmh']:.0f} km/h, course {row['course_deg']:.0f} deg"


def plot_run_statistics(stats: pd.DataFrame):
    """Bars of per-run frame counts and gaze-sample rates against the release's nominal values."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 3.2))
    x = stats["run"].astype(str)
    axes[0].bar(x, stats["garmin_frames"], color="tab:blue")
    axes[0].set_title("roof-camera frames per run")
    axes[1].bar(x, stats["samples_per_garmin_frame"], color="tab:orange")
    axes[1].axhline(NOMINAL_SAMPLES_PER_GARMIN_FRAME, color="k", ls="--", lw=1,
                    label="nominal 60 Hz / 25 fps = 2.4")
    axes[1].set_title("gaze samples per roof frame")
    axes[1].legend(fontsize=8)
    axes[2].bar(x, stats["nan_share"], color="tab:red")
    axes[2].set_title("share of gaze samples without coordinates")
    for ax in axes:
        ax.tick_params(axis="x", labelrotation=90, labelsize=6)
        ax.set_xlabel("run")
    fig.tight_layout()
    return fig


def annotated_shares(dataset: data.Dataset) -> pd.DataFrame:
    """Share of garmin frames of the runs present inside annotated sub-sequences, per type
    (k, i, u, e) and in total; overlapping sub-sequences count a frame once (the later row's
    type wins). Columns ``frames``, ``share``, indexed by ``type``."""
    sub = dataset.subsequences()
    runs = dataset.runs
    total = sum(dataset.run(r).n_frames for r in runs)
    marks = {r: np.full(dataset.run(r).n_frames, "", dtype="<U1") for r in runs}
    for row in sub.itertuples(index=False):
        if row.run in marks:
            marks[row.run][int(row.start):int(row.end) + 1] = row.type
    allm = np.concatenate([marks[r] for r in runs]) if runs else np.zeros(0, "<U1")
    rows = [{"type": t, "frames": int(np.sum(allm == t)), "share": float(np.mean(allm == t)) if total else np.nan}
            for t in ("k", "i", "u", "e")]
    rows.append({"type": "total", "frames": int(np.sum(allm != "")),
                 "share": float(np.mean(allm != "")) if total else np.nan})
    return pd.DataFrame(rows).set_index("type")
