"""Fitting SDPN and the MLP (Sec. 4.2.3's training details) and the cached predictions of all
four models.

Training: bird's-eye targets normalised to ``[-1, 1]`` (``2 * fraction - 1``); mean squared error;
Adam (lr 1e-3, betas 0.9 / 0.999, the thesis's); minibatches drawn by a seeded permutation every
epoch; after each epoch the validation loss (dropout off), the best epoch's weights kept, and
training stopped after ``patience`` epochs without a better one (the thesis gives no batch size,
epochs or stopping rule). Crops enter as RGB fractions minus ImageNet's mean over its standard
deviation (the thesis subtracts the mean only; the deviation is what torchvision weights
expect). A frozen ResNet50's features are computed once per crop.

The device: the first CUDA GPU when there is one, else the CPU (:func:`device`).
"""

from __future__ import annotations

import copy
import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from dreyeve.study.atomic import file_sha256
from dreyeve.study.cache import array_digest, cached_table, make_key
from dreyeve.study.progress import progress_bar

from . import code_version
from .baselines import GridModel, HomographyModel

MODELS: tuple[str, ...] = ("homo", "grid", "mlp", "sdpn")


@dataclass(frozen=True)
class TrainSettings:
    """How the networks are built and fitted, and the grid's cells (part of every cache key).

    Attributes:
        epochs: most epochs; early stopping usually ends sooner.
        batch_size: pairs per step.
        learning_rate: Adam's (thesis 1e-3).
        patience: epochs without a better validation loss before stopping.
        width_scale: multiplies every hidden width (1: Fig. 4.10's).
        cnn_channels: the substitute appearance branch's channels per block.
        crop_px: side of the crops the appearance branch sees (thesis 224).
        dropout: after every fully connected layer but the last (thesis 0.25).
        encoder_dropout: the coordinate encoder's rate; None: ``dropout`` (the thesis's).
        resnet50_weights: a torchvision-style ResNet50 state dict (file) for a frozen ImageNet
            branch instead of the substitute; empty: the substitute.
        grid_rows, grid_cols: the grid baseline's cells (thesis 108 x 192).
        seed: seed of the initial weights, the minibatches and the grid's sampling.
    """

    epochs: int = 60
    batch_size: int = 64
    learning_rate: float = 1e-3
    patience: int = 8
    width_scale: float = 1.0
    cnn_channels: tuple[int, ...] = (16, 32, 64, 64)
    crop_px: int = 32
    dropout: float = 0.25
    encoder_dropout: float | None = None
    resnet50_weights: str = ""
    grid_rows: int = 18
    grid_cols: int = 32
    seed: int = 0


def device():
    """The first CUDA device when available, else the CPU."""
    import torch

    return torch.device("cuda:0" if torch.cuda.is_available() else "cpu")


def normalised_crops(crops: np.ndarray) -> np.ndarray:
    """``(N, S, S, 3)`` uint8 RGB -> ``(N, 3, S, S)`` float32, ImageNet-standardised."""
    from .nets import IMAGENET_MEAN, IMAGENET_STD

    x = crops.astype(np.float32) / 255.0
    x = (x - np.array(IMAGENET_MEAN, np.float32)) / np.array(IMAGENET_STD, np.float32)
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


def _frozen_features(crops: np.ndarray, path: str, dev, batch: int = 32) -> np.ndarray:
    import torch

    from .nets import load_resnet50

    net = load_resnet50(path).to(dev)
    out = []
    with torch.no_grad():
        for i in range(0, len(crops), batch):
            x = torch.from_numpy(normalised_crops(crops[i:i + batch])).to(dev)
            x = torch.nn.functional.interpolate(x, size=(224, 224), mode="bilinear",
                                                align_corners=False)
            out.append(net(x).cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, 2048), np.float32)


def fit_network(kind: str, s: TrainSettings, images: np.ndarray, frontal: np.ndarray,
                birdeye: np.ndarray, splits: np.ndarray, *, progress: bool = True
                ) -> tuple[object, dict]:
    """Train ``"sdpn"`` or ``"mlp"`` (:mod:`.nets`) on the ``train`` rows, stopping on the
    ``val`` rows.

    Args:
        images: ``(N, 3, S, S)`` normalised crops, or ``(N, F)`` frozen features.
        frontal, birdeye: ``(N, 4)`` boxes, fractions.
        splits: ``(N,)`` split names.
    Returns:
        the network (best epoch, eval mode) and its history: ``epochs``, ``best_epoch``,
        ``best_val_loss``, ``train_loss`` (last), ``seconds``, ``parameters`` (trainable).
    """
    import torch

    from . import nets

    torch.manual_seed(s.seed)
    dev = device()
    net = nets.build(kind, width_scale=s.width_scale, cnn_channels=s.cnn_channels,
                     dropout=s.dropout, encoder_dropout=s.encoder_dropout,
                     resnet50_weights=s.resnet50_weights).to(dev)
    x_img = torch.from_numpy(np.asarray(images, np.float32))
    x_box = torch.from_numpy(np.asarray(frontal, np.float32))
    y = torch.from_numpy(np.asarray(birdeye, np.float32) * 2 - 1)
    train = np.flatnonzero(splits == "train")
    val = np.flatnonzero(splits == "val")
    if len(val) == 0:
        val = train
    opt = torch.optim.Adam(net.parameters(), lr=s.learning_rate, betas=(0.9, 0.999))
    rng = np.random.default_rng([s.seed, 89])
    best, best_loss, best_epoch, stale, last = None, np.inf, 0, 0, np.nan
    started = time.perf_counter()

    def loss_on(rows: np.ndarray) -> float:
        net.eval()
        total = 0.0
        with torch.no_grad():
            for i in range(0, len(rows), 256):
                r = torch.from_numpy(rows[i:i + 256])
                p = net(x_img[r].to(dev), x_box[r].to(dev))
                total += float(((p - y[r].to(dev)) ** 2).mean(dim=1).sum())
        return total / max(1, len(rows))

    bar = progress_bar(range(s.epochs), desc=f"fit {kind}", enabled=progress, leave=False)
    epoch = 0
    for epoch in bar:
        net.train()
        order = rng.permutation(train)
        losses = []
        for i in range(0, len(order), s.batch_size):
            r = torch.from_numpy(order[i:i + s.batch_size])
            if len(r) < 2:  # batch norm needs two
                continue
            opt.zero_grad()
            loss = ((net(x_img[r].to(dev), x_box[r].to(dev)) - y[r].to(dev)) ** 2).mean()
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
    history = {"epochs": epoch + 1, "best_epoch": best_epoch + 1, "best_val_loss": best_loss,
               "train_loss": last, "seconds": time.perf_counter() - started,
               "parameters": nets.trainable_parameters(net)}
    return net, history


def predict_network(net, images: np.ndarray, frontal: np.ndarray) -> np.ndarray:
    """``(N, 4)`` bird's-eye boxes (fractions) of a fitted network."""
    import torch

    dev = next(net.parameters()).device
    out = []
    with torch.no_grad():
        for i in range(0, len(frontal), 256):
            p = net(torch.from_numpy(np.asarray(images[i:i + 256], np.float32)).to(dev),
                    torch.from_numpy(np.asarray(frontal[i:i + 256], np.float32)).to(dev))
            out.append(p.cpu().numpy())
    return (np.concatenate(out).astype(float) + 1) / 2 if out else np.zeros((0, 4))


def predictions(model: str, s: TrainSettings, crops: np.ndarray, frontal: np.ndarray,
                birdeye: np.ndarray, splits: np.ndarray, *, progress: bool = True
                ) -> pd.DataFrame:
    """``model`` (one of :data:`MODELS`) fitted on the ``train`` rows (the networks stopping on
    ``val``) and applied to every row; cached by the inputs, settings and code.

    Args:
        crops: ``(N, S, S, 3)`` uint8 RGB frontal crops (networks only; SDPN).
        frontal, birdeye: ``(N, 4)`` boxes, fractions.
        splits: ``(N,)`` split names.
    Returns:
        one row per input row: ``x_min, y_min, x_max, y_max`` (fractions) and, repeated on every
        row, the fit's ``epochs``, ``best_epoch``, ``best_val_loss``, ``seconds``,
        ``parameters`` (NaN for the geometric baselines).
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; models are {MODELS}")
    weights = file_sha256(s.resnet50_weights) if s.resnet50_weights else ""
    key = make_key(code=code_version(), model=model, settings=dataclasses.asdict(s),
                   weights=weights, frontal=array_digest(np.asarray(frontal, np.float64)),
                   birdeye=array_digest(np.asarray(birdeye, np.float64)),
                   splits=array_digest(np.asarray(splits).astype("U5")),
                   crops=array_digest(crops) if model == "sdpn" else "")

    def compute() -> pd.DataFrame:
        train = np.asarray(splits) == "train"
        history: dict = {}
        started = time.perf_counter()
        if model == "homo":
            p = HomographyModel().fit(frontal[train], birdeye[train]).predict(frontal)
        elif model == "grid":
            p = GridModel(s.grid_rows, s.grid_cols, seed=s.seed).fit(
                frontal[train], birdeye[train]).predict(frontal)
        else:
            if model == "sdpn":
                images = (_frozen_features(crops, s.resnet50_weights, device())
                          if s.resnet50_weights else normalised_crops(crops))
            else:
                images = np.zeros((len(frontal), 1), np.float32)
            net, history = fit_network(model, s, images, frontal, birdeye, np.asarray(splits),
                                       progress=progress)
            p = predict_network(net, images, frontal)
        history.setdefault("seconds", time.perf_counter() - started)
        out = pd.DataFrame(p, columns=["x_min", "y_min", "x_max", "y_max"])
        for name in ("epochs", "best_epoch", "best_val_loss", "seconds", "parameters"):
            out[name] = float(history.get(name, np.nan))
        return out

    return cached_table("birdseye/predictions", key, compute,
                        columns=["x_min", "y_min", "x_max", "y_max"])
