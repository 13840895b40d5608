"""The recipes of notebooks 06 (Sec. 3.2) and 07 (Sec. 3.3): which models are trained with
which settings, how they are evaluated, and the numbers behind Tables 3.6 / 3.8 and Figs. 3.14 /
3.22. The notebooks call these; the models, the loop and the cache live beside them.

* Sec. 3.2: COARSE alone and COARSE+FINE (:func:`train_sec_3_2`), MSE losses.
* Alg. 1: each branch trained alone on its modality, then the multi-branch model initialised from
  the three and fine-tuned end to end at the fine-tuning rate and batch (:func:`train_alg_1`).
* Evaluation: every model through :func:`dreyeve.evaluation.protocol.evaluate`, by a
  :class:`~dreyeve.models.ModelPredictor`.
"""

from __future__ import annotations

import math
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
from ..preprocess.clips import ClipDataset, ClipSpec, build_caches, split_samples
from .builders import parameter_count
from .coarse_fine import COARSE_FINE_MODES
from .multibranch import BRANCHES
from .predictor import ModelPredictor
from .presets import MODALITY_CHANNELS
from .store import TrainedModel, train_model
from .training import TrainConfig, collate

#: Errors of Figs. 3.14 / 3.22: pixels whose max-normalised values differ by more than this.
SPEED_ERROR_THRESHOLD = 0.10


# --------------------------------------------------------------------------------------------
# training recipes


def train_sec_3_2(dataset: data.Dataset, spec: ClipSpec, *, preset: str, width: float,
                  config: TrainConfig, input_scale: float = 1.0,
                  modes: Sequence[str] = COARSE_FINE_MODES,
                  keras_weights: str | None = None, processes: int = 1,
                  workers: int | None = None, progress: bool = True) -> dict[str, TrainedModel]:
    """COARSE and COARSE+FINE (Sec. 3.2) trained on RGB clips; name -> trained model.
    ``keras_weights``: a C3D Sports-1M ``.h5`` for the encoder (the thesis's initialisation)."""
    return {mode: train_model(mode, dataset=dataset, spec=spec,
                              settings={"builder": "coarse_fine", "mode": mode,
                                        "preset": preset, "width": width,
                                        "input_scale": input_scale},
                              config=config, keras_weights=keras_weights, processes=processes,
                              workers=workers, progress=progress)
            for mode in modes}


def train_alg_1(dataset: data.Dataset, spec: ClipSpec, *, preset: str, width: float,
                branch_config: TrainConfig, finetune_config: TrainConfig,
                input_scale: float = 1.0,
                modalities: Sequence[str] = BRANCHES, keras_weights: str | None = None,
                processes: int = 1, workers: int | None = None, progress: bool = True
                ) -> tuple[dict[str, TrainedModel], TrainedModel]:
    """Thesis Alg. 1: every branch trained alone (``branch_config``), then the multi-branch
    model built from them and fine-tuned end to end (``finetune_config``).

    ``keras_weights``: a C3D Sports-1M ``.h5`` loaded into the encoders of the branches with
    3-channel inputs (RGB and flow; the 19-channel segmentation branch starts from scratch).

    Returns: modality -> trained branch, and the fine-tuned multi-branch model.
    """
    branches = {m: train_model(f"branch_{m}", dataset=dataset, spec=spec,
                               settings={"builder": "branch", "modality": m, "preset": preset,
                                         "width": width, "input_scale": input_scale},
                               config=branch_config,
                               keras_weights=keras_weights if MODALITY_CHANNELS[m] == 3 else None,
                               processes=processes, workers=workers, progress=progress)
                for m in modalities}
    multi = train_model("multibranch", dataset=dataset, spec=spec,
                        settings={"builder": "multibranch", "preset": preset, "width": width,
                                  "modalities": list(modalities), "input_scale": input_scale},
                        config=finetune_config, init=branches, processes=processes,
                        workers=workers, progress=progress)
    return branches, multi


def predictor_for(trained: TrainedModel, dataset: data.Dataset, *, batch_size: int = 16,
                  branches: Sequence[str] | None = None, name: str | None = None,
                  threads: int = 0, workers: int | None = None) -> ModelPredictor:
    """A trained model as the evaluation harness's predictor (test split, batched).

    The clip caches of the test runs are built first when missing, in ``workers`` processes
    (None: one per core); otherwise the predictor would build them run by run in this process.
    """
    test_runs = sorted({number for number, _ in split_samples(dataset, "test", trained.spec)})
    build_caches(dataset, trained.spec, test_runs, workers=workers)
    return ModelPredictor(name=name or trained.name, model=trained.model,
                          dataset_root=dataset.root, spec=trained.spec, version=trained.key,
                          batch_size=batch_size, branches=branches, threads=threads)


def learning_curves(trained: Mapping[str, TrainedModel]) -> pd.DataFrame:
    """One row per training step of every model: ``model, step, epoch, loss, lr, val_loss``
    (``val_loss`` at epoch ends only)."""
    parts = [t.history.assign(model=name) for name, t in trained.items()]
    table = pd.concat(parts, ignore_index=True)
    return table[["model", "step", "epoch", "loss", "lr", "val_loss"]]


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


def model_statements(table: pd.DataFrame, *, model: str, baselines: Sequence[str] = (
        "gaussian", "mean_train_gt"), columns: Sequence[str] = ("cc", "kld", "cc_acting",
                                                                "kld_acting", "ig_acting"),
                     reference: pd.DataFrame | None = None,
                     reference_names: Mapping[str, str] | None = None) -> pd.DataFrame:
    """Whether ``model`` beats every baseline in each column (CC and IG: higher; KLD: lower),
    with the point estimates and the model's interval: ``claim, thesis, ours, interval,
    holds`` (``thesis``: the same comparison in ``reference``, a thesis table, where it has
    both rows; ``reference_names`` maps our row names to its)."""
    names = dict(reference_names or {})

    def thesis_pair(row: str, other: str, column: str) -> str:
        a, b = names.get(row, row), names.get(other, other)
        if reference is None or column not in reference or a not in reference.index or \
                b not in reference.index:
            return ""
        x, y = reference.at[a, column], reference.at[b, column]
        return f"{x:.2f} vs {y:.2f}" if math.isfinite(x) and math.isfinite(y) else ""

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
            rows.append({"claim": f"{model} {'above' if higher else 'below'} {base} in "
                                  f"{column}",
                         "thesis": thesis_pair(model, base, column),
                         "ours": f"{value:.3f} vs {other:.3f}",
                         "interval": f"[{lo:.3f}, {hi:.3f}]", "holds": holds})
    return pd.DataFrame(rows)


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
    """Rows of :func:`dreyeve.models.plots.prediction_grid`: per (run, frame) the roof frame,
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
    """
    from ..study.progress import progress_bar

    runs = list(runs if runs is not None else protocol_module.Protocol().select_runs(dataset))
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
    """One row of ``tab_model_efficiency.csv``: preset, params, clips_per_s, cc, kld."""
    return {"model": name, "preset": trained.settings.get("preset"),
            "width": trained.settings.get("width"),
            "params": parameter_count(trained.model), "clips_per_s": clips_per_s,
            "cc": protocol_module.test_set_mean(per_frame, "cc"),
            "kld": protocol_module.test_set_mean(per_frame, "kld")}


# --------------------------------------------------------------------------------------------
# the multi-branch model of a params profile (other notebooks: stimuli, competitors)

#: Profile keys that decide notebook 07's multi-branch model (and so its cache key).
MULTIBRANCH_PROFILE_KEYS = (
    "seed", "clip_full_size", "clip_precrop_size", "clip_stream_size", "flow_method",
    "dis_preset", "segmentation_kind", "model_preset", "model_width", "model_input_scale",
    "train_batch_size", "train_learning_rate", "train_steps_per_epoch", "train_epochs",
    "train_val_samples", "early_stopping_patience", "finetune_batch_size",
    "finetune_learning_rate", "finetune_steps_per_epoch", "finetune_epochs",
    "train_processes", "eval_batch_size")


def multibranch_from_params(dataset: data.Dataset, params: Mapping[str, Any], *,
                            progress: bool = False) -> tuple[TrainedModel, ModelPredictor]:
    """Notebook 07's multi-branch model for the profile values ``params`` (the keys of
    :data:`MULTIBRANCH_PROFILE_KEYS`): loaded from the cache when 07 trained it, trained by
    Alg. 1 otherwise; and its predictor on the test frames."""
    from ..preprocess.flow import FlowParams

    missing = [k for k in MULTIBRANCH_PROFILE_KEYS if k not in params]
    if missing:
        raise KeyError(f"the multi-branch model needs the profile keys {', '.join(missing)}")
    seed = int(params["seed"])
    spec = ClipSpec(full_size=int(params["clip_full_size"]),
                    precrop_size=int(params["clip_precrop_size"]),
                    stream_size=int(params["clip_stream_size"]),
                    flow=FlowParams(method=str(params["flow_method"]),
                                    dis_preset=str(params["dis_preset"])),
                    segmentation_source=str(params["segmentation_kind"]), seed=seed)

    def config(prefix: str, batch: str) -> TrainConfig:
        return TrainConfig(batch_size=int(params[batch]),
                           learning_rate=float(params[f"{prefix}_learning_rate"]),
                           steps_per_epoch=int(params[f"{prefix}_steps_per_epoch"]),
                           epochs=int(params[f"{prefix}_epochs"]),
                           val_samples=int(params["train_val_samples"]),
                           early_stopping_patience=int(params["early_stopping_patience"]),
                           seed=seed)

    _, multi = train_alg_1(dataset, spec, preset=str(params["model_preset"]),
                           width=float(params["model_width"]),
                           input_scale=float(params["model_input_scale"]),
                           branch_config=config("train", "train_batch_size"),
                           finetune_config=config("finetune", "finetune_batch_size"),
                           processes=int(params["train_processes"]), progress=progress)
    return multi, predictor_for(multi, dataset, name="multi_branch",
                                batch_size=int(params["eval_batch_size"]))
