"""Summaries of a stimulus set: the kept resolution per source, the prediction-to-ground-truth
ratio of thesis Sec. 3.4.3, and the sources compared on the same frames."""

from __future__ import annotations

import pandas as pd

from ... import data
from ..constants import (
    TOP_FIXATIONS,
)
from ..fixations import top_fixations
from ..resmap import clip_kept_resolution, kept_resolution, resolution_map
from .settings import GROUND_TRUTH, PREDICTION, SOURCES
from .sources import empty_map, map_or_none

# --------------------------------------------------------------------------------------------
# summaries


def kept_resolution_by_source(manifest: pd.DataFrame) -> pd.DataFrame:
    """Per map source: clips, mean, standard deviation and median of the clips' kept
    resolution (share of resolution kept, [0, 1]), in the order of :data:`SOURCES`."""
    g = manifest.groupby("source")["kept_resolution"]
    table = pd.DataFrame({"clips": g.size(), "mean": g.mean(), "sd": g.std(ddof=1),
                          "median": g.median()})
    return table.reindex([s for s in SOURCES if s in table.index])


def kept_resolution_ratio(manifest: pd.DataFrame, numerator: str = PREDICTION,
                          denominator: str = GROUND_TRUTH) -> float:
    """Mean kept resolution of the ``numerator`` clips over that of the ``denominator`` clips
    (thesis Sec. 3.4.3: prediction over ground truth, 38%); NaN when a source has no clip."""
    means = manifest.groupby("source")["kept_resolution"].mean()
    if numerator not in means or denominator not in means or not means[denominator] > 0:
        return float("nan")
    return float(means[numerator] / means[denominator])


def paired_kept_resolution(dataset: data.Dataset, manifest: pd.DataFrame, predictors: dict,
                           *, size: tuple[int, int], step: int = 5,
                           k: int = TOP_FIXATIONS) -> pd.DataFrame:
    """The kept resolution every source would give each clip, on every ``step``-th frame of it
    (resolution maps only, no video): the sources compared on the same frames.

    Args:
        predictors: source -> Predictor, for the sources to compare.
        size: (height, width) of the maps (the stimuli's frame size).
    Returns:
        One row per clip, one column per source (mean kept resolution over the frames).
    """
    rows = []
    for clip in manifest.itertuples(index=False):
        run = dataset.run(int(clip.run))
        row = {"clip_id": clip.clip_id}
        for source, predictor in predictors.items():
            kept = []
            for f in range(int(clip.start), int(clip.start) + int(clip.frames), step):
                m = map_or_none(predictor, run, f, size)
                if m is not None and not empty_map(m):
                    kept.append(kept_resolution(resolution_map(size, top_fixations(m, k))))
            row[source] = clip_kept_resolution(kept) if kept else float("nan")
        rows.append(row)
    return pd.DataFrame(rows).set_index("clip_id")
