"""Building blocks shared by the models: the C3D encoder (and its separable variant), the
REFINE stack and the map normalisation.

Shapes: clips are (B, C, T, H, W) float32 tensors, maps (B, 1, H, W); sizes in pixels.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from .presets import Preset

#: Negative slope of the LeakyReLU activations of the decoder and REFINE stack (thesis).
LEAKY_SLOPE = 1e-3
#: Bias of the last (ReLU) convolution of each output at initialisation: a positive start keeps
#: the ReLU outputs alive, so the first gradients reach every layer (a choice of this project;
#: the thesis does not state its initialisation of these layers).
OUTPUT_BIAS_INIT = 0.1
#: Names of the encoder's convolutions, as the original Keras model and C3D call them.
C3D_LAYER_NAMES = ("conv1", "conv2", "conv3a", "conv3b", "conv4a", "conv4b")


def channels_last(x: torch.Tensor) -> torch.Tensor:
    """``x`` (B, C, T, H, W) or (B, C, H, W) with the channels as the innermost dimension
    (the same tensor, another memory layout). oneDNN's CPU convolutions run about 1.3-1.7x
    faster on it at this project's widths, forward and backward (the 19-channel segmentation
    input most; ``benchmarks/bench_training.py``)."""
    layout = torch.channels_last_3d if x.dim() == 5 else torch.channels_last
    return x.contiguous(memory_format=layout)


def separable_conv3d(in_channels: int, out_channels: int) -> nn.Sequential:
    """(2+1)D depthwise-separable stand-in for a 3x3x3 convolution: a 1x3x3 spatial convolution
    to ``out_channels``, ReLU, then a depthwise 3x1x1 temporal one (same padding)."""
    return nn.Sequential(
        nn.Conv3d(in_channels, out_channels, (1, 3, 3), padding=(0, 1, 1)),
        nn.ReLU(inplace=True),
        nn.Conv3d(out_channels, out_channels, (3, 1, 1), padding=(1, 0, 0),
                  groups=out_channels),
    )


class C3DEncoder(nn.Module):
    """The C3D encoder of the COARSE module: conv1, pool1 (1,2,2), conv2, pool2 (2,2,2),
    conv3a, conv3b, pool3 (2,2,2), conv4a, conv4b, pool4 (T/4, s, s) collapsing time; all
    convolutions 3x3x3, same padding, ReLU (or their (2+1)D separable variant).

    Input (B, C, T, H, W) with T = ``frames`` and H, W multiples of 8 (16 when
    ``last_spatial_pool`` is 2); output (B, widths[-1], H / 8, W / 8) (or H / 16 ...).
    """

    def __init__(self, *, in_channels: int, widths: Sequence[int], frames: int,
                 kind: str = "c3d", last_spatial_pool: int = 1):
        super().__init__()
        if len(widths) != len(C3D_LAYER_NAMES):
            raise ValueError(f"the encoder has {len(C3D_LAYER_NAMES)} convolutions, got "
                             f"{len(widths)} widths")
        if frames % 4 or frames < 4:
            raise ValueError(f"the encoder's clips need a multiple of 4 frames, got {frames}")
        if kind not in ("c3d", "separable"):
            raise ValueError(f"encoder kind must be c3d or separable, got {kind!r}")
        self.frames = frames
        self.kind = kind
        previous = in_channels
        for name, width in zip(C3D_LAYER_NAMES, widths, strict=True):
            conv = (nn.Conv3d(previous, width, 3, padding=1) if kind == "c3d"
                    else separable_conv3d(previous, width))
            self.add_module(name, conv)
            previous = width
        self.out_channels = previous
        self.pool1 = nn.MaxPool3d((1, 2, 2))
        self.pool2 = nn.MaxPool3d((2, 2, 2))
        self.pool3 = nn.MaxPool3d((2, 2, 2))
        self.pool4 = nn.MaxPool3d((frames // 4, last_spatial_pool, last_spatial_pool))

    def forward(self, clip: torch.Tensor) -> torch.Tensor:
        if clip.shape[2] != self.frames:
            raise ValueError(f"the encoder takes {self.frames}-frame clips, got shape "
                             f"{tuple(clip.shape)}")
        if self.kind == "c3d":
            clip = channels_last(clip)
        x = F.relu(self.conv1(clip))
        x = self.pool1(x)
        x = self.pool2(F.relu(self.conv2(x)))
        x = F.relu(self.conv3a(x))
        x = self.pool3(F.relu(self.conv3b(x)))
        x = F.relu(self.conv4a(x))
        x = self.pool4(F.relu(self.conv4b(x)))
        return x.squeeze(2)


class Refine(nn.Module):
    """The REFINE stack: 3x3 convolutions to ``widths`` (LeakyReLU 0.001), then a 1-channel
    3x3 convolution with ReLU. Input (B, in_channels, H, W); output (B, 1, H, W).

    ``residual``: the output convolution's result is added to input channel 0 (the upsampled
    coarse map) and the sum goes through LeakyReLU 0.001 instead of ReLU (Sec. 3.2's FINE
    stage, see :mod:`dreyeve.models.coarse_fine`).
    """

    def __init__(self, *, in_channels: int, widths: Sequence[int], residual: bool = False):
        super().__init__()
        self.residual = residual
        layers: list[nn.Module] = []
        previous = in_channels
        for width in widths:
            layers += [nn.Conv2d(previous, width, 3, padding=1), nn.LeakyReLU(LEAKY_SLOPE)]
            previous = width
        self.body = nn.Sequential(*layers)
        self.out = output_conv(previous)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.out(self.body(channels_last(x)))
        if self.residual:
            return F.leaky_relu(x[:, :1] + y, LEAKY_SLOPE)
        return F.relu(y)


def output_conv(in_channels: int) -> nn.Conv2d:
    """A 1-channel 3x3 convolution (same padding) whose bias starts at OUTPUT_BIAS_INIT."""
    conv = nn.Conv2d(in_channels, 1, 3, padding=1)
    nn.init.constant_(conv.bias, OUTPUT_BIAS_INIT)
    return conv


def upsample_to(x: torch.Tensor, size: Sequence[int]) -> torch.Tensor:
    """Bilinear resize of (B, C, h, w) to (B, C, *size) (align_corners=False)."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=False)


def normalise_maps(maps: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """(B, 1, H, W) non-negative maps -> each divided by (its sum + eps)."""
    return maps / (maps.sum(dim=(-2, -1), keepdim=True) + eps)


def last_frame(tensor: torch.Tensor) -> torch.Tensor:
    """The loader's last-frame stream (B, C, 1, H, W) -> (B, C, H, W)."""
    return tensor[:, :, -1] if tensor.dim() == 5 else tensor


#: Modalities whose inputs :func:`scaled_input` multiplies by the preset's ``input_scale`` (the
#: segmentation's class probabilities are already in 0..1).
SCALED_MODALITIES = ("rgb", "flow")


def scaled_input(tensor: torch.Tensor, modality: str, preset: Preset) -> torch.Tensor:
    """A loader stream of ``modality`` times the preset's ``input_scale`` (RGB and flow only)."""
    if modality not in SCALED_MODALITIES or preset.input_scale == 1.0:
        return tensor
    return tensor * preset.input_scale


def preset_frames(clip: torch.Tensor, preset: Preset) -> torch.Tensor:
    """The frames of a (B, C, T, H, W) clip the preset's encoder sees: every
    ``frame_stride``-th, ending at the last (the named) frame."""
    if preset.frame_stride == 1:
        return clip
    return clip[:, :, preset.frame_stride - 1::preset.frame_stride]
