"""The nano-CNN's fit (Sec. 4.3.4): trained apart once to turn the rasterizer's raw output
into the hard silhouette, then frozen.

The thesis gives the layers only. Ours (each a setting of :class:`NanoSettings`): the input is
the raw output ``g`` (Eq. 4.14, the ``triangles`` widest triangles of each training model's
render mesh, :mod:`.render_mesh`) at a pose of the grid rig; the target is pyvista's hard
silhouette of the same model and pose (the world's mask, area-averaged to the render's side);
the loss is the mean squared error; Adam; the resolutions are drawn in turn from
``resolutions`` (the net is fully convolutional, and Table 4.4 renders at several sides). Only
training models are used. The fitted weights are cached by the data's digest, the settings and
this room's code.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dreyeve.study.progress import progress_bar

from . import code_version


@dataclass(frozen=True)
class NanoSettings:
    """Attributes:
        resolutions: render sides the training batches cycle through (px).
        triangles: widest triangles rendered (thesis 1000).
        steps: Adam steps.
        batch: poses per step.
        learning_rate: Adam's.
        seed: initial weights and the batches.
    """

    resolutions: tuple[int, ...] = (32, 64)
    triangles: int = 1000
    steps: int = 300
    batch: int = 16
    learning_rate: float = 3e-3
    seed: int = 0


def training_pairs(meshes: np.ndarray, poses: np.ndarray, masks: np.ndarray, K: np.ndarray,
                   resolution: int, *, device=None):
    """``(raw, target)`` ``(N, 1, R, R)`` float32 tensors: the raw output of ``meshes``
    ``(N, T, 3, 3)`` at ``poses`` and the masks area-averaged to ``R`` px."""
    import torch

    from .data import resized
    from .rasterizer import render, scaled_K

    dev = device or torch.device("cpu")
    k = torch.tensor(scaled_K(K, resolution / masks.shape[-1]), dtype=torch.float32, device=dev)
    with torch.no_grad():
        raw = render(torch.tensor(meshes, dtype=torch.float32, device=dev),
                     torch.tensor(poses, dtype=torch.float32, device=dev), k, resolution,
                     resolution)
    return raw[:, None], torch.tensor(resized(masks, resolution)[:, None], device=dev)


def fit(meshes: np.ndarray, poses: np.ndarray, masks: np.ndarray, K: np.ndarray,
        s: NanoSettings, *, device=None, progress: bool = True):
    """Train the nano-CNN on examples ``(N, T, 3, 3)`` meshes, ``(N, 4, 4)`` poses, ``(N, S,
    S)`` masks. Returns the frozen net and its history (``loss_first``, ``loss_last``: the mean
    squared error of the first and last tenth of the steps; ``mse_squash``: that of
    ``tanh(g / 0.5)`` on the same pairs, for comparison)."""
    import torch

    from .nets import NanoCNN, frozen

    dev = device or torch.device("cpu")
    torch.manual_seed(s.seed)
    net = NanoCNN().to(dev)
    pairs = {r: training_pairs(meshes, poses, masks, K, r, device=dev) for r in s.resolutions}
    opt = torch.optim.Adam(net.parameters(), lr=s.learning_rate)
    rng = np.random.default_rng([s.seed, 191])
    losses = []
    for step in progress_bar(range(s.steps), desc="fit nano-CNN", enabled=progress,
                             leave=False):
        raw, target = pairs[s.resolutions[step % len(s.resolutions)]]
        rows = torch.from_numpy(rng.integers(0, len(raw), s.batch)).to(dev)
        loss = ((net(raw[rows]) - target[rows]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    tenth = max(1, s.steps // 10)
    with torch.no_grad():
        squash = float(np.mean([((torch.tanh(r / 0.5) - t) ** 2).mean().item()
                                for r, t in pairs.values()]))
    return frozen(net), {"loss_first": float(np.mean(losses[:tenth])),
                         "loss_last": float(np.mean(losses[-tenth:])), "mse_squash": squash}


def fitted(meshes: np.ndarray, poses: np.ndarray, masks: np.ndarray, K: np.ndarray,
           s: NanoSettings, *, device=None, progress: bool = True):
    """:func:`fit`, cached (its weights and history). Returns the frozen net (on ``device``)
    and the history."""
    import torch

    from dreyeve.study.cache import array_digest, cached_array, make_key

    from .nets import NanoCNN, frozen

    key = make_key(code=code_version(), settings=dataclasses.asdict(s),
                   meshes=array_digest(np.asarray(meshes, np.float32)),
                   poses=array_digest(np.asarray(poses, np.float64)),
                   masks=array_digest(np.asarray(masks, np.uint8)),
                   K=array_digest(np.asarray(K, np.float64)))
    net = NanoCNN()
    shapes = [p.shape for p in net.parameters()]

    def compute() -> np.ndarray:
        trained, hist = fit(meshes, poses, masks, K, s, device=device, progress=progress)
        flat = [p.detach().cpu().numpy().ravel() for p in trained.parameters()]
        return np.concatenate([*flat, [hist["loss_first"], hist["loss_last"],
                                       hist["mse_squash"]]]).astype(np.float64)

    arr = cached_array("pose/nano_cnn", key, compute, finite=True)
    offset = 0
    with torch.no_grad():
        for p, shape in zip(net.parameters(), shapes, strict=True):
            size = int(np.prod(shape))
            p.copy_(torch.tensor(arr[offset:offset + size].reshape(shape)))
            offset += size
    history = dict(zip(("loss_first", "loss_last", "mse_squash"), arr[offset:], strict=True))
    dev = device or torch.device("cpu")
    return frozen(net.to(dev)), history
