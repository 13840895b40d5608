"""The recipes of notebooks 06 (Sec. 3.2) and 07 (Sec. 3.3, Alg. 1): which models are trained
with which settings (each through the one cache-or-train path, :func:`.store.train_model`), and a
trained model as the evaluation's predictor.

* :func:`train_coarse_fine` (thesis Sec. 3.2): COARSE alone and COARSE+FINE, MSE losses.
* :func:`train_multibranch` (thesis Alg. 1): each branch trained alone on its modality, then the
  multi-branch model initialised from the three and fine-tuned end to end at the fine-tuning rate
  and batch.
"""

from __future__ import annotations

from collections.abc import Sequence

from .. import data
from ..models.coarse_fine import COARSE_FINE_MODES
from ..models.multibranch import BRANCHES
from ..models.presets import MODALITY_CHANNELS
from ..preprocess.clips import ClipSpec, build_caches, split_samples
from .loop import TrainConfig
from .predictor import ModelPredictor
from .store import TrainedModel, train_model

# --------------------------------------------------------------------------------------------
# training recipes


def train_coarse_fine(dataset: data.Dataset, spec: ClipSpec, *, preset: str, width: float,
                      config: TrainConfig, input_scale: float = 1.0,
                      modes: Sequence[str] = COARSE_FINE_MODES,
                      keras_weights: str | None = None, processes: int = 1,
                      workers: int | None = None, progress: bool = True
                      ) -> dict[str, TrainedModel]:
    """Thesis Sec. 3.2: COARSE and COARSE+FINE trained on RGB clips (MSE losses); mode ->
    trained model. ``keras_weights``: a C3D Sports-1M ``.h5`` for the encoder (the thesis's initialisation)."""
    return {mode: train_model(mode, dataset=dataset, spec=spec,
                              settings={"builder": "coarse_fine", "mode": mode,
                                        "preset": preset, "width": width,
                                        "input_scale": input_scale},
                              config=config, keras_weights=keras_weights, processes=processes,
                              workers=workers, progress=progress)
            for mode in modes}


def train_multibranch(dataset: data.Dataset, spec: ClipSpec, *, preset: str, width: float,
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
