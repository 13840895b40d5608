"""The encoder's fit (Sec. 4.3.3's training details) and its cached predictions.

Loss: Eq. 4.11's mean squared error between the predicted and the true ``[R t]`` (the
translation divided by the encoder's ``translation_scale`` so that both parts weigh alike) plus
Eq. 4.12's cross-entropy over the three families. Adam with weight decay on the feature
extractor only (the thesis's L2 regularisation there), minibatches by a seeded permutation every
epoch; the best epoch on the validation images is kept and training stops after ``patience``
epochs without a better one. The thesis trains "until convergence" at lr 1e-5, batch 64; the
learning rate here is a setting (a larger one converges within a CPU budget).

The device: the first CUDA GPU when there is one, else the CPU (:func:`device`).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from dreyeve.study.cache import array_digest, cached_table, make_key
from dreyeve.study.progress import progress_bar

from . import code_version
from .data import PoseViews, resized


@dataclass(frozen=True)
class EncoderSettings:
    """The encoder and its fit (part of every cache key).

    Attributes:
        input_px: side of the mask the encoder sees.
        channels: filters of the five convolutions (thesis: unspecified).
        hidden: width of each branch's hidden layer (thesis: unspecified).
        angles: the pose head, ``"cos_sin"`` or the thesis's ``"cos"`` (:mod:`.nets`).
        dropout: after every dense hidden layer (thesis 0.5).
        weight_decay: L2 on the feature extractor (thesis: a value unspecified).
        learning_rate: Adam's (thesis 1e-5).
        batch_size: images per step (thesis 64).
        epochs: most epochs.
        patience: epochs without a better validation loss before stopping.
        translation_scale: the pose branch predicts ``t / translation_scale``.
        seed: initial weights and minibatches.
    """

    input_px: int = 64
    channels: tuple[int, ...] = (32, 64, 128, 256, 512)
    hidden: int = 1024
    angles: str = "cos_sin"
    dropout: float = 0.5
    weight_decay: float = 1e-4
    learning_rate: float = 1e-3
    batch_size: int = 64
    epochs: int = 40
    patience: int = 8
    translation_scale: float = 10.0
    seed: int = 0


def device():
    """The first CUDA device when available, else the CPU."""
    import torch

    return torch.device("cuda:0" if torch.cuda.is_available() else "cpu")


def build(s: EncoderSettings):
    from .nets import Encoder

    return Encoder(input_px=s.input_px, channels=s.channels, hidden=s.hidden, angles=s.angles,
                   dropout=s.dropout, translation_scale=s.translation_scale)


def _loss(net, x, family, pose, scale):
    import torch.nn.functional as F  # noqa: N812

    from .nets import pose_of

    logits, angles, t = net(x)
    pred = pose_of(angles, t / scale)
    true = torch_cat_pose(pose, scale)
    return ((pred - true) ** 2).mean(dim=(1, 2)).mean() + F.cross_entropy(logits, family)


def torch_cat_pose(pose, scale):
    """``(B, 4, 4)`` true poses -> ``(B, 3, 4)`` [R t / scale]."""
    import torch

    return torch.cat([pose[:, :3, :3], pose[:, :3, 3:] / scale], -1)


def fit(s: EncoderSettings, views: PoseViews, *, progress: bool = True) -> tuple[object, dict]:
    """Train on the ``train`` rows of ``views``, stopping on its ``val`` rows.

    Returns:
        the network (best epoch, eval mode, on :func:`device`) and its history: ``epochs``,
        ``best_epoch``, ``best_val_loss``, ``train_loss`` (last), ``seconds``, ``parameters``.
    """
    import torch

    from .nets import trainable_parameters

    torch.manual_seed(s.seed)
    dev = device()
    net = build(s).to(dev)
    x = torch.from_numpy(resized(views.masks, s.input_px)[:, None])
    fam = torch.from_numpy(views.family.astype(np.int64))
    pose = torch.from_numpy(views.poses.astype(np.float32))
    train = np.flatnonzero(views.split == "train")
    val = np.flatnonzero(views.split == "val")
    if len(val) == 0:
        val = train
    decay = [p for n, p in net.named_parameters() if n.startswith("features")]
    rest = [p for n, p in net.named_parameters() if not n.startswith("features")]
    opt = torch.optim.Adam([{"params": decay, "weight_decay": s.weight_decay},
                            {"params": rest, "weight_decay": 0.0}], lr=s.learning_rate)
    rng = np.random.default_rng([s.seed, 151])

    def loss_on(rows: np.ndarray) -> float:
        net.eval()
        total = 0.0
        with torch.no_grad():
            for i in range(0, len(rows), 256):
                r = torch.from_numpy(rows[i:i + 256])
                total += float(_loss(net, x[r].to(dev), fam[r].to(dev), pose[r].to(dev),
                                     s.translation_scale)) * len(r)
        return total / max(1, len(rows))

    best, best_loss, best_epoch, stale, last, epoch = None, np.inf, 0, 0, np.nan, 0
    started = time.perf_counter()
    bar = progress_bar(range(s.epochs), desc="fit encoder", enabled=progress, leave=False)
    for epoch in bar:
        net.train()
        order = rng.permutation(train)
        losses = []
        for i in range(0, len(order), s.batch_size):
            r = torch.from_numpy(order[i:i + s.batch_size])
            opt.zero_grad()
            loss = _loss(net, x[r].to(dev), fam[r].to(dev), pose[r].to(dev),
                         s.translation_scale)
            loss.backward()
            opt.step()
            losses.append(loss.detach().item())
        last = float(np.mean(losses)) if losses else np.nan
        v = loss_on(val)
        if v < best_loss:
            best, best_loss, best_epoch, stale = copy.deepcopy(net.state_dict()), v, epoch, 0
        else:
            stale += 1
            if stale >= s.patience:
                break
    bar.close()
    if best is not None:
        net.load_state_dict(best)
    net.eval()
    return net, {"epochs": epoch + 1, "best_epoch": best_epoch + 1, "best_val_loss": best_loss,
                 "train_loss": last, "seconds": time.perf_counter() - started,
                 "parameters": trainable_parameters(net)}


def predict(net, masks: np.ndarray, input_px: int) -> pd.DataFrame:
    """The encoder on ``(N, S, S)`` masks: ``p_0..p_2`` (class probabilities), ``family``
    (argmax), ``a, b, c`` (ZYX angles, radians), ``tx, ty, tz``."""
    import torch

    dev = next(net.parameters()).device
    x = torch.from_numpy(resized(masks, input_px)[:, None])
    out = []
    with torch.no_grad():
        for i in range(0, len(x), 256):
            logits, angles, t = net(x[i:i + 256].to(dev))
            out.append(np.concatenate([torch.softmax(logits, 1).cpu().numpy(),
                                       angles.cpu().numpy(), t.cpu().numpy()], 1))
    arr = np.concatenate(out) if out else np.zeros((0, 9))
    table = pd.DataFrame(arr.astype(float), columns=["p_0", "p_1", "p_2", "a", "b", "c",
                                                     "tx", "ty", "tz"])
    table.insert(3, "family", table[["p_0", "p_1", "p_2"]].to_numpy().argmax(1))
    return table


def predictions(s: EncoderSettings, train_views: PoseViews, eval_views: PoseViews, *,
                progress: bool = True) -> pd.DataFrame:
    """The encoder fitted on ``train_views`` (its ``train`` rows; ``val`` rows stop it) and
    applied to ``eval_views``; cached by both views' data, the settings and the code.

    Returns:
        :func:`predict`'s table, one row per ``eval_views`` row, with the fit's ``epochs``,
        ``best_epoch``, ``best_val_loss``, ``seconds``, ``parameters`` repeated on every row.
    """
    def digest(v: PoseViews) -> str:
        return make_key(code="pose-views", masks=array_digest(v.masks.astype(np.uint8)),
                        poses=array_digest(v.poses.astype(np.float64)),
                        family=array_digest(v.family.astype(np.int64)),
                        split=array_digest(v.split.astype("U5")))

    key = make_key(code=code_version(), settings=dataclasses.asdict(s),
                   train=digest(train_views), eval=digest(eval_views))

    def compute() -> pd.DataFrame:
        net, history = fit(s, train_views, progress=progress)
        table = predict(net, eval_views.masks, s.input_px)
        for name in ("epochs", "best_epoch", "best_val_loss", "seconds", "parameters"):
            table[name] = float(history[name])
        return table

    return cached_table("pose/encoder", key, compute, columns=["family", "a", "b", "c", "tx"])
