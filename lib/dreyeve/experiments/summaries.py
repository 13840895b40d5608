"""What notebooks 06-08 report about the trained models (Secs. 3.2-3.3): learning curves and
training summaries, the numbers behind Tables 3.6 / 3.8 and Figs. 3.13-3.14 / 3.20 / 3.22, and
the inference rate. The models come from :mod:`dreyeve.training` (the recipes
:func:`~dreyeve.training.train_coarse_fine` and :func:`~dreyeve.training.train_multibranch`),
each evaluated through :func:`dreyeve.evaluation.protocol.evaluate` by a
:class:`~dreyeve.training.ModelPredictor`.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
import torch

from .. import data
from ..analysis import attention
from ..analysis.trajectory import run_trajectories
from ..evaluation import protocol as protocol_module
from ..models.builders import parameter_count
from ..preprocess.clips import ClipDataset, ClipSpec
from ..study import cache, statements
from ..study.pickle_codec import PICKLE_CODEC
from ..training.loop import collate
from ..training.predictor import ModelPredictor
from ..training.store import TrainedModel

#: Errors of Figs. 3.14 / 3.22: pixels whose max-normalised values differ by more than this.
SPEED_ERROR_THRESHOLD = 0.10


# --------------------------------------------------------------------------------------------
# training


def learning_curves(trained: Mapping[str, TrainedModel]) -> pd.DataFrame:
    """One row per training step of every model: ``model, step, epoch, loss, lr, val_loss``
    (``val_loss`` at epoch ends only)."""
    parts = [t.history.assign(model=name) for name, t in trained.items()]
    table = pd.concat(parts, ignore_index=True)
    return table[["model", "step", "epoch", "loss", "lr", "val_loss"]]


def validation_loss_falls(curves: pd.DataFrame) -> pd.Series:
    """Per model of :func:`learning_curves` validated at two epoch ends or more: whether its
    validation loss at the last one lies below that at the first (a sanity check that training
    moved the weights the right way on held-out clips, not that it converged; the per-step
    training loss of a few small batches is too noisy for it). Models validated once are left
    out."""
    out = {}
    for model, rows in curves.sort_values("step").groupby("model", sort=False):
        values = rows["val_loss"].dropna().to_numpy(np.float64)
        if values.size >= 2:
            out[model] = bool(values[-1] < values[0])
    return pd.Series(out, dtype=bool, name="validation_loss_falls").rename_axis("model")


def training_summary(trained: Mapping[str, TrainedModel]) -> pd.DataFrame:
    """Per model: parameters, steps, the best epoch and its validation loss, early stop, the
    steps/s of the call that trained it (NaN when served from the cache) and the cache key."""
    rows = {}
    for name, t in trained.items():
        s = t.summary
        rows[name] = {"parameters": parameter_count(t.model), "steps": s["steps"],
                      "best_epoch": s["best_epoch"], "best_val_loss": s["best_val_loss"],
                      "stopped_early": s["stopped_early"], "processes": s["world_size"],
                      "device": s["device"], "steps_per_s": s["steps_per_s_this_call"],
                      "key": t.key}
    return pd.DataFrame.from_dict(rows, orient="index").rename_axis("model")


# --------------------------------------------------------------------------------------------
# tables


def mean_sd_table(per_frame: Mapping[str, pd.DataFrame],
                  columns: Iterable[tuple[str, str]] = protocol_module.TABLE_3_6_COLUMNS,
                  ) -> pd.DataFrame:
    """Thesis Table 3.6's form: for each (metric, subset) the per-frame mean and standard
    deviation (ddof=1, as ``numpy.std(ddof=1)``) over the subset's frames; columns
    ``<metric>[_<subset>]`` and ``..._sd``."""
    rows = {}
    for name, table in per_frame.items():
        row = {}
        for metric, subset in columns:
            frames = table if subset == "test" else table[table[subset]]
            values = frames[metric].to_numpy(np.float64)
            values = values[np.isfinite(values)]
            column = metric if subset == "test" else f"{metric}_{subset}"
            row[column] = float(values.mean()) if values.size else math.nan
            row[f"{column}_sd"] = float(values.std(ddof=1)) if values.size > 1 else math.nan
        rows[name] = row
    return pd.DataFrame.from_dict(rows, orient="index")


def table_3_6(per_frame: Mapping[str, pd.DataFrame], *, n_boot: int, seed: int) -> pd.DataFrame:
    """Table 3.6 rows (baselines and models): mean, sd and the 95% bootstrap interval of CC and
    KLD (and IG) on the test frames and CC / KLD on the CC(GT, mean) < 0.3 frames."""
    cis = protocol_module.results_table(dict(per_frame), protocol_module.TABLE_3_6_COLUMNS,
                                        n_boot=n_boot, seed=seed)
    sd = mean_sd_table(per_frame)
    sd = sd[[c for c in sd.columns if c.endswith("_sd")]]
    frames = pd.Series({n: int(t["drift"].sum()) for n, t in per_frame.items()},
                       name="drift_frames")
    out = cis.join(sd).join(frames)
    out.index.name = "model"
    return out


def convergence(trained: Mapping[str, TrainedModel]) -> dict[str, tuple[bool, str]]:
    """Per model name: whether its training converged by its own rule, as a decision of
    :mod:`dreyeve.study.statements`. Converged when early stopping ended it (its validation
    loss stopped improving for the patience); a model stopped by the epoch limit may still be
    improving, and a claim about how good it is would be a claim about a training cut short."""
    out = {}
    for name, t in trained.items():
        s = t.summary
        out[name] = statements.DECIDED if bool(s["stopped_early"]) else (
            False, f"{name} stopped at the epoch limit after {int(s['steps'])} steps, its "
                   f"validation loss still improving (best epoch {int(s['best_epoch'])}): "
                   "not converged")
    return out


def model_statements(table: pd.DataFrame, *, model: str, baselines: Sequence[str] = (
        "gaussian", "mean_train_gt"), columns: Sequence[str] = ("cc", "kld", "cc_acting",
                                                                "kld_acting", "ig_acting"),
                     reference: pd.DataFrame | None = None,
                     reference_names: Mapping[str, str] | None = None,
                     converged: Mapping[str, tuple[bool, str]] | None = None) -> pd.DataFrame:
    """Whether ``model`` beats every baseline in each column (CC and IG: higher; KLD: lower),
    with the point estimates and the model's interval: ``claim, thesis, ours, interval,
    holds, decidable, reason`` (``thesis``: the same comparison in ``reference``, a thesis
    table, where it has both rows; ``reference_names`` maps our row names to its).

    Decidable where the two rows' 95% intervals are disjoint and every trained row of the two
    has converged (``converged``: :func:`convergence` of the trained rows; a row not in it is
    not trained, as a baseline; without it no trained row counts as converged).
    """
    names = dict(reference_names or {})
    trained = dict(converged or {})

    def thesis_pair(row: str, other: str, column: str) -> str:
        a, b = names.get(row, row), names.get(other, other)
        if reference is None or column not in reference or a not in reference.index or \
                b not in reference.index:
            return ""
        x, y = reference.at[a, column], reference.at[b, column]
        return f"{x:.2f} vs {y:.2f}" if math.isfinite(x) and math.isfinite(y) else ""

    def training_of(row: str) -> tuple[bool, str]:
        if converged is None:
            return False, f"whether {row} converged is not known"
        return trained.get(row, statements.DECIDED)

    rows = []
    for column in columns:
        if column not in table.columns:
            continue
        higher = not column.startswith("kld")
        value = table.at[model, column]
        lo, hi = table.at[model, f"{column}_lo"], table.at[model, f"{column}_hi"]
        for base in baselines:
            other = table.at[base, column]
            if not (math.isfinite(value) and math.isfinite(other)):
                continue  # an empty subset (no acting or drift frames) has nothing to compare
            holds = bool(value > other) if higher else bool(value < other)
            decision = statements.all_decide([
                training_of(model), *([training_of(base)] if base in trained else []),
                statements.intervals_decide((lo, hi),
                                            statements.table_interval(table, base, column),
                                            f"{model} vs {base}")])
            rows.append((f"{model} {'above' if higher else 'below'} {base} in {column}",
                         thesis_pair(model, base, column), f"{value:.3f} vs {other:.3f}",
                         f"[{lo:.3f}, {hi:.3f}]", holds, decision))
    return statements.statements_table(rows, ("claim", "thesis", "ours", "interval", "holds"))


# --------------------------------------------------------------------------------------------
# Figs. 3.13 / 3.15 / 3.20: examples


def example_test_frames(dataset: data.Dataset, n: int, *, prefer_acting: bool = True
                        ) -> list[tuple[int, int]]:
    """``n`` protocol test frames (run, frame) spread over the test runs: each from another run
    (runs evenly spaced), the middle acting frame of the run when it has one and
    ``prefer_acting``, else the run's middle evaluated frame."""
    runs = protocol_module.Protocol().select_runs(dataset)
    if not runs or n < 1:
        return []
    chosen = [runs[int(i)] for i in np.unique(np.linspace(0, len(runs) - 1, n).round())]
    out = []
    for number in chosen:
        run = dataset.run(number)
        frames = np.array(list(protocol_module.Protocol().frames(run.n_frames)))
        acting = data.subsequence_mask(run.subsequences(), run.n_frames, ("k",))[frames]
        pool = frames[acting] if prefer_acting and acting.any() else frames
        out.append((number, int(pool[len(pool) // 2])))
    return out


def example_rows(dataset: data.Dataset, frames: Sequence[tuple[int, int]],
                 predictors: Mapping[str, Any], *, size: tuple[int, int]) -> list[dict]:
    """Rows of :func:`dreyeve.experiments.plots.prediction_grid`: per (run, frame) the roof frame,
    the ground truth and each predictor's map, all at ``size`` (height, width)."""
    rows = []
    for number, frame in frames:
        run = dataset.run(number)
        d = run.design
        row = {"title": f"run {number:02d}, frame {frame}\n{d.landscape}, {d.time_of_day}, "
                        f"{d.weather}",
               "frame": run.garmin_frame(frame, size=size),
               "ground truth": run.saliency_frame(frame, size=size)}
        for name, predictor in predictors.items():
            row[name] = protocol_module.resize_map(predictor.predict(run, frame), size)
        rows.append(row)
        run.close()
    return rows


# --------------------------------------------------------------------------------------------
# Figs. 3.14 / 3.22: the mean prediction per speed range


def speed_range_maps(dataset: data.Dataset, predictor: ModelPredictor, *, size: tuple[int, int],
                     runs: Sequence[int] | None = None, edges: Sequence[float] =
                     attention.SPEED_EDGES_KMH, threshold: float = SPEED_ERROR_THRESHOLD,
                     progress: bool = False) -> tuple[np.ndarray, np.ndarray, pd.DataFrame]:
    """Mean predicted and mean ground-truth map (each frame's map sum-normalised) per speed
    range over the test frames, at ``size`` (height, width).

    Returns: predicted (R, H, W), ground truth (R, H, W) and a table per range: ``frames``,
    ``det_sigma`` of each mean map (px^4 at ``size``), and the shares of pixels with
    precision errors (max-normalised prediction above the ground truth by more than
    ``threshold``) and recall errors (below it by more than ``threshold``).

    Cached under ``data/cache/speed_ranges/``, keyed by the dataset's identity (its files'
    names, sizes and times), the predictor's name and ``version`` (its weights), ``size``,
    the runs, ``edges``, ``threshold`` and this module's code: notebooks 07 and 09 average the
    same model's maps.
    """
    runs = list(runs if runs is not None else protocol_module.Protocol().select_runs(dataset))
    size = (int(size[0]), int(size[1]))
    key = cache.make_key(code=(sys.modules[__name__],), dataset=dataset.identity()["sha256"],
                         predictor=predictor.name, version=predictor.version, size=list(size),
                         runs=[int(r) for r in runs], edges=[float(e) for e in edges],
                         threshold=float(threshold))
    n_bins = len(attention.speed_bin_names(edges))

    def check(value) -> str | None:
        if not (isinstance(value, tuple) and len(value) == 3
                and all(isinstance(v, np.ndarray) and v.shape == (n_bins, *size)
                        for v in value[:2]) and isinstance(value[2], pd.DataFrame)):
            return f"is not two ({n_bins}, {size[0]}, {size[1]}) arrays and a table"
        return None

    return cache.cached_value("speed_ranges", key,
                              lambda: _speed_range_maps(dataset, predictor, size, runs, edges,
                                                        threshold, progress),
                              codec=PICKLE_CODEC, check=check)


def _speed_range_maps(dataset: data.Dataset, predictor: ModelPredictor, size: tuple[int, int],
                      runs: list[int], edges: Sequence[float], threshold: float,
                      progress: bool) -> tuple[np.ndarray, np.ndarray, pd.DataFrame]:
    """:func:`speed_range_maps`, computed."""
    from ..study.progress import progress_bar

    speeds = run_trajectories(dataset, runs).set_index(["run", "frame"])["speed_kmh"]
    names = attention.speed_bin_names(edges)
    pred_sum = np.zeros((len(names), *size))
    gt_sum = np.zeros((len(names), *size))
    counts = np.zeros(len(names), np.int64)
    for number in progress_bar(runs, desc="speed ranges", enabled=progress):
        run = dataset.run(number)
        maps = predictor.predict_run(number)
        frames = sorted(maps)
        bins = attention.speed_bins(np.array([speeds.get((number, f), np.nan) for f in frames]),
                                    edges)
        wanted = {f: b for f, b in zip(frames, bins, strict=True) if b >= 0}
        if not wanted:
            continue
        for f, gt in run.saliency_frames(min(wanted), max(wanted) + 1, 1, size):
            if f not in wanted:
                continue
            g = attention.normalise_sum(gt)
            if not g.any():
                continue
            p = attention.normalise_sum(protocol_module.resize_map(maps[f], size))
            b = wanted[f]
            pred_sum[b] += p
            gt_sum[b] += g
            counts[b] += 1
        run.close()
    pred = pred_sum / np.maximum(counts, 1)[:, None, None]
    gt = gt_sum / np.maximum(counts, 1)[:, None, None]
    rows = []
    for b, name in enumerate(names):
        p, g = attention.normalise_max(pred[b]), attention.normalise_max(gt[b])
        rows.append({"speed_range_kmh": name, "frames": int(counts[b]),
                     "det_sigma_prediction": attention.det_sigma(pred[b]) if counts[b] else
                     math.nan,
                     "det_sigma_ground_truth": attention.det_sigma(gt[b]) if counts[b] else
                     math.nan,
                     "precision_error_share": float((p - g > threshold).mean()) if counts[b]
                     else math.nan,
                     "recall_error_share": float((g - p > threshold).mean()) if counts[b]
                     else math.nan})
    return pred, gt, pd.DataFrame(rows).set_index("speed_range_kmh")


# --------------------------------------------------------------------------------------------
# speed


def inference_rate(model: torch.nn.Module, dataset: data.Dataset, spec: ClipSpec, *,
                   batch_size: int = 16, batches: int = 4, threads: int = 0,
                   warmup: int = 1) -> float:
    """Clips per second of ``model.predict`` on test clips (the loader's time excluded), best
    of ``batches`` timed batches after ``warmup`` untimed ones."""
    clips = ClipDataset(dataset, "test", spec, augment=False)
    device = next(model.parameters()).device
    indices = np.linspace(0, len(clips) - 1, batch_size).round().astype(int).tolist()
    batch = collate(clips, indices, device)
    previous = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    model.eval()
    best = math.inf
    try:
        with torch.inference_mode():
            for i in range(warmup + batches):
                start = time.perf_counter()
                model.predict(batch)
                elapsed = time.perf_counter() - start
                if i >= warmup:
                    best = min(best, elapsed)
    finally:
        torch.set_num_threads(previous)
    return batch_size / best


def efficiency_row(name: str, trained: TrainedModel, per_frame: pd.DataFrame,
                   clips_per_s: float) -> dict[str, Any]:
    """One row of ``model_efficiency.csv``: preset, params, clips_per_s, cc, kld."""
    return {"model": name, "preset": trained.settings.get("preset"),
            "width": trained.settings.get("width"),
            "params": parameter_count(trained.model), "clips_per_s": clips_per_s,
            "cc": protocol_module.test_set_mean(per_frame, "cc"),
            "kld": protocol_module.test_set_mean(per_frame, "kld")}
