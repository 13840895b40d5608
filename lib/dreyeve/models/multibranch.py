"""The multi-branch network of thesis Sec. 3.3 (Figs. 3.17-3.19, Alg. 1; dreyeve-dataset-and-protocol.md,
section 5), in plain torch.

* COARSE (:func:`create_coarse`): the C3D encoder (512 x 14 x 14 at a 112 x 112 input), bilinear
  x8 back to the input size, a 1-channel 3x3 convolution with ReLU.
* A branch (:func:`create_branch`): the COARSE encoder applied to the resized clip, its own
  1-channel convolution, bilinear x4 to the last frame's size, concatenated with that last frame
  and refined by REFINE (32, 16, 8 channels with LeakyReLU 0.001, then 1 with ReLU); the SAME
  encoder on the cropped clip with another 1-channel convolution gives the crop output. At test
  time only the refined output is used.
* The multi-branch model (:func:`create_multibranch`): three branches (RGB, flow, segmentation;
  3, 3 and 19 input channels) whose outputs are summed (ReLU of the sum); predictions are the
  normalised sum.

Inputs are the :class:`dreyeve.preprocess.clips.ClipDataset` sample dicts (batched):
``<m>_resized`` and ``<m>_cropped`` (B, C, 16, s, s), ``<m>_last`` (B, C, 1, F, F); at the
paper's sizes s = 112, F = 448. Outputs: ``full`` (B, 1, F, F) and, in training, ``crop``
(B, 1, s, s). Loss: KLD on both outputs, weights 1 and 1 (:func:`dreyeve.models.losses.kld_loss`).

Upsampling (x8 in COARSE, x4 before REFINE): torch's bilinear, ``align_corners=False``, in every
profile's training; the original's Theano sampling once its Keras weights are loaded
(:class:`~dreyeve.models.layers.BilinearUpsampling`, :func:`~dreyeve.models.layers.set_upsampling`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import torch
from torch import nn

from .layers import (
    BilinearUpsampling,
    C3DEncoder,
    Refine,
    last_frame,
    normalise_maps,
    output_conv,
    preset_frames,
    scaled_input,
)
from .losses import kld_loss
from .presets import MODALITY_CHANNELS, Preset, get_preset

#: The branches of the multi-branch model, in the thesis's order (I, F, S of Table 3.9).
BRANCHES = ("rgb", "flow", "seg")
#: Table 3.9's letters of the branches.
BRANCH_LETTERS = {"rgb": "I", "flow": "F", "seg": "S"}


def _channels(modality: str) -> int:
    try:
        return MODALITY_CHANNELS[modality]
    except KeyError:
        raise ValueError(f"unknown modality {modality!r}; known: "
                         f"{', '.join(MODALITY_CHANNELS)}") from None


class Coarse(nn.Module):
    """COARSE: encoder, bilinear upsampling to the input's size (x8), 1-channel conv + ReLU.

    ``features(clip)`` gives the upsampled 512-channel features (B, 512, H, W) that the branch's
    two heads share; ``forward(clip)`` the (B, 1, H, W) map of the stand-alone module.
    """

    def __init__(self, *, preset: Preset, in_channels: int):
        super().__init__()
        self.preset = preset
        self.encoder = C3DEncoder(in_channels=in_channels, widths=preset.encoder_widths,
                                  frames=preset.frames_seen, kind=preset.encoder,
                                  spatial_stride=preset.encoder_stride)
        self.upsample = BilinearUpsampling()  # the original's <branch>_8x_upsampling
        self.head = output_conv(self.encoder.out_channels)

    def features(self, clip: torch.Tensor) -> torch.Tensor:
        encoded = self.encoder(preset_frames(clip, self.preset))
        return self.upsample(encoded, clip.shape[-2:])

    def forward(self, clip: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.head(self.features(clip)))


class Branch(nn.Module):
    """One FoA branch (Fig. 3.18): COARSE on the resized and on the cropped clip (shared
    encoder, one 1-channel head each), REFINE on the upsampled coarse map stacked with the last
    frame. ``forward(batch, crop=...)`` -> {"full": (B, 1, F, F), "crop": (B, 1, s, s)}."""

    def __init__(self, *, modality: str, preset: Preset):
        super().__init__()
        self.modality = modality
        self.preset = preset
        channels = _channels(modality)
        self.coarse = Coarse(preset=preset, in_channels=channels)  # its head: the resized one
        self.crop_head = output_conv(self.coarse.encoder.out_channels)
        self.upsample = BilinearUpsampling()  # the original's <branch>_4x_upsampling
        self.refine = Refine(in_channels=1 + channels, widths=preset.refine_widths)

    def forward(self, batch: Mapping[str, torch.Tensor], *,
                crop: bool | None = None) -> dict[str, torch.Tensor]:
        crop = self.training if crop is None else crop
        last = last_frame(self._input(batch, "last"))
        coarse = self.coarse(self._input(batch, "resized"))
        stacked = torch.cat([self.upsample(coarse, last.shape[-2:]), last], dim=1)
        out = {"full": self.refine(stacked)}
        if crop:
            features = self.coarse.features(self._input(batch, "cropped"))
            out["crop"] = torch.relu(self.crop_head(features))
        return out

    def _input(self, batch: Mapping[str, torch.Tensor], stream: str) -> torch.Tensor:
        return scaled_input(batch[f"{self.modality}_{stream}"], self.modality, self.preset)

    def features(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The last layer's activations on the resized clip (B, C_enc, s / k, s / k), k the
        preset's ``encoder_stride`` (8 in the thesis): the
        encoder's output, the features of thesis Fig. 3.24's SVM."""
        return self.coarse.encoder(preset_frames(self._input(batch, "resized"), self.preset))

    def loss(self, outputs: Mapping[str, torch.Tensor],
             batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return branch_loss(outputs, batch)

    def predict(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(B, F, F) predicted maps, each summing to 1."""
        return normalise_maps(self.forward(batch, crop=False)["full"])[:, 0]

    @property
    def modalities(self) -> tuple[str, ...]:
        return (self.modality,)


def branch_loss(outputs: Mapping[str, torch.Tensor],
                batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
    """Eq. 3.4 for one sample batch: KLD of the crop output against the cropped target plus
    KLD of the refined output against the full-size target."""
    loss = kld_loss(outputs["full"], batch["target_full"])
    if "crop" in outputs:
        loss = loss + kld_loss(outputs["crop"], batch["target_cropped"])
    return loss


class MultiBranch(nn.Module):
    """Three branches summed (Fig. 3.19, Eq. 3.5): ``forward(batch, crop=..., branches=...)``
    -> {"full", "crop"} of the ReLU of the summed branch outputs; ``branches`` picks a subset
    (the ablation of Table 3.9)."""

    def __init__(self, *, preset: Preset, modalities: Sequence[str] = BRANCHES):
        super().__init__()
        self.preset = preset
        self.branches = nn.ModuleDict({m: Branch(modality=m, preset=preset) for m in modalities})

    @property
    def modalities(self) -> tuple[str, ...]:
        return tuple(self.branches)

    def forward(self, batch: Mapping[str, torch.Tensor], *, crop: bool | None = None,
                branches: Iterable[str] | None = None) -> dict[str, torch.Tensor]:
        names = list(self.branches) if branches is None else list(branches)
        unknown = [n for n in names if n not in self.branches]
        if unknown or not names:
            raise ValueError(f"branches must be a non-empty subset of {list(self.branches)}, "
                             f"got {names}")
        outputs = [self.branches[n](batch, crop=crop) for n in names]
        return {key: torch.relu(sum(o[key] for o in outputs)) for key in outputs[0]}

    def loss(self, outputs: Mapping[str, torch.Tensor],
             batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return branch_loss(outputs, batch)

    def predict(self, batch: Mapping[str, torch.Tensor], *,
                branches: Iterable[str] | None = None) -> torch.Tensor:
        """(B, F, F) predicted maps (normalised sum of the chosen branches)."""
        return normalise_maps(self.forward(batch, crop=False, branches=branches)["full"])[:, 0]

    def features(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The branches' last-layer activations, concatenated (B, 3 C_enc, s / k, s / k)."""
        return torch.cat([b.features(batch) for b in self.branches.values()], dim=1)


def create_coarse(*, preset: str | Preset = "paper", width: float = 1.0,
                  resolution: float = 1.0, modality: str = "rgb",
                  input_scale: float | None = None) -> Coarse:
    """The COARSE module (Fig. 3.17) for ``modality``'s channels.

    Input (B, C, 16, s, s), s = 112 at ``paper`` (any multiple of 8); output (B, 1, s, s).
    """
    return Coarse(preset=get_preset(preset, width=width, resolution=resolution,
                                    input_scale=input_scale),
                  in_channels=_channels(modality))


def create_branch(*, modality: str, preset: str | Preset = "paper", width: float = 1.0,
                  resolution: float = 1.0, input_scale: float | None = None) -> Branch:
    """One FoA branch (Fig. 3.18) for ``modality`` ("rgb", "flow" or "seg")."""
    return Branch(modality=modality, preset=get_preset(preset, width=width,
                                                       resolution=resolution,
                                                       input_scale=input_scale))


def create_multibranch(*, preset: str | Preset = "paper", width: float = 1.0,
                       resolution: float = 1.0, modalities: Sequence[str] = BRANCHES,
                       input_scale: float | None = None) -> MultiBranch:
    """The multi-branch model (Fig. 3.19): one branch per modality, outputs summed."""
    return MultiBranch(preset=get_preset(preset, width=width, resolution=resolution,
                                         input_scale=input_scale),
                       modalities=modalities)


def branch_combinations(modalities: Sequence[str] = BRANCHES) -> list[tuple[str, ...]]:
    """Table 3.9's rows: every non-empty subset, singles first (I, F, S, I+F, I+S, F+S,
    I+F+S)."""
    from itertools import combinations

    return [c for k in range(1, len(modalities) + 1) for c in combinations(modalities, k)]


def combination_name(branches: Iterable[str]) -> str:
    """("rgb", "flow") -> "I+F"."""
    return "+".join(BRANCH_LETTERS[b] for b in branches)
