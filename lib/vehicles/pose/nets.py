"""The encoder of Fig. 4.15: five stride-2 convolutions (5x5, 5x5, 5x5, 3x3, 3x3), each followed
by a leaky ReLU (alpha 0.2), flattened into two fully connected branches, one for the class
(sedan / SUV / cargo, Eq. 4.12's logits) and one for the pose (Eq. 4.11).

The pose branch regresses, per axis x, y, z, the cosine of the ZYX Euler angle and the
translation (the thesis's head, ``angles="cos"``: an angle in [0, pi], so +a and -a collapse),
or the cosine and the sine (``angles="cos_sin"``, the default, the reference's labelled choice:
the azimuth covers the whole circle here). The angles and the translation are composed into
``[R t]`` by :func:`vehicles.pose.geometry.pose_matrix`, always a valid roto-translation.
Filter counts and widths are not in the thesis: ``channels`` and ``hidden`` are ours.
"""

from __future__ import annotations

import torch
from torch import nn

from .geometry import pose_matrix

KERNELS: tuple[int, ...] = (5, 5, 5, 3, 3)
ANGLE_HEADS: tuple[str, ...] = ("cos_sin", "cos")


class Encoder(nn.Module):
    """Fig. 4.15 on a ``(B, 1, S, S)`` mask.

    Args:
        input_px: the mask's side S (a multiple of 32 keeps every stride exact).
        channels: filters of the five convolutions.
        hidden: width of each branch's hidden layer.
        classes: clusters (3).
        angles: :data:`ANGLE_HEADS`.
        dropout: after every dense hidden layer (thesis 0.5).
        translation_scale: the pose branch predicts ``t / translation_scale``.
    """

    def __init__(self, *, input_px: int = 64, channels: tuple[int, ...] = (32, 64, 128, 256, 512),
                 hidden: int = 1024, classes: int = 3, angles: str = "cos_sin",
                 dropout: float = 0.5, translation_scale: float = 10.0) -> None:
        super().__init__()
        if angles not in ANGLE_HEADS:
            raise ValueError(f"angles must be one of {ANGLE_HEADS}")
        layers: list[nn.Module] = []
        c_in, side = 1, input_px
        for c, k in zip(channels, KERNELS, strict=True):
            layers += [nn.Conv2d(c_in, c, k, stride=2, padding=k // 2), nn.LeakyReLU(0.2)]
            c_in, side = c, (side + 1) // 2
        self.features = nn.Sequential(*layers, nn.Flatten())
        flat = c_in * side * side
        self.angles = angles
        self.translation_scale = float(translation_scale)
        n_pose = (6 if angles == "cos_sin" else 3) + 3

        def branch(n_out: int) -> nn.Sequential:
            return nn.Sequential(nn.Linear(flat, hidden), nn.LeakyReLU(0.2), nn.Dropout(dropout),
                                 nn.Linear(hidden, n_out))

        self.classify = branch(classes)
        self.pose = branch(n_pose)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Returns the class logits ``(B, classes)``, the angles ``(B, 3)`` (radians) and the
        translations ``(B, 3)`` (scene units)."""
        f = self.features(x)
        p = self.pose(f)
        if self.angles == "cos_sin":
            angles = torch.atan2(p[:, 3:6], p[:, 0:3])
            t = p[:, 6:9]
        else:
            angles = torch.arccos(torch.tanh(p[:, 0:3]) * (1 - 1e-6))
            t = p[:, 3:6]
        return self.classify(f), angles, t * self.translation_scale


def pose_of(angles: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """``(B, 3, 4)`` [R t] of the encoder's outputs."""
    return pose_matrix(angles, translation)


def trainable_parameters(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters() if p.requires_grad)


#: The nano-CNN of Sec. 4.3.4 (l.1339): (filters, kernel) per layer, each followed by a ReLU.
NANO_LAYERS: tuple[tuple[int, int], ...] = ((10, 5), (10, 5), (10, 3), (1, 3))
#: The nano-CNN's last bias at initialisation (:class:`NanoCNN`).
LAST_BIAS = 0.1


class NanoCNN(nn.Module):
    """The renderer's post-processing of Sec. 4.3.4: ``c10 5x5, c10 5x5, c10 3x3, c1 3x3``, each
    a convolution followed by a ReLU ("same" zero padding, ours: the thesis does not say), on
    the raw output ``g`` ``(B, 1, H, W)`` -> ``(B, 1, H, W)``. Fully convolutional, so one net
    serves every resolution. Trained apart once (:mod:`.post`), then frozen.

    The last layer's bias starts at ``LAST_BIAS`` (ours): with PyTorch's default initialisation
    the final ReLU can start closed on every pixel, and then no gradient ever reaches the net
    (seen on the ci world: an all-zero output after the fit)."""

    def __init__(self, layers: tuple[tuple[int, int], ...] = NANO_LAYERS) -> None:
        super().__init__()
        mods: list[nn.Module] = []
        c_in = 1
        for c, k in layers:
            mods += [nn.Conv2d(c_in, c, k, padding=k // 2), nn.ReLU()]
            c_in = c
        self.net = nn.Sequential(*mods)
        with torch.no_grad():
            mods[-2].bias.fill_(LAST_BIAS)

    def forward(self, raw: torch.Tensor) -> torch.Tensor:
        return self.net(raw)


def frozen(net: nn.Module) -> nn.Module:
    """``net`` in eval mode with every parameter's gradient off (returned for chaining)."""
    net.eval()
    for p in net.parameters():
        p.requires_grad_(False)
    return net
