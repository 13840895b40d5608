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
#: Spatial strides of the C3D encoder before pool4 (8: the thesis; 4: pool3 pools time only).
ENCODER_STRIDES = (8, 4)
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

    ``spatial_stride``: 8 (the thesis) or 4, where pool3 pools time only, (2,1,1): the same
    layers and weights, a coarse map with twice the cells a side (see :class:`Preset`).

    Input (B, C, T, H, W) with T = ``frames`` and H, W multiples of ``spatial_stride`` (twice
    that when ``last_spatial_pool`` is 2); output (B, widths[-1], H / stride, W / stride)
    (or H / (2 stride) ...).
    """

    def __init__(self, *, in_channels: int, widths: Sequence[int], frames: int,
                 kind: str = "c3d", last_spatial_pool: int = 1,
                 spatial_stride: int = 8):
        super().__init__()
        if spatial_stride not in ENCODER_STRIDES:
            raise ValueError(f"the encoder's spatial stride must be one of {ENCODER_STRIDES}, "
                             f"got {spatial_stride}")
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
        self.pool3 = nn.MaxPool3d((2, 2, 2) if spatial_stride == 8 else (2, 1, 1))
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


def upsample_to(x: torch.Tensor, size: Sequence[int], mode: str = "torch") -> torch.Tensor:
    """Bilinear resize of (B, C, h, w) to (B, C, *size): torch's ``align_corners=False``
    (``mode="torch"``) or Theano's ``bilinear_upsampling`` (``mode="theano"``, integer ratios
    only, see :func:`theano_upsample`)."""
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    if mode == "theano":
        return theano_upsample(x, _integer_ratios(x.shape[-2:], size))
    if mode != "torch":
        raise ValueError(f"upsampling mode must be one of {', '.join(UPSAMPLING_MODES)}, "
                         f"got {mode!r}")
    return F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=False)


#: How the layers upsample: "torch" is ``F.interpolate(..., "bilinear", align_corners=False)``
#: (output pixel o samples the source at (o + 0.5) / r - 0.5); "theano" is the original
#: Keras model's ``BilinearUpsampling`` layer, Theano's ``bilinear_upsampling`` (o samples the
#: source at (o - (r - 1) // 2) / r, clamped to the edges; :func:`theano_upsample`).
UPSAMPLING_MODES = ("torch", "theano")


def _integer_ratios(source: Sequence[int], size: Sequence[int]) -> tuple[int, int]:
    ratios = []
    for n, m in zip(source, size, strict=True):
        if m % n:
            raise ValueError(f"Theano's bilinear_upsampling takes integer ratios; "
                             f"{tuple(source)} -> {tuple(size)} is not one")
        ratios.append(m // n)
    return ratios[0], ratios[1]


def theano_bilinear_kernel(ratio: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Theano's ``bilinear_kernel_1D(ratio)``: (1, 2, .., r, .., 2, 1) / r, 2r - 1 taps."""
    half = torch.arange(1, ratio + 1, dtype=dtype)
    return torch.cat([half, half[:-1].flip(0)]) / ratio


def theano_upsample(x: torch.Tensor, ratio: int | Sequence[int]) -> torch.Tensor:
    """(B, C, h, w) -> (B, C, r_h h, r_w w) as Theano's
    ``theano.tensor.nnet.abstract_conv.bilinear_upsampling(x, r)`` computes it: the input padded
    by one replicated row and column on each side, then per axis the gradient of a strided
    convolution (a transposed convolution) with :func:`theano_bilinear_kernel`, stride r and
    padding ``2r - (r - 1) // 2 - 1``.

    Where that samples: padded row i (source row i - 1) lands on outputs i r + k - pad with
    weight kernel[k], so source row j peaks (weight 1) at output r j + (r - 1) // 2 and output o
    is the linear interpolation of the source at (o - (r - 1) // 2) / r, the edge rows
    repeated beyond the ends. For an even r the last row is repeated once more than the first
    (Theano's own note); torch's ``align_corners=False`` samples at (o + 0.5) / r - 0.5, half
    an output pixel to the left of Theano for every even r. Unlike Theano's layer, the two
    axes may have different integer ratios (each axis uses its own)."""
    ratios = (ratio, ratio) if isinstance(ratio, int) else tuple(int(r) for r in ratio)
    if len(ratios) != 2 or min(ratios) < 1:
        raise ValueError(f"ratio must be a positive integer or a pair of them, got {ratio!r}")
    b, c, h, w = x.shape
    y = F.pad(x.reshape(b * c, 1, h, w), (1, 1, 1, 1), mode="replicate")
    for axis, r in enumerate(ratios):
        kernel = theano_bilinear_kernel(r, y.dtype).to(y.device)  # symmetric: the flip is moot
        shape = (1, 1, -1, 1) if axis == 0 else (1, 1, 1, -1)
        pad = 2 * r - (r - 1) // 2 - 1
        extra = (r - 1) - 2 * ((r - 1) // 2)  # 1 for even r: the output is r n long
        stride, padding, output_padding = ((r, 1), (pad, 0), (extra, 0)) if axis == 0 else \
            ((1, r), (0, pad), (0, extra))
        y = F.conv_transpose2d(y, kernel.reshape(shape), stride=stride, padding=padding,
                               output_padding=output_padding)
    return y.reshape(b, c, h * ratios[0], w * ratios[1])


class BilinearUpsampling(nn.Module):
    """Bilinear upsampling by ``scale`` (or, with ``scale=None``, to the ``size`` passed to
    ``forward``) in one of :data:`UPSAMPLING_MODES`. The mode is also a persistent buffer
    (``theano``, a uint8 0 or 1: gloo broadcasts it under DDP), so it travels with the weights
    through ``state_dict``: a model
    that loaded the original's weights keeps sampling as Theano did after a checkpoint, a
    cache or a fine-tuning start (:func:`set_upsampling`)."""

    def __init__(self, *, scale: int | None = None, mode: str = "torch"):
        super().__init__()
        self.scale = scale
        self.register_buffer("theano", torch.tensor(0, dtype=torch.uint8))
        self.mode = mode

    @property
    def mode(self) -> str:
        return self._mode

    @mode.setter
    def mode(self, value: str) -> None:
        if value not in UPSAMPLING_MODES:
            raise ValueError(f"upsampling mode must be one of {', '.join(UPSAMPLING_MODES)}, "
                             f"got {value!r}")
        self._mode = value
        self.theano.fill_(int(value == "theano"))

    def _load_from_state_dict(self, *args, **kwargs) -> None:
        super()._load_from_state_dict(*args, **kwargs)
        self._mode = "theano" if bool(self.theano) else "torch"

    def forward(self, x: torch.Tensor, size: Sequence[int] | None = None) -> torch.Tensor:
        if size is None:
            if self.scale is None:
                raise ValueError("BilinearUpsampling without a scale needs the output size")
            if self._mode == "torch":  # as nn.Upsample(scale_factor=scale) computes it
                return F.interpolate(x, scale_factor=self.scale, mode="bilinear",
                                     align_corners=False)
            size = (x.shape[-2] * self.scale, x.shape[-1] * self.scale)
        return upsample_to(x, size, self._mode)

    def extra_repr(self) -> str:
        return f"scale={self.scale}, mode={self._mode!r}"


def set_upsampling(model: nn.Module, mode: str) -> int:
    """Set every :class:`BilinearUpsampling` layer of ``model`` to ``mode``.

    Returns:
        the number of layers set.
    """
    if mode not in UPSAMPLING_MODES:
        raise ValueError(f"upsampling mode must be one of {', '.join(UPSAMPLING_MODES)}, "
                         f"got {mode!r}")
    layers = [m for m in model.modules() if isinstance(m, BilinearUpsampling)]
    for layer in layers:
        layer.mode = mode
    return len(layers)


def upsampling_modes(model: nn.Module) -> set[str]:
    """The modes of ``model``'s :class:`BilinearUpsampling` layers."""
    return {m.mode for m in model.modules() if isinstance(m, BilinearUpsampling)}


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
