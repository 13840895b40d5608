"""An MLNet-like competitor (thesis Table 3.8, "MLNet [37]"): image saliency on single frames
with multi-level features and a learned prior map, after the idea of Cornia et al.'s Multi-Level
Network, at a size that trains here (cached by :func:`dreyeve.training.train_model`).

The network (:func:`create_mlnet`), on the clip's last RGB frame only (``rgb_last``, (B, 3, 1,
F, F), F = the loader's ``full_size``; the other frames are not seen, as MLNet discards time):

* a VGG-like encoder of four stages of two 3x3 convolutions (ReLU), 64, 128, 256 and 512
  channels times ``width``; max-pooling (2x2) after the first three stages;
* multi-level features: the outputs of stages 2 (pooled once more), 3 and 4, all at a stride of
  8, concatenated (MLNet's conv3 / conv4 / conv5 concatenation);
* the encoding network: dropout (0.5), a 3x3 convolution to 64 x ``width`` channels (ReLU) and
  a 1x1 convolution to one channel;
* the learned prior: a positive (P, P) map (``prior_size``, ones at initialisation, stored as
  its logarithm) bilinearly upsampled to the feature size and multiplied with the saliency
  ``exp(s)`` of the 1x1 convolution's output ``s`` (added in the log domain), bilinear
  upsampling x8 to (F, F) and a softmax over the pixels: the output is a density (sum 1), which
  cannot die as a ReLU output trained on these mostly-empty targets did here (every map zero).

Loss: ``loss="kld"`` (the default) the KLD of thesis Eq. 3.3 between the target and the
prediction, the objective every model of this project trains with; ``loss="mlnet"`` MLNet's
own: the prediction divided by its maximum against the target scaled to maximum 1, squared
errors weighted by ``1 / (alpha - target)`` (alpha 1.1) and averaged (on the synthetic world's
mostly empty targets it did not learn where the fixations are, hence the default; kept to
compare). Both add ``prior_weight`` times the mean of ``(1 - prior)^2``. Predictions are the
output density (:meth:`MLNet.predict`).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping, Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .. import data
from ..models.layers import last_frame, upsample_to
from ..models.losses import kld_loss, max_normalised
from ..preprocess.clips import ClipSpec
from ..training.loop import TrainConfig
from ..training.store import TrainedModel, train_model

#: Channels of the four encoder stages before the ``width`` multiplier (VGG-16's conv2..conv5).
MLNET_WIDTHS = (64, 128, 256, 512)
#: Channels of the encoding network's 3x3 convolution before the multiplier.
MLNET_ENCODING_WIDTH = 64
#: MLNet's loss: the weight 1 / (alpha - y) of each squared error.
MLNET_ALPHA = 1.1
#: Weight of the prior's regularisation (1 - prior)^2 (a choice of this project).
MLNET_PRIOR_WEIGHT = 0.01
#: The objectives :class:`MLNet` trains with (see the module docstring).
MLNET_LOSSES = ("kld", "mlnet")


def _stage(in_channels: int, out_channels: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(in_channels, out_channels, 3, padding=1), nn.ReLU(inplace=True),
                         nn.Conv2d(out_channels, out_channels, 3, padding=1), nn.ReLU(inplace=True))


class MLNet(nn.Module):
    """Multi-level features, an encoding network and a learned prior on one frame.

    ``forward(batch, crop=...)`` -> {"full": (B, 1, F, F)} from ``rgb_last`` (B, 3, 1, F, F),
    F a multiple of 8; ``crop`` is accepted and ignored (no crop stream).
    """

    modalities = ("rgb",)

    def __init__(self, *, widths: Sequence[int], encoding_width: int, prior_size: int,
                 input_scale: float = 1.0, loss: str = "kld"):
        super().__init__()
        if loss not in MLNET_LOSSES:
            raise ValueError(f"MLNet loss must be one of {', '.join(MLNET_LOSSES)}, got {loss!r}")
        self.input_scale = float(input_scale)
        self.loss_kind = loss
        if len(widths) != 4:
            raise ValueError(f"MLNet has four encoder stages, got {len(widths)} widths")
        self.stage1 = _stage(3, widths[0])
        self.stage2 = _stage(widths[0], widths[1])
        self.stage3 = _stage(widths[1], widths[2])
        self.stage4 = _stage(widths[2], widths[3])
        self.pool = nn.MaxPool2d(2)
        levels = widths[1] + widths[2] + widths[3]
        self.dropout = nn.Dropout2d(0.5)
        self.encode = nn.Conv2d(levels, encoding_width, 3, padding=1)
        self.out = nn.Conv2d(encoding_width, 1, 1)
        self.log_prior = nn.Parameter(torch.zeros(1, 1, prior_size, prior_size))

    @property
    def prior(self) -> torch.Tensor:
        """The learned (P, P) prior map (positive; ones at initialisation)."""
        return torch.exp(self.log_prior)

    def multi_level(self, frame: torch.Tensor) -> torch.Tensor:
        """(B, 3, F, F) -> the concatenated features of stages 2, 3 and 4 at F / 8."""
        level2 = self.pool(self.stage2(self.pool(self.stage1(frame))))  # stride 4
        level3 = self.pool(self.stage3(level2))  # stride 8
        level4 = self.stage4(level3)  # stride 8
        return torch.cat([self.pool(level2), level3, level4], dim=1)

    def forward(self, batch: Mapping[str, torch.Tensor], *,
                crop: bool | None = None) -> dict[str, torch.Tensor]:
        frame = last_frame(batch["rgb_last"]) * self.input_scale
        if frame.shape[-1] % 8 or frame.shape[-2] % 8:
            raise ValueError(f"MLNet takes frames whose sides are multiples of 8, got "
                             f"{tuple(frame.shape)}")
        features = self.multi_level(frame)
        log_saliency = self.out(F.relu(self.encode(self.dropout(features))))
        logits = upsample_to(log_saliency + upsample_to(self.log_prior, log_saliency.shape[-2:]),
                             frame.shape[-2:])
        b = logits.shape[0]
        density = torch.softmax(logits.reshape(b, -1), dim=1).reshape(logits.shape)
        return {"full": density}

    def loss(self, outputs: Mapping[str, torch.Tensor],
             batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        if self.loss_kind == "mlnet":
            return mlnet_loss(outputs["full"], batch["target_full"], self.prior)
        return kld_loss(outputs["full"], batch["target_full"]) + \
            MLNET_PRIOR_WEIGHT * torch.mean((1 - self.prior) ** 2)

    def predict(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(B, F, F) predicted maps, each summing to 1."""
        return self.forward(batch)["full"][:, 0]

    def features(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.multi_level(last_frame(batch["rgb_last"]) * self.input_scale)


def mlnet_loss(prediction: torch.Tensor, target: torch.Tensor, prior: torch.Tensor, *,
               alpha: float = MLNET_ALPHA, prior_weight: float = MLNET_PRIOR_WEIGHT
               ) -> torch.Tensor:
    """MLNet's objective on (B, 1, H, W) maps: mean of ``(P / max P - Y / max Y)^2 / (alpha -
    Y / max Y)`` plus ``prior_weight`` times the mean of ``(1 - prior)^2``."""
    p = max_normalised(prediction)
    y = max_normalised(target)
    return torch.mean((p - y) ** 2 / (alpha - y)) + prior_weight * torch.mean((1 - prior) ** 2)


def create_mlnet(*, width: float = 1.0, prior_size: int = 6, input_scale: float = 1.0,
                 loss: str = "kld") -> MLNet:
    """The MLNet-like network; every channel count times ``width`` (at least 1); the RGB input
    (0..255 minus the mean frame) times ``input_scale`` before the first layer (as the branches'
    ``input_scale``).

    Input ``rgb_last`` (B, 3, 1, F, F), F a multiple of 8; output (B, 1, F, F).
    """
    if width <= 0:
        raise ValueError(f"width must be positive, got {width}")
    if not input_scale > 0:
        raise ValueError(f"input_scale must be positive, got {input_scale}")
    if prior_size < 1:
        raise ValueError(f"prior_size must be at least 1, got {prior_size}")
    widths = tuple(max(1, round(w * width)) for w in MLNET_WIDTHS)
    return MLNet(widths=widths, encoding_width=max(1, round(MLNET_ENCODING_WIDTH * width)),
                 prior_size=prior_size, input_scale=input_scale, loss=loss)


# --------------------------------------------------------------------------------------------
# training (cached, by dreyeve.training.train_model)


def mlnet_spec(spec: ClipSpec) -> ClipSpec:
    """``spec`` serving only the RGB streams (the model reads ``rgb_last``)."""
    return dataclasses.replace(spec, modalities=("rgb",))


def train_mlnet(dataset: data.Dataset, spec: ClipSpec, *, width: float, config: TrainConfig,
                input_scale: float = 1.0, prior_size: int = 6, loss: str = "kld",
                workers: int | None = 1,
                progress: bool = True) -> TrainedModel:
    """The MLNet-like network trained on the training runs' last frames (cached)."""
    settings = {"builder": "mlnet", "width": width, "prior_size": prior_size,
                "input_scale": input_scale, "loss": loss}
    return train_model("mlnet", dataset=dataset, spec=mlnet_spec(spec), settings=settings,
                       config=config,
                       create=lambda: create_mlnet(width=width, prior_size=prior_size,
                                                   input_scale=input_scale, loss=loss),
                       code=(sys.modules[__name__],), workers=workers, progress=progress)


__all__ = ["MLNET_ALPHA", "MLNET_LOSSES", "MLNET_PRIOR_WEIGHT", "MLNET_WIDTHS", "MLNet", "create_mlnet",
           "mlnet_loss", "mlnet_spec", "train_mlnet"]
