"""The embedding networks and the hinge loss of the triplet network (Fig. 4.5, Eq. 4.4).

The triplet network is one embedding network applied to the anchor, the positive and the
negative: its three branches share their weights because they are the same module. Two
embeddings:

* ``small`` (the labelled default): four 3x3 conv blocks (BatchNorm, ReLU, 2x2 max-pool),
  global average pooling and a linear layer of size d, from scratch -- the substitute for the
  thesis's ImageNet VGG-16, which cannot be downloaded here (the released code itself trains a
  VGG-like net from scratch);
* ``vgg16``: VGG-16's convolutional layers in torchvision's layout (so a torchvision ImageNet
  state dict's ``features.*`` keys load into it), global average pooling and a linear layer of
  size d.

Either loads a state dict from a file (``weights``) before training: for ``vgg16`` the ImageNet
``features.*`` entries (others ignored), for ``small`` a whole saved embedding.

The output is L2-normalised (a **choice**: the thesis's margin and the threshold of 3,500 are
in the unknown scale of its released network; on the unit sphere a margin means the same
whatever the run).

Eq. 4.4: d_i = ||f(x_i) - f(x_i+)||^2 - ||f(x_i) - f(x_i-)||^2, L = sum_i max(0, d_i + gamma).
The thesis does not give gamma; 0.2 here (a choice, on unit-norm embeddings). The released
code trains instead with (1 - sigmoid(||e - e-|| - ||e - e+||))^2, un-squared distances and no
margin (the "mean squared error" of l.995); :func:`released_loss` is that loss, offered as an
option.
"""

from __future__ import annotations

import torch
from torch import nn

BACKBONES: tuple[str, ...] = ("small", "vgg16")
#: VGG-16's convolutional configuration (channels; "M": max-pool), torchvision's layout.
VGG16_LAYOUT: tuple = (64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M",
                       512, 512, 512, "M")


class Embedding(nn.Module):
    """Crops ``(N, 3, S, S)`` (standardised) -> unit vectors ``(N, d)``."""

    def __init__(self, backbone: str = "small", d: int = 100, width: int = 32):
        super().__init__()
        layers: list[nn.Module] = []
        if backbone == "small":
            c_in = 3
            for c in (width, 2 * width, 4 * width, 4 * width):
                layers += [nn.Conv2d(c_in, c, 3, padding=1), nn.BatchNorm2d(c),
                           nn.ReLU(inplace=True), nn.MaxPool2d(2, ceil_mode=True)]
                c_in = c
        elif backbone == "vgg16":
            c_in = 3
            for v in VGG16_LAYOUT:
                if v == "M":
                    layers.append(nn.MaxPool2d(2, ceil_mode=True))
                else:
                    layers += [nn.Conv2d(c_in, v, 3, padding=1), nn.ReLU(inplace=True)]
                    c_in = v
        else:
            raise ValueError(f"unknown backbone {backbone!r}; one of {BACKBONES}")
        self.features = nn.Sequential(*layers)
        self.head = nn.Linear(c_in, d)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.features(x).mean(dim=(2, 3))
        return nn.functional.normalize(self.head(z), dim=1)


def build(backbone: str, d: int, width: int, weights: str = "") -> Embedding:
    """An embedding network, with ``weights`` loaded when given (module docstring)."""
    net = Embedding(backbone, d, width)
    if weights:
        state = torch.load(weights, map_location="cpu", weights_only=True)
        if backbone == "vgg16":
            state = {k: v for k, v in state.items() if k.startswith("features.")}
            missing = net.load_state_dict(state, strict=False).missing_keys
            if [k for k in missing if k.startswith("features.")]:
                raise ValueError(f"{weights}: not a VGG-16 of torchvision's layout")
        else:
            net.load_state_dict(state)
    return net


def triplet_loss(anchor: torch.Tensor, positive: torch.Tensor, negative: torch.Tensor,
                 margin: float, reduction: str = "mean") -> torch.Tensor:
    """Eq. 4.4's hinge, summed (``reduction="sum"``, the equation) or averaged over the batch."""
    d = ((anchor - positive) ** 2).sum(1) - ((anchor - negative) ** 2).sum(1)
    loss = torch.clamp(d + margin, min=0.0)
    return loss.sum() if reduction == "sum" else loss.mean()


def released_loss(anchor: torch.Tensor, positive: torch.Tensor, negative: torch.Tensor,
                  margin: float = 0.0, reduction: str = "mean") -> torch.Tensor:
    """The released code's loss (module docstring); ``margin`` is ignored."""
    d_pos = torch.sqrt(((anchor - positive) ** 2).sum(1) + 1e-12)
    d_neg = torch.sqrt(((anchor - negative) ** 2).sum(1) + 1e-12)
    loss = (1.0 - torch.sigmoid(d_neg - d_pos)) ** 2
    return loss.sum() if reduction == "sum" else loss.mean()
