"""Where the models stand between the mean training map and the ceiling, and why (synthetic world
only; notebook 07's "where the gap is").

* :func:`subset_scores`: each predictor's CC / KLD / IG on the test frames, on the acting frames
  (inside ``k`` sub-sequences) and on the others, with its share of the gap between the mean
  training map and the ceiling in each subset.
* :class:`CeilingThrough`: the ceiling seen through a coarse grid (area-averaged to ``rows`` x
  ``cols``, then bilinearly back): what a map that carries no more spatial detail than that grid
  can score at best, when it is otherwise perfect. A network whose coarse stage ends on a
  4 x 4 feature map (the branches at 32-px streams) sits near the 4 x 4 row unless its later
  layers restore the detail.
* :func:`train_variant` and :func:`variant_rows`: one model trained with other settings than the
  profile's (a row of the table of what was tried), scored like the others.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import pandas as pd

from ... import data
from ...evaluation import protocol as protocol_module
from ...study import cache

#: The subsets of :func:`subset_scores`: every evaluated test frame, the acting frames, the rest.
GAP_SUBSETS = ("test", "acting", "not_acting")
#: The metrics of the gap study (Table 3.8's).
GAP_METRICS = ("cc", "kld", "ig")


def _subset_mean(table: pd.DataFrame, metric: str, subset: str) -> float:
    """Table 3.8's statistics: the per-frame mean on the test frames; on the acting frames the
    mean within each run, then over runs (:func:`protocol.acting_mean`); the others alike."""
    if subset == "test":
        return protocol_module.test_set_mean(table, metric)
    rows = table[table["acting"]] if subset == "acting" else table[~table["acting"]]
    if rows.empty:
        return math.nan
    return float(rows.groupby("run")[metric].apply(lambda s: np.nanmean(s.to_numpy())).mean())


def subset_scores(per_frame: Mapping[str, pd.DataFrame], *, baseline: str = "mean_train_gt",
                  ceiling: str = "expected_map", metrics: Sequence[str] = GAP_METRICS
                  ) -> pd.DataFrame:
    """One row per (predictor, subset of :data:`GAP_SUBSETS`): ``frames``, each metric's mean and,
    for CC and KLD, the share of the gap between ``baseline`` and ``ceiling`` closed in that
    subset (1: as good as the ceiling, 0: no better than the baseline; NaN where the ceiling is
    not better there).

    Args:
        per_frame: predictor -> per-frame table of :func:`dreyeve.evaluation.protocol.evaluate`
            (``baseline`` and ``ceiling`` among them).
    """
    for needed in (baseline, ceiling):
        if needed not in per_frame:
            raise KeyError(f"subset_scores needs the {needed!r} predictor's table; got "
                           f"{', '.join(per_frame)}")
    rows = []
    for name, table in per_frame.items():
        for subset in GAP_SUBSETS:
            frames = {"test": len(table), "acting": int(table["acting"].sum()),
                      "not_acting": int((~table["acting"]).sum())}[subset]
            rows.append({"model": name, "subset": subset, "frames": frames,
                         **{m: _subset_mean(table, m, subset) for m in metrics}})
    out = pd.DataFrame(rows).set_index(["model", "subset"])
    for metric in ("cc", "kld"):
        if metric not in metrics:
            continue
        base = out.xs(baseline, level="model")[metric]
        top = out.xs(ceiling, level="model")[metric]
        span = (base - top) if metric == "kld" else (top - base)
        gained = (base.reindex(out.index, level="subset") - out[metric]) if metric == "kld" \
            else (out[metric] - base.reindex(out.index, level="subset"))
        span_rows = span.reindex(out.index, level="subset")
        out[f"{metric}_gap_share"] = np.where(span_rows > 0, gained / span_rows.where(span_rows > 0),
                                              np.nan)
    return out


@dataclass
class CeilingThrough:
    """A :class:`dreyeve.evaluation.protocol.Predictor`: ``ceiling``'s map area-averaged to
    ``rows`` x ``cols`` cells and bilinearly resized back to its own size (H, W)."""

    ceiling: Any  # a predictor with ``name``, ``version`` and ``predict(run, frame)``
    rows: int
    cols: int | None = None
    name: str = field(init=False)
    version: str = field(init=False)

    def __post_init__(self) -> None:
        if self.rows < 1 or (self.cols is not None and self.cols < 1):
            raise ValueError(f"the grid needs at least one cell a side, got {self.rows} x "
                             f"{self.cols}")
        self.cols = self.cols or self.rows
        self.name = f"{self.ceiling.name}_through_{self.rows}x{self.cols}"
        self.version = cache.make_key(code=(), ceiling=self.ceiling.version, rows=self.rows,
                                      cols=self.cols, kind="area then bilinear")

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        full = np.asarray(self.ceiling.predict(run, frame), np.float32)
        grid = cv2.resize(full, (self.cols, self.rows), interpolation=cv2.INTER_AREA)
        return cv2.resize(grid, (full.shape[1], full.shape[0]), interpolation=cv2.INTER_LINEAR)


# --------------------------------------------------------------------------------------------
# the variants tried


@dataclass(frozen=True)
class Variant:
    """A row of the table of what was tried: a branch (or a Sec. 3.2 network) trained with the
    profile's settings changed by ``changes`` (keys of notebook 07's parameters, e.g.
    ``clip_stream_size``, ``model_preset``, ``model_width``, ``train_steps_per_epoch``)."""

    name: str
    builder: str = "branch"  # "branch" (one modality) or "coarse_fine"
    modality: str = "rgb"  # the branch's input (builder "branch")
    mode: str = "coarse_fine"  # the Sec. 3.2 network's mode (builder "coarse_fine")
    changes: Mapping[str, Any] = field(default_factory=dict)
    note: str = ""

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any]) -> Variant:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(spec) - known)
        if unknown or "name" not in spec:
            raise ValueError(f"a gap variant needs 'name' and may set {sorted(known)}; got "
                             f"{dict(spec)}")
        return cls(**{**spec, "changes": dict(spec.get("changes", {}))})


#: Notebook 07's parameters a variant may change (the others would not change the model).
VARIANT_KEYS = ("clip_full_size", "clip_precrop_size", "clip_stream_size", "model_preset",
                "model_width", "model_input_scale", "train_batch_size", "train_learning_rate",
                "train_steps_per_epoch", "train_epochs", "early_stopping_patience")


def variant_parameters(params: Mapping[str, Any], variant: Variant) -> dict[str, Any]:
    """``params`` (a notebook's parameters) with ``variant.changes`` applied; raises on a key
    outside :data:`VARIANT_KEYS` or a value of another type than the parameter's."""
    changed = dict(params)
    for key, value in variant.changes.items():
        if key not in VARIANT_KEYS:
            raise ValueError(f"gap variant {variant.name!r}: {key!r} is not a parameter a variant "
                             f"may change ({', '.join(VARIANT_KEYS)})")
        if key in params and type(params[key]) is not type(value) and not (
                isinstance(params[key], float) and isinstance(value, int)):
            raise ValueError(f"gap variant {variant.name!r}: {key} = {value!r} is a "
                             f"{type(value).__name__}, the parameter a {type(params[key]).__name__}")
        changed[key] = value
    return changed


def train_variant(dataset: data.Dataset, params: Mapping[str, Any], variant: Variant, *,
                  workers: int | None = None, progress: bool = True):
    """The variant's model, trained (or loaded from the model cache) through the one
    cache-or-train path (:func:`dreyeve.training.store.train_model`) with ``params`` changed by
    the variant: a branch of notebook 07's recipe (KLD on both outputs), or the Sec. 3.2 network
    of notebook 06's (MSE). Returns the :class:`~dreyeve.training.store.TrainedModel`."""
    from ... import training  # the experiments read trained models; training never reads these
    from ..notebook_models import clip_spec, train_config

    changed = variant_parameters(params, variant)
    common = {"preset": changed["model_preset"], "width": float(changed["model_width"]),
              "input_scale": float(changed["model_input_scale"])}
    if variant.builder == "branch":
        settings = {"builder": "branch", "modality": variant.modality, **common}
        modalities: tuple[str, ...] = (variant.modality,)
    elif variant.builder == "coarse_fine":
        settings = {"builder": "coarse_fine", "mode": variant.mode, **common}
        modalities = ("rgb",)
    else:
        raise ValueError(f"gap variant {variant.name!r}: builder must be branch or coarse_fine, "
                         f"got {variant.builder!r}")
    return training.store.train_model(
        f"gap_{variant.name}", dataset=dataset, spec=clip_spec(changed, modalities=modalities),
        settings=settings, config=train_config(changed, "train"), workers=workers,
        progress=progress)
