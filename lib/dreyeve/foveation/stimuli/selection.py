"""Which clips a stimulus set holds (:func:`select_clips`; the rule is the package docstring's
**Selection**)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from ... import data
from ...data import subsequence_mask
from .settings import MANIFEST_COLUMNS, SOURCES, StimulusSettings

# --------------------------------------------------------------------------------------------
# selection


def _windows_holding(start: int, end: int, length: int, last_start: int) -> tuple[int, int]:
    """Inclusive range of window starts (windows of ``length`` frames, starts 0..last_start)
    that hold the sub-sequence [start, end] whole, or the windows inside it when it is longer;
    empty when lo > hi."""
    if end - start + 1 <= length:
        lo, hi = end - length + 1, start
    else:
        lo, hi = start, end - length + 1
    return max(lo, 0), min(hi, last_start)


def run_windows(dataset: data.Dataset, runs: Iterable[int], clip_frames: int) -> pd.DataFrame:
    """Per run, what a clip of ``clip_frames`` frames can be: the acting sub-sequences a window
    can hold (with the range of starts that do) and the number of acting-free windows.

    Returns:
        One row per run: ``run, n_frames, acting_subsequences`` (those a window holds),
        ``acting_free_windows``, ``holding`` (list of inclusive (lo, hi) start ranges, one per
        such sub-sequence) and ``free_starts`` (array of acting-free starts).
    """
    rows = []
    for number in runs:
        run = dataset.run(number)
        n = run.n_frames
        holding: list[tuple[int, int]] = []
        free = np.zeros(0, dtype=np.int64)
        if n >= clip_frames:
            last = n - clip_frames
            subs = run.subsequences()
            subs = subs[subs["type"] == "k"]
            for start, end in zip(subs["start"].to_numpy(), subs["end"].to_numpy(), strict=True):
                start, end = max(int(start), 0), min(int(end), n - 1)
                if start > end:
                    continue
                lo, hi = _windows_holding(start, end, clip_frames, last)
                if lo <= hi:
                    holding.append((lo, hi))
            acting = subsequence_mask(run.subsequences(), n, ("k",)).astype(np.int64)
            in_window = np.convolve(acting, np.ones(clip_frames, np.int64), mode="valid")
            free = np.flatnonzero(in_window == 0)
        rows.append({"run": int(number), "n_frames": int(n),
                     "acting_subsequences": len(holding), "acting_free_windows": int(free.size),
                     "holding": holding, "free_starts": free})
    return pd.DataFrame(rows, columns=["run", "n_frames", "acting_subsequences",
                                       "acting_free_windows", "holding", "free_starts"])


def test_runs(dataset: data.Dataset) -> list[int]:
    """The test runs present (split ``test``)."""
    return [n for n in dataset.runs if dataset.run(n).design.split == "test"]


def balanced_sources(n: int, rng: np.random.Generator) -> list[str]:
    """``n`` map sources, each of :data:`SOURCES` a third of them (+-1), in an order drawn from
    ``rng``."""
    return list(rng.permutation(np.resize(np.array(SOURCES), n))) if n else []


def select_clips(dataset: data.Dataset, settings: StimulusSettings, *,
                 runs: Sequence[int] | None = None) -> pd.DataFrame:
    """Choose the clips of a stimulus set (module docstring), deterministic in ``settings.seed``.

    Args:
        runs: runs to draw from; None = every test run present.
    Returns:
        One row per clip, ordered by ``clip_id``: ``clip_id, run, start, frames, source,
        acting, acting_frames, driver, landscape, time_of_day, weather``.
    Raises:
        ValueError: naming the dataset when no run has a window of the kind a clip needs.
    """
    chosen = list(runs) if runs is not None else test_runs(dataset)
    if not chosen:
        raise ValueError(f"{dataset.root}: no test runs to draw stimulus clips from")
    windows = run_windows(dataset, chosen, settings.clip_frames)
    rng = np.random.default_rng(settings.seed)
    n_acting = int(round(settings.clips * settings.acting_share))
    n_free = settings.clips - n_acting
    picks: list[tuple[int, int, bool]] = []
    weights = windows["acting_subsequences"].to_numpy(dtype=np.float64)
    if n_acting:
        if weights.sum() == 0:
            raise ValueError(
                f"{dataset.root}: no acting sub-sequence of runs {chosen} fits a clip of "
                f"{settings.clip_frames} frames; shorten the clips or set acting_share to 0")
        for i in rng.choice(len(windows), size=n_acting, p=weights / weights.sum()):
            holding = windows.at[i, "holding"]
            lo, hi = holding[rng.integers(len(holding))]
            picks.append((int(windows.at[i, "run"]), int(rng.integers(lo, hi + 1)), True))
    free_runs = np.flatnonzero(windows["acting_free_windows"].to_numpy() > 0)
    if n_free:
        if free_runs.size == 0:
            raise ValueError(
                f"{dataset.root}: every window of {settings.clip_frames} frames of runs {chosen} "
                f"holds acting frames; shorten the clips or set acting_share to 1")
        for i in rng.choice(free_runs, size=n_free):
            starts = windows.at[i, "free_starts"]
            picks.append((int(windows.at[i, "run"]), int(starts[rng.integers(starts.size)]),
                          False))
    sources = balanced_sources(n_acting, rng) + balanced_sources(n_free, rng)
    order = rng.permutation(len(picks))
    masks = {n: subsequence_mask(dataset.run(n).subsequences(), dataset.run(n).n_frames, ("k",))
             for n in {p[0] for p in picks}}
    rows = []
    for clip_index, k in enumerate(order):
        number, start, _ = picks[k]
        run = dataset.run(number)
        acting_frames = int(masks[number][start:start + settings.clip_frames].sum())
        d = run.design
        rows.append({"clip_id": f"c{clip_index:04d}", "run": number, "start": start,
                     "frames": settings.clip_frames, "source": sources[k],
                     "acting": acting_frames > 0, "acting_frames": acting_frames,
                     "driver": d.driver, "landscape": d.landscape,
                     "time_of_day": d.time_of_day, "weather": d.weather})
    return pd.DataFrame(rows, columns=list(MANIFEST_COLUMNS[:11]))
