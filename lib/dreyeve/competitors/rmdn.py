"""An RMDN-like competitor (thesis Table 3.8, "RMDN [8]"): per-clip C3D features, an LSTM
over time and a Gaussian mixture density output, after the idea of Bazzani et al.'s Recurrent
Mixture Density Network, at a size that trains here; and the thesis's check that its
predictions sit close to the mean training map (Sec. 3.3.3: mean KLD 0.11).

A sample is a *sequence* of ``steps`` clips (:class:`SequenceClips`): the 16-frame clips ending
at ``frame - (steps - 1 - j) * stride`` for j = 0 .. steps - 1 (the last one is the evaluated
frame; earlier ends are clamped to the first full clip of the run), each with its own target.
The network (:func:`create_rmdn`):

* the C3D encoder of the COARSE module (:class:`~dreyeve.models.layers.C3DEncoder`, the
  preset's widths) on each clip's resized stream, its (C, s/8, s/8) output average-pooled to
  (C, 2, 2), flattened and projected to ``hidden`` units (ReLU): the clip's feature;
* a one-layer LSTM of ``hidden`` units over the sequence (dropout 0.5 on its inputs);
* per step a linear layer to the parameters of a ``components``-Gaussian mixture on the image:
  weights (softmax), means (sigmoid, in [0, 1] of each side), standard deviations
  (``exp``, clamped to [MIN_SIGMA, 1] of each side) and correlations (0.9 ``tanh``);
* the mixture's density at the pixel centres of the (F, F) output grid, normalised to sum 1.

Loss: the KLD of every step's density against that step's target (the negative log-likelihood
of the target map under the mixture, up to the target's entropy), averaged over the steps.
Predictions are the last step's density. Mirroring follows the sequence's first clip's draw (the
same mirror for every clip of a sequence).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import torch
import torch.nn.functional as F
from torch import nn
from torch.utils.data import Dataset as TorchDataset

from .. import data
from ..evaluation import protocol as protocol_module
from ..models.layers import C3DEncoder, preset_frames, scaled_input
from ..models.losses import kld_loss
from ..models.presets import Preset, get_preset
from ..preprocess.clips import ClipDataset, ClipSpec
from ..training.loop import TrainConfig, collate_samples
from ..training.predictor import ModelPredictor
from ..training.store import TrainedModel, train_model

#: RMDN's sizes (Bazzani et al.): a 256-unit LSTM and a 20-component mixture.
RMDN_HIDDEN = 256
RMDN_COMPONENTS = 20
#: Spatial size (per side) the clip features are average-pooled to before the projection.
FEATURE_POOL = 2
#: Smallest standard deviation of a mixture component, as a fraction of the image side.
MIN_SIGMA = 0.02
#: Largest absolute correlation of a component.
MAX_RHO = 0.9


# --------------------------------------------------------------------------------------------
# sequences of clips


class SequenceClips(TorchDataset):
    """The samples of a :class:`ClipDataset` as sequences of ``steps`` clips ``stride`` frames
    apart, the last ending at the sample's frame.

    Items: ``rgb_sequence`` (steps, 3, T, s, s), ``target_sequence`` (steps, 1, F, F) (each
    target summing to 1, or all zero), ``target_full`` (1, F, F) of the last step, ``run``,
    ``frame``, ``mirrored``.
    """

    def __init__(self, clips: ClipDataset, *, steps: int, stride: int):
        if steps < 1 or stride < 1:
            raise ValueError(f"a sequence needs steps >= 1 and stride >= 1, got {steps}, "
                             f"{stride}")
        if "rgb" not in clips.spec.modalities:
            raise ValueError("SequenceClips reads the rgb streams; the spec does not serve them")
        self.clips, self.steps, self.stride = clips, int(steps), int(stride)
        self.samples = clips.samples

    def __len__(self) -> int:
        return len(self.clips)

    def set_epoch(self, epoch: int) -> None:
        self.clips.set_epoch(epoch)

    def ends(self, frame: int) -> list[int]:
        """The last frames of the sequence's clips (oldest first)."""
        first = self.clips.spec.clip_length - 1
        return [max(first, int(frame) - (self.steps - 1 - j) * self.stride)
                for j in range(self.steps)]

    def __getitem__(self, index: int) -> dict[str, Any]:
        run, frame = self.clips.samples[int(index) % len(self.clips)]
        _, mirror = self.clips.draw(int(index) % len(self.clips))
        crop = self.clips.spec.centre_crop
        parts = [self.clips.clip(run, f, crop=crop, mirror=mirror) for f in self.ends(frame)]
        return {"rgb_sequence": torch.stack([p["rgb_resized"] for p in parts]),
                "target_sequence": torch.stack([p["target_full"] for p in parts]),
                "target_full": parts[-1]["target_full"], "run": int(run), "frame": int(frame),
                "mirrored": bool(mirror)}


# --------------------------------------------------------------------------------------------
# the network


def mixture_maps(params: torch.Tensor, size: int, components: int) -> torch.Tensor:
    """(..., 6 G) raw mixture parameters -> (..., size, size) densities at the pixel centres of
    a square grid, each normalised to sum 1 (the order: G weight logits, G x and G y means, G x
    and G y log standard deviations, G correlations)."""
    logits, mx, my, lsx, lsy, rho = params.split(components, dim=-1)
    weights = torch.softmax(logits, dim=-1)
    mx, my = torch.sigmoid(mx), torch.sigmoid(my)
    sx = torch.exp(lsx).clamp(MIN_SIGMA, 1.0)
    sy = torch.exp(lsy).clamp(MIN_SIGMA, 1.0)
    rho = MAX_RHO * torch.tanh(rho)
    grid = (torch.arange(size, dtype=params.dtype, device=params.device) + 0.5) / size
    dx = (grid.view(1, size) - mx[..., None, None]) / sx[..., None, None]  # (..., G, 1, W)
    dy = (grid.view(size, 1) - my[..., None, None]) / sy[..., None, None]  # (..., G, H, 1)
    r = rho[..., None, None]
    q = (dx ** 2 - 2 * r * dx * dy + dy ** 2) / (1 - r ** 2)
    log_norm = -torch.log(2 * math.pi * sx * sy * torch.sqrt(1 - rho ** 2))
    log_density = torch.logsumexp(torch.log(weights + 1e-12)[..., None, None]
                                  + log_norm[..., None, None] - 0.5 * q, dim=-3)
    density = torch.exp(log_density - log_density.amax(dim=(-2, -1), keepdim=True))
    return density / density.sum(dim=(-2, -1), keepdim=True)


class RMDN(nn.Module):
    """C3D features per clip, an LSTM over the clips, a Gaussian mixture per step.

    ``forward(batch, crop=...)`` -> {"sequence": (B, K, 1, F, F), "full": (B, 1, F, F)} from
    ``rgb_sequence`` (B, K, 3, T, s, s); ``crop`` is accepted and ignored.
    """

    modalities = ("rgb",)

    def __init__(self, *, preset: Preset, hidden: int, components: int, full_size: int):
        super().__init__()
        self.preset, self.components, self.full_size = preset, components, full_size
        self.encoder = C3DEncoder(in_channels=3, widths=preset.encoder_widths,
                                  frames=preset.frames_seen, kind=preset.encoder,
                                  spatial_stride=preset.encoder_stride)
        self.pool = nn.AdaptiveAvgPool2d(FEATURE_POOL)
        self.project = nn.Linear(self.encoder.out_channels * FEATURE_POOL ** 2, hidden)
        self.dropout = nn.Dropout(0.5)
        self.lstm = nn.LSTM(hidden, hidden, batch_first=True)
        self.head = nn.Linear(hidden, 6 * components)

    def clip_features(self, sequence: torch.Tensor) -> torch.Tensor:
        """(B, K, 3, T, s, s) -> (B, K, hidden) clip features."""
        b, k = sequence.shape[:2]
        clips = scaled_input(sequence.flatten(0, 1), "rgb", self.preset)
        encoded = self.encoder(preset_frames(clips, self.preset))
        return F.relu(self.project(self.pool(encoded).flatten(1))).view(b, k, -1)

    def sequence_maps(self, features: torch.Tensor) -> torch.Tensor:
        """(B, K, hidden) clip features -> (B, K, 1, F, F) densities of every step."""
        states, _ = self.lstm(self.dropout(features))
        return mixture_maps(self.head(states), self.full_size, self.components)[:, :, None]

    def forward(self, batch: Mapping[str, torch.Tensor], *,
                crop: bool | None = None) -> dict[str, torch.Tensor]:
        maps = self.sequence_maps(self.clip_features(batch["rgb_sequence"]))
        return {"sequence": maps, "full": maps[:, -1]}

    def loss(self, outputs: Mapping[str, torch.Tensor],
             batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return kld_loss(outputs["sequence"].flatten(0, 1), batch["target_sequence"].flatten(0, 1))

    def predict(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(B, F, F) maps of the last step, each summing to 1."""
        return self.forward(batch)["full"][:, 0]

    def features(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        states, _ = self.lstm(self.clip_features(batch["rgb_sequence"]))
        return states[:, -1]


def create_rmdn(*, preset: str | Preset = "paper", width: float = 1.0, full_size: int = 448,
                hidden: int | None = None, components: int = RMDN_COMPONENTS,
                input_scale: float | None = None) -> RMDN:
    """The RMDN-like network. ``width`` scales the encoder and (unless ``hidden`` is given) the
    LSTM's 256 units; ``full_size`` is the side (px) of the output grid (the loader's
    ``full_size``); ``input_scale`` multiplies the RGB input as the branches' preset does.
    Input ``rgb_sequence`` (B, K, 3, 16, s, s), s a multiple of 8."""
    units = hidden if hidden is not None else max(8, round(RMDN_HIDDEN * width))
    if units < 1 or components < 1 or full_size < 1:
        raise ValueError(f"hidden, components and full_size must be positive, got {units}, "
                         f"{components}, {full_size}")
    return RMDN(preset=get_preset(preset, width=width, input_scale=input_scale), hidden=units,
                components=components, full_size=full_size)


# --------------------------------------------------------------------------------------------
# training and prediction


def rmdn_spec(spec: ClipSpec) -> ClipSpec:
    """``spec`` serving only the RGB streams."""
    return dataclasses.replace(spec, modalities=("rgb",))


def train_rmdn(dataset: data.Dataset, spec: ClipSpec, *, preset: str, width: float,
               config: TrainConfig, steps: int, stride: int, input_scale: float = 1.0,
               components: int = RMDN_COMPONENTS, sequences_per_step: int | None = None,
               workers: int | None = 1, progress: bool = True) -> TrainedModel:
    """The RMDN-like network trained on sequences of the training runs (cached); the returned
    model's settings hold ``steps`` and ``stride`` for :func:`rmdn_predictor`.

    Args:
        config: the training settings; its ``batch_size`` counts sequences (of ``steps`` clips
            each) unless ``sequences_per_step`` replaces it.
        sequences_per_step: sequences per optimiser step. ``config.batch_size // steps`` gives
            the network as many clips per step as a branch trained with ``config`` sees.
    """
    if sequences_per_step is not None:
        if sequences_per_step < 1:
            raise ValueError(f"sequences_per_step must be at least 1, got {sequences_per_step}")
        config = dataclasses.replace(config, batch_size=int(sequences_per_step))
    spec = rmdn_spec(spec)
    settings = {"builder": "rmdn", "preset": preset, "width": width,
                "full_size": spec.full_size, "components": components, "steps": steps,
                "stride": stride, "input_scale": input_scale}
    return train_model(
        "rmdn", dataset=dataset, spec=spec, settings=settings, config=config,
        create=lambda: create_rmdn(preset=preset, width=width, full_size=spec.full_size,
                                   components=components, input_scale=input_scale),
        wrap=lambda clips: SequenceClips(clips, steps=steps, stride=stride),
        code=(sys.modules[__name__],), workers=workers, progress=progress)


@dataclass
class SequencePredictor(ModelPredictor):
    """:class:`~dreyeve.training.ModelPredictor` for the RMDN-like model, which reads sequences of
    clips (:class:`SequenceClips` of ``steps`` clips ``stride`` frames apart). Each distinct clip
    of a run is encoded once (:meth:`RMDN.clip_features`, in batches) and every sequence gathers
    its clips' features before the LSTM (:meth:`RMDN.sequence_maps`): the same maps as
    ``model.predict`` on each sequence, without encoding a clip once per sequence it is in."""

    steps: int = 1
    stride: int = 1

    def predict_run(self, number: int, frames: Iterable[int] | None = None
                    ) -> dict[int, np.ndarray]:
        clips = ClipDataset(self.dataset_root, self.split, self.spec, runs=[number],
                            augment=False)
        sequences = SequenceClips(clips, steps=self.steps, stride=self.stride)
        wanted = None if frames is None else {int(f) for f in frames}
        chosen = [f for _, f in clips.samples if wanted is None or f in wanted]
        return self._predict(clips, sequences, number, chosen)

    def predict_frames(self, number: int, frames: Sequence[int]) -> dict[int, np.ndarray]:
        clips = ClipDataset(self.dataset_root, self.split, self.spec, runs=[number],
                            augment=False)
        return self._predict(clips, SequenceClips(clips, steps=self.steps, stride=self.stride),
                             number, [int(f) for f in frames])

    def _predict(self, clips: ClipDataset, sequences: SequenceClips, number: int,
                 frames: Sequence[int]) -> dict[int, np.ndarray]:
        device = next(self.model.parameters()).device
        ends = {f: sequences.ends(f) for f in frames}
        distinct = sorted({e for es in ends.values() for e in es})
        previous = torch.get_num_threads()
        if self.threads:
            torch.set_num_threads(self.threads)
        self.model.eval()
        features: dict[int, torch.Tensor] = {}
        out: dict[int, np.ndarray] = {}
        try:
            with torch.inference_mode():
                for start in range(0, len(distinct), self.batch_size):
                    part = distinct[start:start + self.batch_size]
                    batch = collate_samples([clips.clip(number, f, crop=clips.spec.centre_crop,
                                                        mirror=False) for f in part], device)
                    encoded = self.model.clip_features(batch["rgb_resized"][:, None])[:, 0]
                    features.update(zip(part, encoded, strict=True))
                for start in range(0, len(frames), self.batch_size):
                    part = frames[start:start + self.batch_size]
                    stacked = torch.stack([torch.stack([features[e] for e in ends[f]])
                                           for f in part])
                    maps = self.model.sequence_maps(stacked)[:, -1, 0]
                    out.update(zip(part, maps.to("cpu", torch.float32).numpy(), strict=True))
        finally:
            torch.set_num_threads(previous)
        return out


def rmdn_predictor(trained: TrainedModel, dataset: data.Dataset, *, batch_size: int = 16,
                   name: str = "rmdn") -> SequencePredictor:
    """The trained RMDN-like model as the evaluation harness's predictor (test split)."""
    return SequencePredictor(name=name, model=trained.model, dataset_root=dataset.root,
                             spec=trained.spec, version=trained.key, batch_size=batch_size,
                             steps=int(trained.settings["steps"]),
                             stride=int(trained.settings["stride"]))


def kld_to_reference(per_frame: Mapping[str, pd.DataFrame],
                     names: Sequence[str] | None = None) -> pd.DataFrame:
    """Thesis Sec. 3.3.3's check: the mean KLD between each model's maps and the mean training
    map in the ground truth's place (the harness's KLD, ``metrics.kld(reference, prediction)``),
    on the protocol's frames, beside its KLD to the ground truth.

    Both come from the harness's per-frame tables (:func:`dreyeve.evaluation.protocol.evaluate`
    computes :data:`~dreyeve.evaluation.protocol.KLD_TO_BASELINE` against its baseline map, the
    mean training map, in the same pass as the metrics).

    Args:
        per_frame: per-frame tables by model name; ``names``: the models (default: all).
    Returns:
        One row per model: ``kld_to_mean``, ``kld_to_ground_truth``, ``frames``,
        ``closer_to_mean`` (the first below the second).
    """
    rows = {}
    for name in (per_frame if names is None else names):
        table = per_frame[name]
        kld = table[protocol_module.KLD_TO_BASELINE].to_numpy(np.float64)
        to_gt = protocol_module.test_set_mean(table, "kld")
        finite = np.isfinite(kld)
        mean = float(kld[finite].mean()) if finite.any() else math.nan
        rows[name] = {"kld_to_mean": mean, "kld_to_ground_truth": to_gt,
                      "frames": int(finite.sum()), "closer_to_mean": bool(mean < to_gt)}
    out = pd.DataFrame.from_dict(rows, orient="index")
    out.index.name = "model"
    return out


__all__ = ["RMDN", "RMDN_COMPONENTS", "RMDN_HIDDEN", "SequenceClips", "SequencePredictor",
           "create_rmdn", "kld_to_reference", "mixture_maps", "rmdn_predictor", "rmdn_spec",
           "train_rmdn"]
