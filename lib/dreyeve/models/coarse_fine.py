"""The Sec. 3.2 network (thesis Figs. 3.11-3.12; the "Palazzi et al." row of Table 3.8): COARSE
and COARSE+FINE on RGB clips, trained with the mean squared error on both outputs (Sec. 3.2.3).

COARSE (Fig. 3.11): the C3D encoder (conv1 64, conv2 128, conv3a/b 256, conv4a/b 512) squeezes
a (3, 16, 112, 112) clip to (512, 1, 7, 7); a decoder of 3x3 conv2D layers with LeakyReLU 0.001,
each followed by a x2 bilinear upsampling (256, 128, 64, 32 channels), and a last 1-channel 3x3
convolution (LeakyReLU) give the (1, 112, 112) map.

Pooling, where figure and text disagree: the caption gives every pool3D size (2, 2, 2) but the
first (1, 2, 2), which after four poolings leaves 2 of the 16 frames, not the stated 512 x 1 x 7
x 7. We keep the stated output and the four poolings: pool1 (1, 2, 2), pool2 and pool3 (2, 2, 2),
and pool4 (4, 2, 2), which collapses the remaining 4 frames (as pool4 (4, 1, 1) does in Sec. 3.3)
while halving space to 7 x 7.

COARSE+FINE (Fig. 3.12): the same COARSE (shared weights) on the cropped clip (its output: the
crop prediction) and on the resized clip; the latter, bilinearly upsampled to the last frame's
size and stacked with the last RGB frame, goes through the FINE stack (3x3 convolutions of 32,
16 and 8 channels with LeakyReLU 0.001, then 1 channel). The thesis does not list FINE's
layers: we use the REFINE stack of Sec. 3.3, with its 1-channel output ADDED to the upsampled
coarse map and a LeakyReLU (as COARSE's output) in place of the ReLU. With a plain ReLU output
and the MSE loss, FINE collapsed to an all-zero map on the default world (CC -0.01 after 240
steps while COARSE alone reached 0.53): sparse max-normalised targets make zero a cheap
minimum, and a dead ReLU never leaves it; the residual form starts FINE at COARSE's answer.
At test time only the refined output is used. ``mode="coarse"``: COARSE alone, trained on the resized clip (the first attempt of
Sec. 3.2.2, whose near-full-frame crops we approximate by the whole resized frame).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
import torch.nn.functional as F
from torch import nn

from .layers import (
    LEAKY_SLOPE,
    BilinearUpsampling,
    C3DEncoder,
    Refine,
    last_frame,
    normalise_maps,
    output_conv,
    preset_frames,
    scaled_input,
)
from .losses import mse_loss
from .presets import Preset, get_preset

#: Spatial stride of Sec. 3.2's encoder before pool4, under every preset (also ``fast_dense``,
#: whose stride 4 serves the multi-branch model): on the ``default`` world a COARSE with stride
#: 4 (a 6 x 6 map before the decoder at 48-px streams) stalled from its first epoch at a
#: training MSE of 0.0072, against 0.0054 for the thesis's stride, whichever decoder layer
#: kept its size (docs/decisions.md, 2026-12-24).
SEC_3_2_ENCODER_STRIDE = 8
#: The modes of :func:`create_coarse_fine`.
COARSE_FINE_MODES = ("coarse", "coarse_fine")


class CoarseDecoder(nn.Module):
    """Sec. 3.2's COARSE: encoder to (C, 1, s/16, s/16), then per decoder width a 3x3 conv2D,
    LeakyReLU and x2 bilinear upsampling, then a 1-channel 3x3 conv2D with LeakyReLU.
    Input (B, 3, 16, s, s) with s a multiple of 16; output (B, 1, s, s). The encoder keeps the
    thesis's stride under every preset (:data:`SEC_3_2_ENCODER_STRIDE`).
    """

    def __init__(self, *, preset: Preset, in_channels: int = 3):
        super().__init__()
        self.preset = preset
        # the thesis's stride whatever the preset's encoder_stride (see SEC_3_2_ENCODER_STRIDE)
        self.encoder = C3DEncoder(in_channels=in_channels, widths=preset.encoder_widths,
                                  frames=preset.frames_seen, kind=preset.encoder,
                                  last_spatial_pool=2, spatial_stride=SEC_3_2_ENCODER_STRIDE)
        layers: list[nn.Module] = []
        previous = self.encoder.out_channels
        for width in preset.decoder_widths:
            layers += [nn.Conv2d(previous, width, 3, padding=1), nn.LeakyReLU(LEAKY_SLOPE),
                       BilinearUpsampling(scale=2)]
            previous = width
        self.decoder = nn.Sequential(*layers)
        self.out = output_conv(previous)
        self.upsample = BilinearUpsampling()

    def forward(self, clip: torch.Tensor) -> torch.Tensor:
        x = self.decoder(self.encoder(preset_frames(clip, self.preset)))
        x = F.leaky_relu(self.out(x), LEAKY_SLOPE)
        return self.upsample(x, clip.shape[-2:])


class CoarseFine(nn.Module):
    """COARSE (+FINE) of Sec. 3.2 on RGB clips.

    ``forward(batch, crop=...)`` -> {"full": (B, 1, F, F) refined map (``coarse_fine``) or
    (B, 1, s, s) coarse map (``coarse``), "crop": (B, 1, s, s) in training (``coarse_fine``)}.
    """

    def __init__(self, *, preset: Preset, mode: str = "coarse_fine"):
        super().__init__()
        if mode not in COARSE_FINE_MODES:
            raise ValueError(f"mode must be one of {', '.join(COARSE_FINE_MODES)}, got {mode!r}")
        self.mode = mode
        self.preset = preset
        self.coarse = CoarseDecoder(preset=preset)
        self.fine = Refine(in_channels=4, widths=preset.refine_widths, residual=True) \
            if mode == "coarse_fine" else None
        self.upsample = BilinearUpsampling()

    modalities = ("rgb",)

    def forward(self, batch: Mapping[str, torch.Tensor], *,
                crop: bool | None = None) -> dict[str, torch.Tensor]:
        crop = self.training if crop is None else crop
        coarse = self.coarse(self._input(batch, "resized"))
        if self.fine is None:
            return {"full": coarse}
        last = last_frame(self._input(batch, "last"))
        out = {"full": self.fine(torch.cat([self.upsample(coarse, last.shape[-2:]), last], 1))}
        if crop:
            out["crop"] = self.coarse(self._input(batch, "cropped"))
        return out

    def loss(self, outputs: Mapping[str, torch.Tensor],
             batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """MSE on both outputs (weights 1 and 1); COARSE alone: on the resized stream."""
        if self.fine is None:
            return mse_loss(outputs["full"], batch["target_resized"])
        loss = mse_loss(outputs["full"], batch["target_full"])
        if "crop" in outputs:
            loss = loss + mse_loss(outputs["crop"], batch["target_cropped"])
        return loss

    def predict(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """(B, H, W) maps summing to 1 (negative LeakyReLU outputs clipped to 0)."""
        full = self.forward(batch, crop=False)["full"].clamp(min=0)
        return normalise_maps(full)[:, 0]

    def _input(self, batch: Mapping[str, torch.Tensor], stream: str) -> torch.Tensor:
        return scaled_input(batch[f"rgb_{stream}"], "rgb", self.preset)

    def features(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.coarse.encoder(preset_frames(self._input(batch, "resized"), self.preset))


def create_coarse_fine(*, mode: str = "coarse_fine", preset: str | Preset = "paper",
                       width: float = 1.0, resolution: float = 1.0,
                       input_scale: float | None = None) -> CoarseFine:
    """The Sec. 3.2 network. ``mode``: "coarse_fine" (Fig. 3.12) or "coarse" (Fig. 3.11).

    Inputs: ``rgb_resized`` and ``rgb_cropped`` (B, 3, 16, s, s), s = 112 at ``paper`` (a
    multiple of 16), ``rgb_last`` (B, 3, 1, F, F), F = 448. Outputs as :class:`CoarseFine`.
    """
    return CoarseFine(preset=get_preset(preset, width=width, resolution=resolution,
                                        input_scale=input_scale), mode=mode)


__all__ = ["COARSE_FINE_MODES", "SEC_3_2_ENCODER_STRIDE", "CoarseDecoder", "CoarseFine", "create_coarse_fine",
           "output_conv"]
