"""The networks of Sec. 4.4, sized for a CPU.

* :class:`ICN`: the image-completion network, a small U-Net (the thesis's ICN is an
  encoder-decoder with residual blocks, Sec. 4.4.2; ours keeps its input, its nearest-neighbour
  upsampling + convolution decoder, instance normalisation and tanh output, adds skip
  connections and narrows every layer). Input ``(B, 21, S, S)``: the 2.5-D sketch (3), the
  appearance prior (3), the five planes' patches (5 x 3); output ``(B, 3, S, S)`` in
  ``[-1, 1]`` (LAB).
* :class:`PatchDiscriminator`: a one-scale PatchGAN (the thesis's has two scales).
* :class:`ViewEncoderDecoder`: the pure-learning competitor, a viewpoint-conditioned
  encoder-decoder (source image and the target view's angles in, target image out; no patches,
  no sketch), our own stand-in for the thesis's parametric competitors (MV3D, TVSN, VUnet).
* :class:`FeatureNet`: a small CNN trained from scratch on the world's renders (family and
  azimuth classes) whose activations feed the perceptual and Frechet distances, a substitute
  for ImageNet's InceptionV3 (no weights can be downloaded here).
"""

from __future__ import annotations

import torch
from torch import nn

#: Input channels of the ICN: sketch, prior, five planes, three each.
ICN_CHANNELS = 21


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, padding_mode="reflect"),
                         nn.InstanceNorm2d(cout, affine=True), nn.ReLU(inplace=True))


class ICN(nn.Module):
    """The image-completion network (module docstring).

    Args:
        width: channels of the first level (then 2x, 4x, 4x).
        in_channels: :data:`ICN_CHANNELS`.
    """

    def __init__(self, *, width: int = 16, in_channels: int = ICN_CHANNELS):
        super().__init__()
        w = width
        self.e0 = nn.Sequential(_block(in_channels, w), _block(w, w))
        self.e1 = _block(w, 2 * w, 2)
        self.e2 = _block(2 * w, 4 * w, 2)
        self.e3 = _block(4 * w, 4 * w, 2)
        self.mid = _block(4 * w, 4 * w)
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.d2 = _block(8 * w, 4 * w)
        self.d1 = _block(6 * w, 2 * w)
        self.d0 = _block(3 * w, w)
        self.out = nn.Conv2d(w, 3, 3, 1, 1, padding_mode="reflect")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 21, S, S)`` -> ``(B, 3, S, S)`` in [-1, 1]; ``S`` a multiple of 8."""
        e0 = self.e0(x)
        e1 = self.e1(e0)
        e2 = self.e2(e1)
        m = self.mid(self.e3(e2))
        d2 = self.d2(torch.cat([self.up(m), e2], 1))
        d1 = self.d1(torch.cat([self.up(d2), e1], 1))
        d0 = self.d0(torch.cat([self.up(d1), e0], 1))
        return torch.tanh(self.out(d0))


class PatchDiscriminator(nn.Module):
    """A PatchGAN: ``(B, 3, S, S)`` -> ``(B, 1, S/4 - 1, S/4 - 1)`` logits of realness."""

    def __init__(self, *, width: int = 16):
        super().__init__()
        w = width
        self.net = nn.Sequential(
            nn.Conv2d(3, w, 4, 2, 1), nn.LeakyReLU(0.2, inplace=True),
            nn.Conv2d(w, 2 * w, 4, 2, 1), nn.InstanceNorm2d(2 * w, affine=True),
            nn.LeakyReLU(0.2, inplace=True),
            nn.Conv2d(2 * w, 1, 4, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


def view_code(azimuth_deg: torch.Tensor, elevation_deg: torch.Tensor) -> torch.Tensor:
    """``(B, 4)``: cos and sin of azimuth and elevation (degrees in, ``(B,)`` each)."""
    a, e = torch.deg2rad(azimuth_deg), torch.deg2rad(elevation_deg)
    return torch.stack([torch.cos(a), torch.sin(a), torch.cos(e), torch.sin(e)], 1)


class ViewEncoderDecoder(nn.Module):
    """The pure-learning competitor (module docstring): ``(B, 3, S, S)`` source image and the
    source and target views' codes (:func:`view_code`, 8 numbers) -> ``(B, 3, S, S)`` in
    [-1, 1].

    Args:
        size: image side ``S`` (a multiple of 16).
        width: channels of the first level (then 2x, 4x, 4x).
        latent: size of the bottleneck vector.
    """

    def __init__(self, *, size: int, width: int = 16, latent: int = 256):
        super().__init__()
        w = width
        self.grid = size // 16
        self.enc = nn.Sequential(_block(3, w, 2), _block(w, 2 * w, 2), _block(2 * w, 4 * w, 2),
                                 _block(4 * w, 4 * w, 2))
        flat = 4 * w * self.grid * self.grid
        self.to_latent = nn.Sequential(nn.Flatten(), nn.Linear(flat, latent), nn.ReLU(True))
        self.from_latent = nn.Sequential(nn.Linear(latent + 8, latent), nn.ReLU(True),
                                         nn.Linear(latent, flat), nn.ReLU(True))
        self.width = w
        up = nn.Upsample(scale_factor=2, mode="nearest")
        self.dec = nn.Sequential(up, _block(4 * w, 4 * w), up, _block(4 * w, 2 * w),
                                 up, _block(2 * w, w), up, _block(w, w),
                                 nn.Conv2d(w, 3, 3, 1, 1, padding_mode="reflect"), nn.Tanh())

    def forward(self, x: torch.Tensor, code: torch.Tensor) -> torch.Tensor:
        z = self.to_latent(self.enc(x))
        h = self.from_latent(torch.cat([z, code], 1))
        return self.dec(h.view(len(x), 4 * self.width, self.grid, self.grid))


class FeatureNet(nn.Module):
    """The from-scratch feature network (module docstring): four stride-2 blocks, global
    average pooling, a family head and an azimuth head.

    Args:
        width: channels of the first block (then 2x, 4x, 4x).
        families, azimuths: classes of the two heads.
    """

    def __init__(self, *, width: int = 16, families: int = 3, azimuths: int = 12):
        super().__init__()
        w = width
        self.blocks = nn.ModuleList([_block(3, w, 2), _block(w, 2 * w, 2),
                                     _block(2 * w, 4 * w, 2), _block(4 * w, 4 * w, 2)])
        self.family = nn.Linear(4 * w, families)
        self.azimuth = nn.Linear(4 * w, azimuths)

    def activations(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Every block's output (``(B, C_l, S / 2^l, S / 2^l)``) for ``(B, 3, S, S)`` RGB in
        [-1, 1]."""
        out = []
        for block in self.blocks:
            x = block(x)
            out.append(x)
        return out

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 4 width)`` pooled features of the last block (the Frechet distance's)."""
        return self.activations(x)[-1].mean(dim=(2, 3))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.features(x)
        return self.family(f), self.azimuth(f)


def trainable_parameters(net: nn.Module) -> int:
    return sum(p.numel() for p in net.parameters() if p.requires_grad)
