"""SDPN (Fig. 4.10, Sec. 4.2.3), the parameter-matched MLP baseline (Sec. 4.2.4) and the
appearance branches, in torch.

* **SDPN**: an appearance branch over the frontal crop ``(B, 3, S, S)`` giving ``(B, F)``
  features; a coordinate encoder over the frontal box ``(B, 4)`` (fractions, not re-centred, as
  the original code) of fully connected layers ``encoder`` (thesis 256, 256, 256); their
  concatenation ``(B, F + 256)``; a decoder ``decoder`` (thesis 1024, 1024, 512, 256, 128) and a
  last layer of 4 units with tanh: the bird's-eye box in ``[-1, 1]``. ReLU everywhere else;
  dropout (thesis 0.25) after every fully connected layer but the last (the thesis's wording;
  the original code drops out after the first two encoder layers only).
* **Appearance branches.** The thesis uses an ImageNet ResNet50, top layer removed, frozen
  (F = 2048). No such weights can be had here, so the default is :class:`SmallCNN`, a few
  convolutional blocks trained from scratch with the rest (**a substitute**: numbers with it are
  not comparable with the thesis's). :class:`ResNet50` is the torchvision layout (the same
  parameter names), so a user's torchvision-style ImageNet state dict loads into it
  (:func:`load_resnet50`), frozen.
* **MLP**: fully connected from the 4 coordinates to the 4 outputs, no image: a first hidden
  layer sized so that its trainable parameters match SDPN's (:func:`matched_mlp_widths`), then
  SDPN's decoder widths; ReLU, dropout, tanh as SDPN.

``width_scale`` multiplies every hidden width (1: the thesis's sizes; small on the smoke profile).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from torch import nn

#: Fig. 4.10's widths.
ENCODER: tuple[int, ...] = (256, 256, 256)
DECODER: tuple[int, ...] = (1024, 1024, 512, 256, 128)
DROPOUT = 0.25
#: ImageNet's mean and standard deviation per RGB channel (fractions of 255).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def scaled(widths: Sequence[int], scale: float) -> tuple[int, ...]:
    return tuple(max(4, int(round(w * scale))) for w in widths)


def dense_stack(n_in: int, widths: Sequence[int], dropout: float) -> tuple[nn.Sequential, int]:
    """Linear + ReLU + Dropout per width; returns the stack and its output width."""
    layers: list[nn.Module] = []
    for w in widths:
        layers += [nn.Linear(n_in, w), nn.ReLU(inplace=True), nn.Dropout(dropout)]
        n_in = w
    return nn.Sequential(*layers), n_in


def trainable_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


class SmallCNN(nn.Module):
    """The substitute appearance branch: ``blocks`` of 3x3 convolution, batch norm, ReLU and 2x2
    max pooling, then a global average: ``(B, 3, S, S)`` -> ``(B, channels[-1])``."""

    def __init__(self, channels: Sequence[int] = (16, 32, 64, 64)):
        super().__init__()
        layers: list[nn.Module] = []
        n_in = 3
        for c in channels:
            layers += [nn.Conv2d(n_in, c, 3, padding=1, bias=False), nn.BatchNorm2d(c),
                       nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            n_in = c
        self.features = nn.Sequential(*layers)
        self.out_features = n_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x).mean(dim=(2, 3))


class _Bottleneck(nn.Module):
    """ResNet's bottleneck (1x1, 3x3 with the stride, 1x1 to 4x width), torchvision's names."""

    def __init__(self, n_in: int, width: int, stride: int):
        super().__init__()
        out = width * 4
        self.conv1 = nn.Conv2d(n_in, width, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, stride=stride, padding=1, bias=False)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3 = nn.Conv2d(width, out, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(out)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = (nn.Sequential(nn.Conv2d(n_in, out, 1, stride=stride, bias=False),
                                         nn.BatchNorm2d(out))
                           if stride != 1 or n_in != out else None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        return self.relu(y + (x if self.downsample is None else self.downsample(x)))


class ResNet50(nn.Module):
    """ResNet50 without its classifier (torchvision's layer names, stride on the 3x3):
    ``(B, 3, H, W)`` -> ``(B, 2048)`` (global average). Thesis input: 224x224."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        n_in = 64
        for k, (blocks, width, stride) in enumerate(((3, 64, 1), (4, 128, 2), (6, 256, 2),
                                                     (3, 512, 2)), start=1):
            layer = []
            for b in range(blocks):
                layer.append(_Bottleneck(n_in, width, stride if b == 0 else 1))
                n_in = width * 4
            setattr(self, f"layer{k}", nn.Sequential(*layer))
        self.out_features = n_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        x = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return x.mean(dim=(2, 3))


def load_resnet50(path: str | Path) -> ResNet50:
    """A :class:`ResNet50` with a torchvision-style state dict (``torch.save(model.state_dict())``
    of ``torchvision.models.resnet50``; the classifier ``fc.*`` is dropped), frozen, in eval mode.

    Raises:
        RuntimeError: when a parameter is missing or unexpected (torch's strict load).
    """
    state = torch.load(Path(path), map_location="cpu", weights_only=True)
    state = {k.removeprefix("module."): v for k, v in state.items() if not k.startswith("fc.")}
    net = ResNet50()
    net.load_state_dict(state, strict=True)
    for p in net.parameters():
        p.requires_grad_(False)
    return net.eval()


class SDPN(nn.Module):
    """Fig. 4.10 (module docstring). ``appearance`` None: the first input is already its
    features ``(B, feature_dim)`` (a frozen branch computed once)."""

    def __init__(self, appearance: nn.Module | None, *, feature_dim: int | None = None,
                 encoder: Sequence[int] = ENCODER, decoder: Sequence[int] = DECODER,
                 dropout: float = DROPOUT, encoder_dropout: float | None = None):
        super().__init__()
        self.appearance = appearance
        f = appearance.out_features if appearance is not None else feature_dim
        if f is None:
            raise ValueError("feature_dim is needed without an appearance branch")
        self.encoder, e = dense_stack(4, encoder,
                                      dropout if encoder_dropout is None else encoder_dropout)
        body, d = dense_stack(f + e, decoder, dropout)
        self.decoder = nn.Sequential(*body, nn.Linear(d, 4), nn.Tanh())

    def forward(self, image: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        """``(B, 3, S, S)`` crops (or ``(B, F)`` features) and ``(B, 4)`` frontal boxes ->
        ``(B, 4)`` bird's-eye boxes in [-1, 1]."""
        features = self.appearance(image) if self.appearance is not None else image
        return self.decoder(torch.cat([features, self.encoder(boxes)], dim=1))


class MLP(nn.Module):
    """The "MLP" baseline: ``(B, 4)`` frontal boxes -> ``(B, 4)`` bird's-eye boxes in [-1, 1]."""

    def __init__(self, widths: Sequence[int], dropout: float = DROPOUT):
        super().__init__()
        body, d = dense_stack(4, widths, dropout)
        self.net = nn.Sequential(*body, nn.Linear(d, 4), nn.Tanh())

    def forward(self, image: torch.Tensor | None, boxes: torch.Tensor) -> torch.Tensor:
        return self.net(boxes)


def matched_mlp_widths(target: int, decoder: Sequence[int]) -> tuple[int, ...]:
    """``(w, *decoder)`` with the first width ``w`` chosen so that the MLP's trainable
    parameters come closest to ``target``."""
    rest = 0
    for a, b in zip(decoder[:-1], decoder[1:], strict=True):
        rest += a * b + b
    rest += decoder[-1] * 4 + 4
    # 4 -> w (5w) and w -> decoder[0] (w * d0 + d0)
    w = max(1, round((target - rest - decoder[0]) / (5 + decoder[0])))
    return (w, *decoder)


def build(kind: str, *, width_scale: float = 1.0, cnn_channels: Sequence[int] = (16, 32, 64, 64),
          dropout: float = DROPOUT, encoder_dropout: float | None = None,
          resnet50_weights: str = "") -> nn.Module:
    """``"sdpn"`` (with :class:`SmallCNN` or, given ``resnet50_weights``, a frozen
    :class:`ResNet50`; then the first input is its features) or ``"mlp"`` (matched to the
    SDPN of the same arguments). ``encoder_dropout``: the coordinate encoder's own rate (None:
    ``dropout``, the thesis's every layer)."""
    encoder, decoder = scaled(ENCODER, width_scale), scaled(DECODER, width_scale)
    if resnet50_weights:
        sdpn = SDPN(None, feature_dim=2048, encoder=encoder, decoder=decoder, dropout=dropout,
                    encoder_dropout=encoder_dropout)
    else:
        sdpn = SDPN(SmallCNN(scaled(cnn_channels, width_scale)), encoder=encoder,
                    decoder=decoder, dropout=dropout, encoder_dropout=encoder_dropout)
    if kind == "sdpn":
        return sdpn
    if kind == "mlp":
        return MLP(matched_mlp_widths(trainable_parameters(sdpn), decoder), dropout)
    raise ValueError(f"unknown network {kind!r}: sdpn or mlp")
