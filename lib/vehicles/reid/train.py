"""The triplet network's fit (Sec. 4.1.2's training details) and the cached embeddings.

Each epoch draws ``triplets_per_epoch`` triplets afresh (Eq. 4.3, :func:`.labels.sample_triplets`)
and steps SGD (thesis: batch 64, lr 0.01, 10 epochs, d = 100) on the hinge loss of Eq. 4.4
through one shared embedding. Crops get a random horizontal flip and a small brightness change
(a choice: the thesis does not say). Deterministic for a seed on the CPU; on a GPU when one is
available (cuDNN's kernels may then differ in the last bits).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from dreyeve.study.cache import array_digest, cached_array, make_key
from dreyeve.study.progress import progress_bar

from . import code_version
from .labels import sample_triplets


@dataclass(frozen=True)
class TrainSettings:
    """How the embedding is built and fitted; part of every cache key.

    Attributes:
        backbone: ``small`` (the substitute) or ``vgg16`` (:mod:`.nets`).
        weights: a state dict file loaded before training (empty: random initialisation).
        d: embedding size (thesis 100).
        width: the small CNN's first channel count.
        epochs: epochs (thesis 10).
        batch_size: triplets per step (thesis 64).
        lr: SGD learning rate (thesis 0.01).
        momentum: SGD momentum (thesis: Keras's default 0).
        margin: gamma of Eq. 4.4 (thesis: unspecified).
        loss: ``hinge`` (Eq. 4.4) or ``released`` (the released code's sigmoid MSE).
        triplets_per_epoch: triplets drawn per epoch.
        negatives: ``sequence`` (the thesis's per-video negatives) or ``any``.
        seed: seed of the initialisation, the triplets and the augmentation.
        threads: CPU threads of the fit (1: fastest on a shared 2-core machine; not a key part).
    """

    backbone: str = "small"
    weights: str = ""
    d: int = 100
    width: int = 32
    epochs: int = 10
    batch_size: int = 64
    lr: float = 0.01
    momentum: float = 0.9
    margin: float = 0.2
    loss: str = "hinge"
    triplets_per_epoch: int = 6400
    negatives: str = "sequence"
    seed: int = 0
    threads: int = 1


def device():
    """The first CUDA device when available, else the CPU."""
    import torch

    return torch.device("cuda:0" if torch.cuda.is_available() else "cpu")


def standardised(crops: np.ndarray) -> np.ndarray:
    """``(N, S, S, 3)`` uint8 RGB -> ``(N, 3, S, S)`` float32 in about [-1, 1]."""
    return (np.ascontiguousarray(crops.transpose(0, 3, 1, 2)).astype(np.float32) - 127.5) / 127.5


def fit(crops: np.ndarray, labels: np.ndarray, groups: np.ndarray, s: TrainSettings, *,
        train: bool = True, progress: bool = True):
    """The embedding network fitted on triplets of ``labels`` (``train=False``: as initialised,
    the untrained baseline). Returns the network (on the CPU, in eval mode) and the mean loss
    of each epoch."""
    import torch

    from .nets import build

    torch.manual_seed(s.seed)
    net = build(s.backbone, s.d, s.width, s.weights)
    losses: list[float] = []
    previous = torch.get_num_threads()
    if s.threads:
        torch.set_num_threads(s.threads)
    try:
        if train:
            losses = _train(net, crops, labels, groups, s, progress)
    finally:
        torch.set_num_threads(previous)
    return net.cpu().eval(), losses


def _train(net, crops: np.ndarray, labels: np.ndarray, groups: np.ndarray, s: TrainSettings,
           progress: bool) -> list[float]:
    import torch

    from .nets import released_loss, triplet_loss

    losses: list[float] = []
    dev = device()
    net = net.to(dev).train()
    opt = torch.optim.SGD(net.parameters(), lr=s.lr, momentum=s.momentum)
    loss_fn = triplet_loss if s.loss == "hinge" else released_loss
    x = torch.from_numpy(standardised(crops))
    rng = np.random.default_rng([s.seed, 229])
    bar = progress_bar(range(s.epochs), desc="triplet fit", enabled=progress, leave=False)
    for epoch in bar:
        triplets = sample_triplets(labels, groups, s.triplets_per_epoch,
                                   s.seed * 1000 + epoch, negatives=s.negatives)
        total = 0.0
        for start in range(0, len(triplets), s.batch_size):
            batch = triplets[start:start + s.batch_size].reshape(-1)
            xb = x[batch].clone()
            flip = torch.from_numpy(rng.random(len(batch)) < 0.5)
            xb[flip] = xb[flip].flip(3)
            gain = torch.from_numpy(rng.uniform(0.85, 1.15, len(batch)).astype(np.float32))
            xb = (xb * gain[:, None, None, None]).to(dev)
            e = net(xb).view(-1, 3, s.d)
            loss = loss_fn(e[:, 0], e[:, 1], e[:, 2], s.margin)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(e)
        losses.append(total / len(triplets))
    return losses


def embed(net, crops: np.ndarray, batch: int = 256) -> np.ndarray:
    """``(N, d)`` float32 embeddings of ``crops``."""
    import torch

    x = torch.from_numpy(standardised(crops))
    with torch.no_grad():
        return np.concatenate([net(x[k:k + batch]).numpy() for k in range(0, len(x), batch)]
                              or [np.zeros((0, net.head.out_features), np.float32)])


def embeddings(crops: np.ndarray, labels: np.ndarray, groups: np.ndarray, s: TrainSettings,
               *, train: bool = True, progress: bool = True) -> tuple[np.ndarray, list[float]]:
    """The embeddings of every crop by a network fitted on ``labels`` (or untrained), cached by
    the crops, labels, settings and code, and the fit's mean loss per epoch (cached beside
    them, so a cached run draws the same curves; empty for the untrained network)."""
    losses: list[float] = []

    def compute() -> np.ndarray:
        net, fitted = fit(crops, labels, groups, s, train=train, progress=progress)
        losses.extend(fitted)
        return embed(net, crops)

    def compute_losses() -> np.ndarray:
        if not losses:  # embeddings cached before their losses were: fit once more
            losses.extend(fit(crops, labels, groups, s, train=True, progress=progress)[1])
        return np.asarray(losses, dtype=np.float64)

    settings = {k: v for k, v in dataclasses.asdict(s).items() if k != "threads"}
    key = make_key(code=code_version(), kind="embeddings", crops=array_digest(crops),
                   labels=array_digest(np.asarray(labels)),
                   groups=array_digest(np.asarray(groups)), train=train, settings=settings)
    out = cached_array("reid/embeddings", key, compute, shape=(len(crops), s.d),
                       dtype=np.float32, finite=True)
    if not train:
        return out, []
    curve = cached_array("reid/losses", key, compute_losses, shape=(s.epochs,),
                         dtype=np.float64, finite=True)
    return out, [float(v) for v in curve]
