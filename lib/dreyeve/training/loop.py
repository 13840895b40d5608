"""Training of the driver-attention models: resumable, deterministic on CPU, and under
``torchrun`` / DistributedDataParallel when several processes are started.

* Adam (lr 1e-4; 1e-5 for the joint fine-tuning of Alg. 1), learning rate halved when the
  validation loss stops improving (``ReduceLROnPlateau``, factor 0.5), early stopping after
  ``early_stopping_patience`` epochs without improvement; the weights of the best validation
  epoch are the result. Mirroring and random crops come from the training split of the clip
  loader (training only).
* Batches are a pure function of (seed, epoch, position): epoch ``e`` visits
  ``numpy.random.default_rng((seed, e)).permutation`` of the training samples (cycled when an
  epoch needs more), so a resumed run sees exactly the batches an uninterrupted one does.
* A checkpoint (model, optimiser, scheduler, RNG states, step, the epoch's running loss, the
  history and the best weights so far) is written atomically every ``checkpoint_every`` steps
  and after every epoch; a run killed at any moment resumes from the last one and reaches the
  same weights as a run that was never interrupted (tests/test_models.py kills one with SIGKILL).
* Under ``torchrun`` (``WORLD_SIZE`` > 1) each process takes every ``world_size``-th sample of
  each global batch and DistributedDataParallel averages the gradients (gloo on CPU, NCCL with
  CUDA), so the loss curve matches a single process with the same global batch; rank 0 writes
  the checkpoints, every rank resumes from them. The GPU is used when one exists.

Entry point: ``python -m dreyeve.training JOB.json`` (or ``torchrun --nproc_per_node N -m
dreyeve.training JOB.json``) trains the job of :func:`job_from_json`.
"""

from __future__ import annotations

import json
import math
import os
import random
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
import torch.distributed as dist
from torch import nn
from torch.utils.data import Dataset, default_collate

from ..study.atomic import atomic_path, remove_dead_temporaries
from ..study.progress import progress_bar

#: File names inside a training directory.
CHECKPOINT_FILE = "checkpoint.pt"
HISTORY_FILE = "history.csv"


@dataclass(frozen=True)
class TrainConfig:
    """How one model (or one stage of Alg. 1) is trained. Defaults: the thesis's branch
    training (batch 16, lr 1e-4, 512 iterations per epoch, 20 epochs)."""

    batch_size: int = 16  # global batch (split over the processes under torchrun)
    learning_rate: float = 1e-4  # Adam (betas and eps as in the Adam paper)
    steps_per_epoch: int = 512
    epochs: int = 20
    plateau_patience: int = 1  # epochs without improvement before the lr is halved
    plateau_factor: float = 0.5
    early_stopping_patience: int = 4  # epochs without improvement before training stops
    val_samples: int = 256  # validation samples (evenly spaced over the split; 0: all)
    val_batch_size: int = 16
    checkpoint_every: int = 50  # steps between checkpoints (and one after every epoch)
    seed: int = 0
    threads: int = 0  # torch intra-op threads per process (0: the cores / processes)

    def __post_init__(self) -> None:
        for name in ("batch_size", "steps_per_epoch", "epochs", "checkpoint_every",
                     "val_batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be at least 1, got "
                                 f"{getattr(self, name)}")
        if not self.learning_rate > 0:
            raise ValueError(f"TrainConfig.learning_rate must be positive, got "
                             f"{self.learning_rate}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


# --------------------------------------------------------------------------------------------
# processes and devices


@dataclass(frozen=True)
class World:
    """This process's place among the training processes."""

    rank: int = 0
    size: int = 1
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.size > 1


def pick_device(local_rank: int = 0) -> torch.device:
    """The GPU of this process when CUDA is available, else the CPU."""
    if torch.cuda.is_available():
        return torch.device("cuda", local_rank % torch.cuda.device_count())
    return torch.device("cpu")


def init_world() -> World:
    """The process group from torchrun's environment (``WORLD_SIZE``, ``RANK``,
    ``LOCAL_RANK``), initialised once; a single process otherwise."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    device = pick_device(int(os.environ.get("LOCAL_RANK", "0")))
    if size > 1 and not dist.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend=backend)
    return World(rank=rank, size=size, device=device)


def set_threads(config: TrainConfig, world: World) -> int:
    """Set torch's intra-op threads (``config.threads``, default the cores shared out)."""
    threads = config.threads or max(1, (os.cpu_count() or 1) // world.size)
    torch.set_num_threads(threads)
    return threads


# --------------------------------------------------------------------------------------------
# batches


def epoch_order(n_samples: int, needed: int, seed: int, epoch: int) -> np.ndarray:
    """The ``needed`` sample indices an epoch visits: permutations drawn from
    ``default_rng((seed, epoch))``, concatenated until there are enough."""
    rng = np.random.default_rng((seed, epoch))
    parts, have = [], 0
    while have < needed:
        parts.append(rng.permutation(n_samples))
        have += n_samples
    return np.concatenate(parts)[:needed]


def collate(dataset: Dataset, indices: Sequence[int], device: torch.device) -> dict[str, Any]:
    """The samples ``indices`` of ``dataset`` stacked into one batch, tensors on ``device``."""
    return collate_samples([dataset[int(i)] for i in indices], device)


def collate_samples(samples: Sequence[Mapping[str, Any]], device: torch.device) -> dict[str, Any]:
    """Sample dicts stacked into one batch, tensors on ``device``."""
    batch = default_collate(list(samples))
    return {k: v.to(device, non_blocking=True) if torch.is_tensor(v) else v
            for k, v in batch.items()}


def validation_indices(n_samples: int, wanted: int) -> np.ndarray:
    """``wanted`` indices evenly spaced over ``n_samples`` (all when ``wanted`` is 0)."""
    if wanted <= 0 or wanted >= n_samples:
        return np.arange(n_samples)
    return np.unique(np.linspace(0, n_samples - 1, wanted).round().astype(np.int64))


# --------------------------------------------------------------------------------------------
# checkpoints


def _rng_state() -> dict[str, Any]:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
            "python": random.getstate()}


def _set_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def save_checkpoint(path: Path, state: Mapping[str, Any]) -> None:
    """``torch.save`` to a temporary name in the same folder, fsync, then rename
    (:func:`dreyeve.study.atomic.atomic_path`)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        torch.save(dict(state), handle)
        handle.flush()
        os.fsync(handle.fileno())


def load_checkpoint(path: Path) -> dict[str, Any] | None:
    """The checkpoint at ``path`` (None when absent); temporaries of dead writers removed."""
    remove_dead_temporaries(path)
    if not path.is_file():
        return None
    return torch.load(path, map_location="cpu", weights_only=False)


def _cpu_state(module: nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().to("cpu", copy=True) for k, v in module.state_dict().items()}


# --------------------------------------------------------------------------------------------
# the loop


@dataclass
class TrainResult:
    """What :func:`fit` returns: the best weights, the history (one row per step, with the
    validation loss on epoch ends) and a summary."""

    state_dict: dict[str, torch.Tensor]
    history: pd.DataFrame
    summary: dict[str, Any]


def _unwrap(model: nn.Module) -> nn.Module:
    return model.module if isinstance(model, nn.parallel.DistributedDataParallel) else model


def _validate(model: nn.Module, loss_of: Callable, val_set: Dataset, indices: np.ndarray,
              config: TrainConfig, world: World) -> float:
    model.eval()
    mine = indices[world.rank::world.size]
    total = torch.zeros(2, dtype=torch.float64)
    with torch.inference_mode():
        for start in range(0, len(mine), config.val_batch_size):
            part = mine[start:start + config.val_batch_size]
            batch = collate(val_set, part, world.device)
            outputs = _unwrap(model)(batch, crop=True)
            total[0] += float(loss_of(outputs, batch)) * len(part)
            total[1] += len(part)
    if world.distributed:
        dist.all_reduce(total)
    model.train()
    return float(total[0] / max(total[1], 1))


def _seed(seed: int) -> None:
    """Seed torch, numpy's global generator and Python's ``random`` (a fit's first step)."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def _optimiser(model: nn.Module, config: TrainConfig
               ) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.ReduceLROnPlateau]:
    """Adam at ``config.learning_rate`` and the plateau schedule that halves it."""
    optimiser = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
        optimiser, mode="min", factor=config.plateau_factor, patience=config.plateau_patience)
    return optimiser, scheduler


def _local_batch(config: TrainConfig, world: World) -> int:
    """Samples per process of each global batch (the global batch must divide evenly)."""
    if config.batch_size % world.size:
        raise ValueError(f"the global batch ({config.batch_size}) must divide among "
                         f"{world.size} processes")
    return config.batch_size // world.size


def _fresh_state() -> dict[str, Any]:
    """The loop's state before its first step (what a checkpoint stores besides the weights,
    the optimiser, the scheduler and the RNGs)."""
    return {"step": 0, "epoch_loss_sum": 0.0, "best_val": math.inf, "best_state": None,
            "best_epoch": -1, "bad_epochs": 0, "history": [], "stopped_early": False,
            "done": False}


def _resume(ckpt_path: Path, model: nn.Module, optimiser: torch.optim.Optimizer,
            scheduler: Any, state: dict[str, Any]) -> None:
    """Load the checkpoint at ``ckpt_path`` (when there is one) into the model, the optimiser,
    the scheduler, the RNGs and ``state``."""
    stored = load_checkpoint(ckpt_path)
    if stored is None:
        return
    _unwrap(model).load_state_dict(stored["model"])
    optimiser.load_state_dict(stored["optimiser"])
    scheduler.load_state_dict(stored["scheduler"])
    _set_rng_state(stored["rng"])
    state.update({k: stored[k] for k in state})


def _train_step(model: nn.Module, loss_of: Callable, optimiser: torch.optim.Optimizer,
                train_set: Dataset, config: TrainConfig, world: World, local_batch: int,
                state: dict[str, Any], desc: str) -> dict[str, Any]:
    """One optimiser step on this process's share of the global batch of ``state["step"]``
    (module docstring: batches are a pure function of seed, epoch and position); returns the
    step's history row (``val_loss`` NaN until :func:`_end_epoch`)."""
    epoch, position = divmod(state["step"], config.steps_per_epoch)
    train_set.set_epoch(epoch)
    order = epoch_order(len(train_set), config.steps_per_epoch * config.batch_size,
                        config.seed, epoch)
    global_batch = order[position * config.batch_size:(position + 1) * config.batch_size]
    mine = global_batch[world.rank::world.size][:local_batch]
    batch = collate(train_set, mine, world.device)
    optimiser.zero_grad(set_to_none=True)
    outputs = model(batch, crop=True)
    value = loss_of(outputs, batch)
    if not torch.isfinite(value):
        raise FloatingPointError(f"{desc}: the loss is {float(value)} at step {state['step']}")
    value.backward()
    optimiser.step()
    reported = value.detach().to("cpu", torch.float64)
    if world.distributed:
        dist.all_reduce(reported)
        reported /= world.size
    state["step"] += 1
    state["epoch_loss_sum"] += float(reported)
    return {"step": state["step"], "epoch": epoch, "loss": float(reported),
            "lr": optimiser.param_groups[0]["lr"], "val_loss": float("nan")}


def _end_epoch(model: nn.Module, loss_of: Callable, scheduler: Any, val_set: Dataset | None,
               val_indices: np.ndarray | None, config: TrainConfig, world: World,
               state: dict[str, Any], row: dict[str, Any]) -> None:
    """An epoch's end: the validation loss (the epoch's mean training loss without a
    validation set) into ``row``, the plateau schedule, the best weights so far and early
    stopping."""
    train_mean = state["epoch_loss_sum"] / config.steps_per_epoch
    signal = (_validate(model, loss_of, val_set, val_indices, config, world)
              if val_set is not None else train_mean)
    row["val_loss"] = signal
    scheduler.step(signal)
    state["epoch_loss_sum"] = 0.0
    if signal < state["best_val"]:
        state.update(best_val=signal, best_epoch=row["epoch"], bad_epochs=0,
                     best_state=_cpu_state(_unwrap(model)))
    else:
        state["bad_epochs"] += 1
        if state["bad_epochs"] >= config.early_stopping_patience:
            state.update(stopped_early=True, done=True)


def _result(model: nn.Module, state: dict[str, Any], world: World, threads: int,
            steps_run: int, elapsed: float) -> TrainResult:
    """The best weights (the last ones when no epoch finished), the history and the summary."""
    final = state["best_state"] if state["best_state"] is not None else _cpu_state(_unwrap(model))
    summary = {"steps": state["step"], "best_epoch": state["best_epoch"],
               "best_val_loss": state["best_val"], "stopped_early": state["stopped_early"],
               "finished": bool(state["done"]), "world_size": world.size,
               "device": str(world.device), "threads": threads,
               "steps_per_s_this_call": steps_run / elapsed if elapsed > 0 else float("nan")}
    history = pd.DataFrame(state["history"], columns=["step", "epoch", "loss", "lr", "val_loss"])
    return TrainResult(state_dict=final, history=history, summary=summary)


def fit(model: nn.Module, train_set: Dataset, val_set: Dataset | None, config: TrainConfig,
        workdir: str | os.PathLike[str], *, loss: Callable | None = None,
        progress: bool = True, desc: str = "training",
        stop_after_steps: int | None = None) -> TrainResult:
    """Train ``model`` on ``train_set`` (a :class:`dreyeve.preprocess.clips.ClipDataset`-like
    dataset with ``set_epoch``), resuming from ``workdir/checkpoint.pt`` when it exists.

    Args:
        model: a module with ``forward(batch, crop=...)`` -> outputs and ``loss(outputs,
            batch)`` (or pass ``loss``).
        val_set: validation samples (the plateau and early-stopping signal); None: the training
            loss of each epoch stands in.
        workdir: where the checkpoint and the history go (rank 0 writes them).
        stop_after_steps: return after this many steps in total, with a checkpoint of that step
            for a later call (used by tests; the result is then not final).
    Returns:
        The best epoch's weights (the last ones when no epoch finished), the per-step history
        ``step, epoch, loss, lr, val_loss`` and a summary.
    """
    world = init_world()
    threads = set_threads(config, world)
    ckpt_path = Path(workdir) / CHECKPOINT_FILE
    _seed(config.seed)
    model = model.to(world.device)
    loss_of = loss or _unwrap(model).loss
    optimiser, scheduler = _optimiser(model, config)
    local_batch = _local_batch(config, world)
    total_steps = config.steps_per_epoch * config.epochs
    state = _fresh_state()
    _resume(ckpt_path, model, optimiser, scheduler, state)
    resumed_at = state["step"]
    if world.distributed:
        model = nn.parallel.DistributedDataParallel(model)
    val_indices = (validation_indices(len(val_set), config.val_samples)
                   if val_set is not None else None)

    def checkpoint() -> None:
        if world.is_main:
            save_checkpoint(ckpt_path, {"model": _cpu_state(_unwrap(model)),
                                        "optimiser": optimiser.state_dict(),
                                        "scheduler": scheduler.state_dict(),
                                        "rng": _rng_state(), "config": config.as_dict(),
                                        **state})
        if world.distributed:
            dist.barrier()

    model.train()
    bar = progress_bar(total=total_steps, desc=desc, enabled=progress and world.is_main,
                       initial=state["step"])
    started = time.perf_counter()
    try:
        while not state["done"] and state["step"] < total_steps:
            row = _train_step(model, loss_of, optimiser, train_set, config, world, local_batch,
                              state, desc)
            epoch_end = state["step"] % config.steps_per_epoch == 0
            if epoch_end:
                _end_epoch(model, loss_of, scheduler, val_set, val_indices, config, world,
                           state, row)
            state["history"].append(row)
            bar.update()
            bar.set_postfix(loss=f"{row['loss']:.4f}", lr=f"{row['lr']:.1e}", refresh=False)
            on_schedule = epoch_end or state["step"] % config.checkpoint_every == 0
            if on_schedule:
                checkpoint()
            if stop_after_steps is not None and state["step"] >= stop_after_steps:
                if not on_schedule:
                    checkpoint()
                break
        else:
            state["done"] = True
            checkpoint()
    finally:
        bar.close()
    return _result(model, state, world, threads, state["step"] - resumed_at,
                   time.perf_counter() - started)


# --------------------------------------------------------------------------------------------
# jobs: a JSON description of a whole training, for subprocesses and torchrun


def job_from_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a job: ``{"dataset": root, "clips": ClipSpec fields, "model": builder kwargs with
    "builder", "train": TrainConfig fields, "workdir": folder, "output": weights file,
    "init": optional weights file}``."""
    with open(path) as handle:
        return json.load(handle)


def run_job(job: Mapping[str, Any], *, progress: bool = True) -> TrainResult:
    """Train the model a job describes; rank 0 writes ``job["output"]`` (state dict, history
    and summary, atomically) when training finishes."""
    from ..models.builders import build_model
    from ..preprocess.clips import ClipDataset, ClipSpec
    from ..preprocess.flow import FlowParams

    clips = dict(job["clips"])
    if "flow" in clips and isinstance(clips["flow"], dict):
        clips["flow"] = FlowParams(**clips["flow"])
    if "modalities" in clips:
        clips["modalities"] = tuple(clips["modalities"])
    spec = ClipSpec(**clips)
    config = TrainConfig(**job["train"])
    torch.manual_seed(config.seed)  # the initial weights follow the seed too
    model = build_model(**job["model"])
    if job.get("init"):
        model.load_state_dict(torch.load(job["init"], map_location="cpu",
                                         weights_only=False)["state_dict"])
    train_set = ClipDataset(job["dataset"], "train", spec, build=False)
    val_set = ClipDataset(job["dataset"], "val", spec, build=False)
    result = fit(model, train_set, val_set if len(val_set) else None, config, job["workdir"],
                 progress=progress, desc=job.get("desc", "training"),
                 stop_after_steps=job.get("stop_after_steps"))
    world = init_world()
    if world.is_main and job.get("output") and result.summary["finished"]:
        save_checkpoint(Path(job["output"]), {"state_dict": result.state_dict,
                                              "history": result.history.to_dict("list"),
                                              "summary": result.summary})
    if world.distributed:
        dist.barrier()
    return result


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if len(argv) != 1:
        print("usage: python -m dreyeve.training JOB.json", file=sys.stderr)
        return 2
    run_job(job_from_json(argv[0]), progress=sys.stderr.isatty())
    if dist.is_initialized():
        dist.destroy_process_group()
    return 0

