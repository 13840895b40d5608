"""Trained weights cached under ``data/cache/models/``, keyed by the data, the settings and the
code, so a second ``make reproduce`` does not train again; an interrupted training resumes from
its checkpoint in the same folder.

The key covers the dataset's identity (:meth:`dreyeve.data.Dataset.identity`), the clip spec,
the model's builder settings, the training config, the initial weights' key (fine-tuning) and
the code of the models, of the training loop and of the clip loader (recursively: see
:func:`dreyeve.study.cache.make_key`).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import pandas as pd
import torch
from torch import nn
from torch.utils.data import Dataset as TorchDataset

from .. import data
from ..models import builders
from ..preprocess import clips as clips_module
from ..preprocess.clips import ClipDataset, ClipSpec, build_caches
from ..study import cache
from ..study.atomic import file_sha256
from . import loop
from .loop import TrainConfig, fit, save_checkpoint

#: Cache kind (folder under ``data/cache/``) of the trained models.
MODEL_CACHE_KIND = "models"
#: The weights file inside a model's folder.
WEIGHTS_FILE = "weights.pt"


@dataclass
class TrainedModel:
    """A model with its trained weights, the key they are stored under and how they were made."""

    name: str
    model: nn.Module
    key: str
    history: pd.DataFrame
    summary: dict[str, Any]
    settings: dict[str, Any]
    spec: ClipSpec
    folder: Path

    @property
    def version(self) -> str:
        return self.key


def model_spec(spec: ClipSpec, model: nn.Module) -> ClipSpec:
    """``spec`` serving only the modalities ``model`` reads."""
    return dataclasses.replace(spec, modalities=tuple(model.modalities))


def model_key(dataset: data.Dataset, spec: ClipSpec, settings: dict[str, Any],
              config: TrainConfig, init: TrainedModel | dict[str, TrainedModel] | None,
              keras_weights: str | None = None, code: Sequence[ModuleType] = ()) -> str:
    """The cache key of a trained model: the dataset's identity, the clip spec, the builder
    ``settings``, the config, the initial weights' keys, torch's version, the Keras file's
    SHA-256 and the code of the networks, the loop, the clip loader and ``code`` (a
    competitor's module), recursively."""
    if isinstance(init, TrainedModel):
        init_key: Any = init.key
    elif isinstance(init, dict):
        init_key = {k: v.key for k, v in sorted(init.items())}
    else:
        init_key = None
    return cache.make_key(code=(builders, loop, clips_module, *code), dataset=dataset.identity(),
                          clips=spec.as_dict(), model=settings, train=config.as_dict(),
                          init=init_key, torch=torch.__version__,
                          keras=file_sha256(keras_weights) if keras_weights else None)


def load_stored(path: Path) -> dict[str, Any] | None:
    """A stored training result (``state_dict``, ``history``, ``summary``), or None when the file
    is missing or unreadable (an unreadable one is removed, with a warning, and trained again)."""
    if not path.is_file():
        return None
    try:
        stored = torch.load(path, map_location="cpu", weights_only=False)
        if not {"state_dict", "history", "summary"} <= set(stored):
            raise ValueError("missing entries")
        return stored
    except Exception as exc:  # noqa: BLE001 - any unreadable file is rebuilt
        import warnings

        warnings.warn(f"{path}: trained weights cannot be read ({exc}); training again",
                      cache.CacheWarning, stacklevel=3)
        path.unlink(missing_ok=True)
        return None


def initial_state(model: nn.Module, init: TrainedModel | dict[str, TrainedModel] | None) -> None:
    """Load ``init`` into ``model``: the weights of one trained model, or (multi-branch
    fine-tuning, Alg. 1) a dict branch name -> trained branch."""
    if init is None:
        return
    if isinstance(init, TrainedModel):
        model.load_state_dict(init.model.state_dict())
        return
    for name, branch in init.items():
        model.branches[name].load_state_dict(branch.model.state_dict())


def train_model(name: str, *, dataset: data.Dataset, spec: ClipSpec, settings: dict[str, Any],
                config: TrainConfig, init: TrainedModel | dict[str, TrainedModel] | None = None,
                keras_weights: str | None = None, create: Callable[[], nn.Module] | None = None,
                wrap: Callable[[ClipDataset], TorchDataset] | None = None,
                code: Sequence[ModuleType] = (), processes: int = 1, workers: int | None = 1,
                progress: bool = True) -> TrainedModel:
    """The one cache-or-train path of every trained model (the networks of
    :mod:`dreyeve.models` and the competitors): the model trained by ``config`` on
    ``dataset``'s training split (validation: the val split), served from
    ``data/cache/models/<name>-<key>/`` when trained before with the same key
    (:func:`model_key`), resumed from its checkpoint when a previous training was cut off.

    Args:
        settings: the model's settings, in the key; ``builders.build_model(**settings)`` builds
            it unless ``create`` does.
        init: weights to start from (fine-tuning); a dict of branches for the multi-branch model.
        keras_weights: an original Keras 1 ``.h5`` file (the released DR(eye)VE weights or C3D
            Sports-1M) loaded over the initial weights (:func:`load_keras_weights`; its content
            enters the key).
        create: builds the untrained model instead of the builders (a competitor); called after
            ``torch.manual_seed(config.seed)``, as the builders are.
        wrap: turns a split's :class:`ClipDataset` into the samples the model trains on
            (default: the clips themselves; a competitor's sequences of clips).
        code: modules whose source enters the key besides the networks, the loop and the
            clip loader (a competitor's module).
        processes: training processes (``torchrun``, DistributedDataParallel); 1 trains here
            (only models of the builders train under torchrun).
        workers: processes that build missing clip caches.
    """
    if processes > 1 and (create is not None or wrap is not None):
        raise ValueError(f"{name}: only models of dreyeve.models.builders train under torchrun")
    torch.manual_seed(config.seed)  # the initial weights follow the seed too
    model = create() if create is not None else builders.build_model(**settings)
    spec = model_spec(spec, model)
    key = model_key(dataset, spec, settings, config, init, keras_weights, code)
    folder = cache.cache_root() / MODEL_CACHE_KIND / f"{name}-{key}"
    weights = folder / WEIGHTS_FILE
    stored = load_stored(weights)
    if stored is None:
        build_caches(dataset, spec, [n for n in dataset.runs
                                     if dataset.run(n).design.split == "train"],
                     workers=workers, progress=progress)
        initial_state(model, init)
        if keras_weights:
            from ..models.keras_weights import load_keras_weights

            load_keras_weights(model, keras_weights)
        if processes > 1:
            stored = _train_under_torchrun(name, dataset, spec, settings, config, model,
                                           folder, processes)
        else:
            wrap = wrap or (lambda clips: clips)
            train_set = wrap(ClipDataset(dataset, "train", spec, build=False))
            val_clips = ClipDataset(dataset, "val", spec, build=False)
            val_set = wrap(val_clips) if len(val_clips) else None
            result = fit(model, train_set, val_set, config, folder, progress=progress,
                         desc=f"training {name}")
            stored = {"state_dict": result.state_dict,
                      "history": result.history.to_dict("list"), "summary": result.summary}
            save_checkpoint(weights, stored)
    model.load_state_dict(stored["state_dict"])
    model.eval()
    return TrainedModel(name=name, model=model, key=key,
                        history=pd.DataFrame(stored["history"]), summary=stored["summary"],
                        settings=settings, spec=spec, folder=folder)


def _train_under_torchrun(name: str, dataset: data.Dataset, spec: ClipSpec,
                          settings: dict[str, Any], config: TrainConfig, model: nn.Module,
                          folder: Path, processes: int) -> dict[str, Any]:
    folder.mkdir(parents=True, exist_ok=True)
    init_path = folder / "init.pt"
    save_checkpoint(init_path, {"state_dict": model.state_dict()})
    job = {"dataset": str(dataset.root), "clips": json.loads(json.dumps(spec.as_dict())),
           "model": settings, "train": config.as_dict(), "workdir": str(folder),
           "output": str(folder / WEIGHTS_FILE), "init": str(init_path),
           "desc": f"training {name}"}
    with tempfile.NamedTemporaryFile("w", suffix=".json", dir=folder, delete=False) as handle:
        json.dump(job, handle)
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               f"--nproc_per_node={processes}", "-m", "dreyeve.training", handle.name]
    subprocess.run(command, check=True)
    Path(handle.name).unlink(missing_ok=True)
    stored = load_stored(folder / WEIGHTS_FILE)
    if stored is None:
        raise RuntimeError(f"torchrun finished without writing {folder / WEIGHTS_FILE}")
    return stored
