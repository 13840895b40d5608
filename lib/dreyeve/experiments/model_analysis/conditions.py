"""Thesis Fig. 3.21 (:func:`kld_by_condition`): the KLD of each branch per landscape, time of
day and weather, and the mean baseline's per weather (thesis: rainy 1.53 < cloudy 1.61 < sunny
1.75)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import pandas as pd

from ... import thesis
from ...evaluation import protocol as protocol_module

# --------------------------------------------------------------------------------------------
# Fig. 3.21


def kld_by_condition(per_frame: Mapping[str, pd.DataFrame], metric: str = "kld") -> pd.DataFrame:
    """Fig. 3.21's numbers: per predictor (e.g. the branches I, F, S, I+F+S and the mean
    baseline) the per-frame mean of ``metric`` per landscape, time of day and weather
    (:func:`dreyeve.evaluation.protocol.by_condition`), long: ``model, condition, value, mean,
    std, frames``, and the thesis's mean-baseline KLD per weather beside
    (``thesis_mean_baseline``)."""
    parts = []
    for name, table in per_frame.items():
        part = protocol_module.by_condition(table, metric).reset_index()
        part.insert(0, "model", name)
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    out["thesis_mean_baseline"] = [
        thesis.KLD_BY_WEATHER.get(v, math.nan) if c == "weather" else math.nan
        for c, v in zip(out["condition"], out["value"], strict=True)]
    return out


def condition_value(table: pd.DataFrame, model: str, condition: str, value: str) -> float:
    """``model``'s mean for one ``condition`` = ``value`` in a :func:`kld_by_condition` table
    (NaN when the table has no such row)."""
    hit = table[(table["model"] == model) & (table["condition"] == condition)
                & (table["value"] == value)]
    return float(hit["mean"].iloc[0]) if len(hit) else math.nan
