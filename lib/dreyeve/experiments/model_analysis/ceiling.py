"""The ceiling (synthetic world only): the world's own attention density. For each evaluated
frame, the expected Eq. 3.1 map of the synthetic driver model, the mean of the oracle maps of
many other draws of the same driver's gaze in the same world (written by
:func:`dreyeve.synth.write_expected_maps` into ``_truth/expected_maps/``; the file format is
:func:`dreyeve.data.truth.load_expected_maps`'s), served by :class:`ExpectedMapPredictor`; and
each model's share of the gap it closes between the mean baseline and that ceiling
(:func:`gap_to_ceiling`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ... import data
from ...data.truth import load_expected_maps
from ...study import cache
from ...study.atomic import file_sha256

# --------------------------------------------------------------------------------------------
# the ceiling: the driver model's expected map


@dataclass
class ExpectedMapPredictor:
    """The ceiling: each frame's expected map under the synthetic driver model
    (:class:`ExpectedMaps`), read from ``_truth/expected_maps/``. A
    :class:`dreyeve.evaluation.protocol.Predictor`; synthetic world only.

    Raises (at construction): FileNotFoundError when a run's file is missing; ValueError when it
    was drawn from another world (the run's truth files changed since)."""

    root: str
    runs: tuple[int, ...]
    name: str = "expected_map"
    version: str = field(init=False)
    _maps: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        files = {}
        for run in self.runs:
            maps = load_expected_maps(self.root, run)
            if not maps.is_fresh(self.root):
                raise ValueError(f"{maps.path}: drawn from another version of run {run}'s truth "
                                 "(the world was regenerated); draw them again")
            files[int(run)] = file_sha256(maps.path)[:20]
        self.version = cache.make_key(code=(sys.modules[__name__],), files=files)

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        if run.number not in self._maps:
            if run.number not in self.runs:
                raise KeyError(f"run {run.number}: not among the expected maps' runs {self.runs}")
            self._maps = {run.number: load_expected_maps(self.root, run.number)}
        return self._maps[run.number].map_of(frame)


def gap_to_ceiling(table: pd.DataFrame, *, baseline: str = "mean_train_gt",
                   ceiling: str = "expected_map", columns: Sequence[str] = ("cc", "kld")
                   ) -> pd.DataFrame:
    """Each model's share of the gap between ``baseline`` and ``ceiling`` it closes:
    ``(model - baseline) / (ceiling - baseline)`` for CC, the same with the signs of "lower is
    better" for KLD (1: as good as the ceiling, 0: no better than the baseline, negative:
    worse). NaN where the ceiling is not better than the baseline.

    Args:
        table: rows per predictor with ``columns`` (e.g. :func:`table_3_8`); their
            ``_lo``/``_hi`` intervals, where it has them, are kept beside.
    """
    out = pd.DataFrame(index=table.index)
    for column in columns:
        base, top = table.at[baseline, column], table.at[ceiling, column]
        span = (base - top) if column.startswith("kld") else (top - base)
        out[column] = table[column]
        for end in ("lo", "hi"):  # the 95% interval, where the table has one
            if f"{column}_{end}" in table.columns:
                out[f"{column}_{end}"] = table[f"{column}_{end}"]
        if not np.isfinite(span) or span <= 0:
            out[f"{column}_gap_share"] = math.nan
        elif column.startswith("kld"):
            out[f"{column}_gap_share"] = (base - table[column]) / span
        else:
            out[f"{column}_gap_share"] = (table[column] - base) / span
    out["baseline"], out["ceiling"] = baseline, ceiling
    if "kind" in table:
        out.insert(0, "kind", table["kind"])
    return out
