"""An earlier notebook's trained models, loaded by the notebook's name instead of copying its
cells: ``load_models("07_multibranch", profile=profile, dataset=dataset)``.

The call resolves the parameters the runner gives that notebook under ``profile``
(:func:`notebook_parameters`: the notebook's own defaults, overridden by ``params/<profile>.yaml``
and ``params/<profile>/<notebook>.yaml``, restricted to the keys it declares) and calls the same
recipes with them, so the models come from the model cache under the very keys the training
notebook used (nothing trains again when it ran; they train here when it did not). A notebook
opened interactively has ``profile = "default"``, whose values are its defaults.

Notebooks whose models can be loaded (:data:`RECIPES`):

* ``06_coarse_fine``: ``coarse`` and ``coarse_fine`` (Sec. 3.2) on RGB clips;
* ``07_multibranch``: ``branch_rgb``, ``branch_flow``, ``branch_seg``, ``multibranch`` (Alg. 1,
  the profile's preset) and ``coarse_fine``, the Sec. 3.2 model trained on the same clips with
  the branches' settings (Table 3.8's ``palazzi_2017``); not the fast preset of its efficiency
  table;
* ``08_competitors_and_ablation``: the models of the notebook its ``models_from`` names (07),
  and the competitors ``mlnet`` and ``rmdn`` (:func:`train_competitors`).

The keys of each notebook that decide its models (:data:`MODEL_KEYS`) are the parameters its
training cells read; ``tests/test_ablation.py`` checks that every such parameter is carried.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .. import data, paths
from ..competitors import bottom_up, mlnet, rmdn
from ..preprocess.clips import ClipSpec
from ..preprocess.flow import FlowParams
from ..study import profiles
from ..training.loop import TrainConfig
from ..training.predictor import ModelPredictor
from ..training.recipes import predictor_for, train_coarse_fine, train_multibranch
from ..training.store import TrainedModel

#: Parameters of notebook 06 that decide its models (the clip spec, the architecture, the
#: training settings, the initial weights) and how they train (``train_processes``).
COARSE_FINE_KEYS = (
    "seed", "clip_full_size", "clip_precrop_size", "clip_stream_size", "flow_method",
    "dis_preset", "segmentation_kind", "model_preset", "model_width", "model_input_scale",
    "train_batch_size", "train_learning_rate", "train_steps_per_epoch", "train_epochs",
    "train_val_samples", "early_stopping_patience", "train_processes", "keras_weights")
#: Parameters of notebook 07 that decide its models: notebook 06's and the fine-tuning's.
MULTIBRANCH_KEYS = (*COARSE_FINE_KEYS, "finetune_batch_size", "finetune_learning_rate",
                    "finetune_steps_per_epoch", "finetune_epochs")
#: Parameters of notebook 08 that decide its competitors (besides the models it loads).
COMPETITOR_KEYS = ("models_from", "mlnet_width", "rmdn_width", "rmdn_steps", "rmdn_batch_size",
                   "rmdn_stride")
#: Notebook -> the parameters that decide its models.
MODEL_KEYS: dict[str, tuple[str, ...]] = {
    "06_coarse_fine": COARSE_FINE_KEYS,
    "07_multibranch": MULTIBRANCH_KEYS,
    "08_competitors_and_ablation": COMPETITOR_KEYS,
}


# --------------------------------------------------------------------------------------------
# a notebook's parameters and the settings they make


def notebook_parameters(notebook: str, profile: str) -> dict[str, Any]:
    """The parameter values the runner gives ``notebook`` (its stem, ``07_multibranch``) under
    ``profile``: the notebook's declared defaults, overridden by the profile's keys and the
    per-notebook overrides, restricted to the keys the notebook declares
    (:func:`dreyeve.study.runner.plan_run`'s rule).

    Raises:
        FileNotFoundError: no such notebook; ProfileError: no such profile.
    """
    from ..study import runner

    path = paths.NOTEBOOKS_DIR / f"{notebook}.ipynb"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such notebook")
    declared = runner.declared_parameters(path)
    values = {name: ast.literal_eval(info["default"]) for name, info in declared.items()}
    _, overrides = profiles.load_overrides(profile, notebook)
    merged = {**profiles.load_profile(profile), **overrides}
    values.update({k: v for k, v in merged.items() if k in declared})
    return values


def clip_spec(params: Mapping[str, Any], *, modalities: tuple[str, ...] | None = None
              ) -> ClipSpec:
    """The clip spec of notebooks 06-07's parameters (``clip_*``, ``flow_method``,
    ``dis_preset``, ``segmentation_kind``, ``seed``); ``modalities`` None: every modality."""
    extra = {} if modalities is None else {"modalities": tuple(modalities)}
    return ClipSpec(full_size=params["clip_full_size"], precrop_size=params["clip_precrop_size"],
                    stream_size=params["clip_stream_size"],
                    flow=FlowParams(method=params["flow_method"], dis_preset=params["dis_preset"]),
                    segmentation_source=params["segmentation_kind"], seed=params["seed"],
                    **extra)


def train_config(params: Mapping[str, Any], stage: str = "train") -> TrainConfig:
    """The training config of notebooks 06-07's parameters: ``stage`` ``train`` (a branch,
    COARSE, COARSE+FINE: the ``train_*`` keys) or ``finetune`` (Alg. 1's end-to-end fine-tuning:
    the ``finetune_*`` keys); validation samples, early stopping and the seed are shared.
    Values are passed as the notebook receives them (no conversion), so the keys match its own."""
    if stage not in ("train", "finetune"):
        raise ValueError(f"stage must be train or finetune, got {stage!r}")
    return TrainConfig(batch_size=params[f"{stage}_batch_size"],
                       learning_rate=params[f"{stage}_learning_rate"],
                       steps_per_epoch=params[f"{stage}_steps_per_epoch"],
                       epochs=params[f"{stage}_epochs"], val_samples=params["train_val_samples"],
                       early_stopping_patience=params["early_stopping_patience"],
                       seed=params["seed"])


# --------------------------------------------------------------------------------------------
# the models of a notebook


@dataclass(frozen=True)
class NotebookModels:
    """The trained models of one notebook, as ``profile`` ran it.

    Attributes:
        notebook, profile: whose models these are.
        params: the notebook's resolved parameters (:func:`notebook_parameters`).
        spec: the clip spec its models were trained on (every modality the notebook's spec
            serves; each model's own spec is ``models[name].spec``).
        branch_config: the config of its single-stage trainings (``train_*`` keys).
        finetune_config: Alg. 1's fine-tuning config (None for notebook 06).
        models: name -> trained model (module docstring).
    """

    notebook: str
    profile: str
    params: dict[str, Any]
    spec: ClipSpec
    branch_config: TrainConfig
    finetune_config: TrainConfig | None
    models: dict[str, TrainedModel] = field(default_factory=dict)

    def __getitem__(self, name: str) -> TrainedModel:
        if name not in self.models:
            raise KeyError(f"{self.notebook} has no model {name!r} (it has: "
                           f"{', '.join(self.models)})")
        return self.models[name]

    def predictor(self, name: str, dataset: data.Dataset, *, table_name: str | None = None,
                  batch_size: int | None = None) -> ModelPredictor:
        """Model ``name`` as the evaluation's predictor (named ``table_name``, default the
        model's name), batches of ``batch_size`` (default: the notebook's ``eval_batch_size``)."""
        size = batch_size if batch_size is not None else int(self.params["eval_batch_size"])
        return predictor_for(self[name], dataset, name=table_name, batch_size=size)


def _models_of_06(dataset: data.Dataset, params: Mapping[str, Any], profile: str,
                  progress: bool) -> NotebookModels:
    spec = clip_spec(params, modalities=("rgb",))
    config = train_config(params)
    trained = train_coarse_fine(dataset, spec, preset=params["model_preset"],
                                width=params["model_width"],
                                input_scale=params["model_input_scale"], config=config,
                                processes=params["train_processes"],
                                keras_weights=params["keras_weights"] or None, progress=progress)
    return NotebookModels("06_coarse_fine", profile, dict(params), spec, config, None, trained)


def _models_of_07(dataset: data.Dataset, params: Mapping[str, Any], profile: str,
                  progress: bool) -> NotebookModels:
    spec = clip_spec(params)
    branch_config, finetune_config = train_config(params), train_config(params, "finetune")
    preset, width = params["model_preset"], params["model_width"]
    input_scale = params["model_input_scale"]
    keras_weights = params["keras_weights"] or None
    processes = params["train_processes"]
    branches, multibranch = train_multibranch(
        dataset, spec, preset=preset, width=width, input_scale=input_scale,
        branch_config=branch_config, finetune_config=finetune_config,
        keras_weights=keras_weights, processes=processes, progress=progress)
    coarse_fine = train_coarse_fine(dataset, spec, preset=preset, width=width,
                                    input_scale=input_scale, config=branch_config,
                                    modes=("coarse_fine",), keras_weights=keras_weights,
                                    processes=processes, progress=progress)["coarse_fine"]
    trained = {f"branch_{m}": t for m, t in branches.items()} | {
        "multibranch": multibranch, "coarse_fine": coarse_fine}
    return NotebookModels("07_multibranch", profile, dict(params), spec, branch_config,
                          finetune_config, trained)


def train_competitors(dataset: data.Dataset, earlier: NotebookModels, *, mlnet_width: float,
                      rmdn_width: float, rmdn_steps: int, rmdn_batch_size: int,
                      rmdn_stride: int, progress: bool = False) -> dict[str, TrainedModel]:
    """Notebook 08's competitors, trained (cached) on ``earlier``'s clips with its branches'
    config, input scale and preset (notebook 07's): ``mlnet`` and ``rmdn``."""
    scale = earlier.params["model_input_scale"]
    return {
        "mlnet": mlnet.train_mlnet(dataset, earlier.spec, width=mlnet_width,
                                   config=earlier.branch_config, input_scale=scale,
                                   progress=progress),
        "rmdn": rmdn.train_rmdn(dataset, earlier.spec, preset=earlier.params["model_preset"],
                                width=rmdn_width, config=earlier.branch_config,
                                steps=rmdn_steps, stride=rmdn_stride,
                                sequences_per_step=rmdn_batch_size, input_scale=scale,
                                progress=progress)}


def _models_of_08(dataset: data.Dataset, params: Mapping[str, Any], profile: str,
                  progress: bool) -> NotebookModels:
    earlier = load_models(str(params["models_from"]), profile=profile, dataset=dataset,
                          progress=progress)
    competitors = train_competitors(
        dataset, earlier, mlnet_width=params["mlnet_width"], rmdn_width=params["rmdn_width"],
        rmdn_steps=params["rmdn_steps"], rmdn_batch_size=params["rmdn_batch_size"],
        rmdn_stride=params["rmdn_stride"], progress=progress)
    return NotebookModels("08_competitors_and_ablation", profile,
                          {**earlier.params, **params}, earlier.spec, earlier.branch_config,
                          earlier.finetune_config, {**earlier.models, **competitors})


#: Notebook -> the recipe that trains (or loads from the cache) its models from its parameters.
RECIPES: dict[str, Callable[[data.Dataset, Mapping[str, Any], str, bool], NotebookModels]] = {
    "06_coarse_fine": _models_of_06,
    "07_multibranch": _models_of_07,
    "08_competitors_and_ablation": _models_of_08,
}


def load_models(notebook: str, *, profile: str, dataset: data.Dataset,
                params: Mapping[str, Any] | None = None,
                progress: bool = False) -> NotebookModels:
    """The trained models of ``notebook`` under ``profile`` (module docstring): served from the
    model cache when that notebook ran, trained otherwise.

    Args:
        notebook: the notebook's stem, one of :data:`RECIPES` (e.g. ``"07_multibranch"``).
        profile: the params profile (a notebook passes its own ``profile`` parameter).
        dataset: the dataset the notebook's models were trained on.
        params: the notebook's parameters instead of :func:`notebook_parameters` (tests).
    Raises:
        KeyError: a notebook whose models cannot be loaded (naming those that can).
    """
    if notebook not in RECIPES:
        raise KeyError(f"no recipe loads the models of {notebook!r} (known: "
                       f"{', '.join(RECIPES)})")
    values = dict(params) if params is not None else notebook_parameters(notebook, profile)
    missing = [k for k in MODEL_KEYS[notebook] if k not in values]
    if missing:
        raise KeyError(f"{notebook}: its models need the parameters {', '.join(missing)}")
    return RECIPES[notebook](dataset, values, profile, progress)


#: Names of the trained models of notebooks 07-08 (``trained``'s keys) as rows of Table 3.8.
TABLE_ROW_OF_MODEL = {"mlnet": "mlnet", "rmdn": "rmdn", "coarse_fine": "palazzi_2017",
                      "multibranch": "multi_branch"}


def comparison_convergence(trained: Mapping[str, TrainedModel]) -> dict[str, tuple[bool, str]]:
    """:func:`dreyeve.experiments.summaries.convergence` of the trained rows of Table 3.8, by
    row name (:data:`TABLE_ROW_OF_MODEL`), for the statements of notebooks 07-09."""
    from .summaries import convergence

    return convergence({row: trained[key] for key, row in TABLE_ROW_OF_MODEL.items()
                        if key in trained})


def comparison_predictors(dataset: data.Dataset, trained: Mapping[str, TrainedModel],
                          flow: FlowParams, baselines: Mapping[str, Any], *,
                          batch_size: int) -> dict[str, Any]:
    """Table 3.8's predictors in its row order: the ``baselines``
    (:func:`dreyeve.evaluation.protocol.baseline_predictors`), the bottom-up stand-ins on
    ``flow``, MLNet, RMDN, the Sec. 3.2 model (``palazzi_2017``) and the multi-branch model, from
    ``trained`` (notebook 08's models: ``mlnet``, ``rmdn``, ``coarse_fine``, ``multibranch``),
    each predicting in batches of ``batch_size``."""
    return {**baselines,
            **bottom_up.stand_in_predictors(flow),
            "mlnet": predictor_for(trained["mlnet"], dataset, name="mlnet",
                                   batch_size=batch_size),
            "rmdn": rmdn.rmdn_predictor(trained["rmdn"], dataset, batch_size=batch_size),
            "palazzi_2017": predictor_for(trained["coarse_fine"], dataset, name="palazzi_2017",
                                          batch_size=batch_size),
            "multi_branch": predictor_for(trained["multibranch"], dataset,
                                          batch_size=batch_size)}
