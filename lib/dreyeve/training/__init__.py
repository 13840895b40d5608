"""Training the networks of :mod:`dreyeve.models` and predicting with them: the fit loop
(resumable, deterministic, DDP under torchrun), the one cache-or-train store of every trained
model, the :class:`ModelPredictor` the evaluation harness reads, and the recipes of notebooks 06
and 07 (:func:`train_coarse_fine`, thesis Sec. 3.2; :func:`train_multibranch`, thesis Alg. 1).

``python -m dreyeve.training JOB.json`` (or ``torchrun --nproc_per_node N -m dreyeve.training
JOB.json``) trains one job (:func:`dreyeve.training.loop.job_from_json`)."""

from .loop import TrainConfig, TrainResult, fit
from .predictor import ModelPredictor
from .recipes import predictor_for, train_coarse_fine, train_multibranch
from .store import TrainedModel, train_model

__all__ = ["ModelPredictor", "TrainConfig", "TrainResult", "TrainedModel", "fit",
           "predictor_for", "train_coarse_fine", "train_model", "train_multibranch"]
