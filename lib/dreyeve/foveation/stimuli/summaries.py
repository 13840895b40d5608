"""Summaries of a stimulus set: the kept resolution per source, the prediction-to-ground-truth
ratio of thesis Sec. 3.4.3, and the sources compared on the same frames."""

from __future__ import annotations

import sys

import pandas as pd

from ... import data
from ...study import cache
from ..constants import (
    TOP_FIXATIONS,
)
from ..fixations import top_fixations
from ..resmap import clip_kept_resolution, kept_resolution, resolution_map
from .settings import GROUND_TRUTH, PREDICTION, SOURCES
from .sources import empty_map, map_or_none, predictor_id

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

    Cached under ``data/cache/kept_resolution_paired/``, keyed by the dataset's identity (its
    files' names, sizes and times), the clips (id, run, first frame, length), each
    predictor's name and ``version``, ``size``, ``step``, ``k`` and this module's code.
    """
    clips = manifest[["clip_id", "run", "start", "frames"]]
    key = cache.make_key(
        code=(sys.modules[__name__],), dataset=dataset.identity()["sha256"],
        clips=cache.array_digest(pd.util.hash_pandas_object(clips, index=False).to_numpy()),
        predictors={source: predictor_id(p) for source, p in predictors.items()},
        size=[int(size[0]), int(size[1])], step=int(step), k=int(k))
    return cache.cached_table("kept_resolution_paired", key,
                              lambda: _paired_kept_resolution(dataset, manifest, predictors,
                                                              size, step, k),
                              columns=list(predictors))


def _paired_kept_resolution(dataset: data.Dataset, manifest: pd.DataFrame, predictors: dict,
                            size: tuple[int, int], step: int, k: int) -> pd.DataFrame:
    """:func:`paired_kept_resolution`, computed."""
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
