"""The fits of Sec. 4.4 and their cache: the ICN (self-supervised, Fig. 4.25), the pure-learning
competitor (supervised on pairs of views) and the feature network of the metrics.

* ICN: each step takes training views, draws for each a random viewpoint of the training set
  (the original code's rule: the view of another training image), warps its patches there and
  back (Eq. 4.20), and reconstructs the source from those patches, the CAD's sketch at the
  source and the prior. Loss: L1 in LAB on the output masked by the sketch's silhouette (white
  elsewhere) plus ``adv_weight`` times the least-squares adversarial loss of a PatchGAN (the
  original code's LSGAN). The thesis's VGG-19 perceptual loss needs ImageNet weights that cannot
  be had here: the L1 term stands in for it (a substitution). Adam (lr ``lr``, betas 0.5 /
  0.999). The adversarial term is applied to the source reconstruction only (the thesis also
  applies it to destination views).
* Competitor: :class:`.nets.ViewEncoderDecoder` trained on pairs of training views of the same
  model (source image, source and target view in; the true target out), L1 in LAB, Adam. It
  sees the true targets, which the self-supervised ICN never does.
* Feature network: :class:`.nets.FeatureNet` trained on the training views' true renders to
  tell the family and the azimuth (cross-entropy, Adam).

Every fit is cached (``data/cache/novelview/*``) by its data, its settings and the room's code
(:func:`vehicles.novelview.code_version`): a rerun loads the weights. Deterministic for a seed
on the CPU.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from dreyeve.study.cache import Codec, array_digest, cached_value, make_key
from dreyeve.study.progress import progress_bar

from . import code_version
from .data import WHITE_LAB, Ablation, Cad, Views, seed, silhouette, to_lab


@dataclass(frozen=True)
class TrainSettings:
    """How a network is built and fitted (part of its cache key).

    Attributes:
        width: channels of the first level (the ICN, the competitor, the feature network).
        epochs: passes over the training views.
        batch_size: examples per step (thesis 8).
        lr: Adam's learning rate (thesis 2e-4).
        adv_weight: weight of the adversarial term (the ICN; 0: none).
        disc_width: the PatchGAN's first channel count.
        ablation: the ICN's seeds (:class:`.data.Ablation`).
        snapshots: epochs after which the ICN's weights are kept too (an equal-budget reference
            for shorter fits: the first epochs of two fits with one seed draw the same batches
            and viewpoints).
        seed: seed of the initialisation, the batches and the random viewpoints.
        threads: CPU threads (not a key part; 1 is the fastest on a shared 2-core machine).
    """

    width: int = 8
    epochs: int = 10
    batch_size: int = 16
    lr: float = 1e-3
    adv_weight: float = 0.02
    disc_width: int = 16
    ablation: Ablation = field(default_factory=Ablation)
    snapshots: tuple[int, ...] = ()
    seed: int = 0
    threads: int = 1

    def key_part(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("threads")
        return d


def _save_state(value: dict, fh) -> None:
    np.savez(fh, **value)


def _load_state(fh) -> dict:
    with np.load(fh) as z:
        return {k: z[k] for k in z.files}


#: State dicts (and a fit's loss curve, under ``__loss__``) as ``.npz`` payloads.
STATE_CODEC = Codec.from_file_io("npz", ".npz", ("numpy",), save=_save_state, load=_load_state)


def _state_of(net, losses: list[float]) -> dict:
    out = {k: v.detach().cpu().numpy() for k, v in net.state_dict().items()}
    out["__loss__"] = np.asarray(losses, np.float64)
    return out


def _load_into(net, state: dict):
    import torch

    net.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in state.items()
                         if k != "__loss__"})
    net.eval()
    return net


def views_digest(views: Views) -> str:
    return make_key(code="novelview-views", images=array_digest(views.images),
                    keypoints=array_digest(views.keypoints),
                    meta=array_digest(np.stack([views.model_id, views.azimuth, views.elevation,
                                                views.factor]).astype(np.float64)))


# --------------------------------------------------------------------------------------------
# the ICN


def icn_batch(views: Views, rows: np.ndarray, cads: dict[str, Cad], sketches: np.ndarray,
              intr, rng: np.random.Generator, ablation: Ablation
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training inputs of ``rows``: ``(B, 21, S, S)`` seeds (dewarped through a random training
    viewpoint), ``(B, 3, S, S)`` LAB targets (the sources) and ``(B, S, S)`` silhouettes."""
    lab = to_lab(views.images[rows])
    xs, sils = [], []
    for k, i in enumerate(rows):
        j = int(rng.integers(len(views)))
        x, _ = seed(lab[k], views.keypoints[i], cads[views.family[i]], views.view(i),
                    views.view(j), sketches[i], intr, dewarp=True, ablation=ablation)
        xs.append(x)
        sils.append(silhouette(sketches[i]) if ablation.sketch
                    else np.ones(sketches[i].shape[:2], bool))
    return np.stack(xs), np.ascontiguousarray(lab.transpose(0, 3, 1, 2)), np.stack(sils)


def masked_output(out, sil):
    """The ICN's output where the silhouette ``(B, S, S)`` is, white (LAB) elsewhere."""
    import torch

    white = torch.as_tensor(WHITE_LAB, dtype=out.dtype, device=out.device).view(1, 3, 1, 1)
    return torch.where(sil[:, None], out, white)


def fit_icn(views: Views, cads: dict[str, Cad], sketches: np.ndarray, intr, s: TrainSettings,
            *, progress: bool = True):
    """Train the ICN on ``views`` (module docstring); ``sketches[i]`` is the CAD's sketch at
    view ``i``. Returns the network (eval mode), the mean generator loss per epoch and the
    state dicts after the epochs of ``s.snapshots``."""
    import torch

    from .nets import ICN, PatchDiscriminator

    torch.set_num_threads(s.threads)
    torch.manual_seed(s.seed)
    net, disc = ICN(width=s.width), PatchDiscriminator(width=s.disc_width)
    opt_g = torch.optim.Adam(net.parameters(), lr=s.lr, betas=(0.5, 0.999))
    opt_d = torch.optim.Adam(disc.parameters(), lr=s.lr, betas=(0.5, 0.999))
    rng = np.random.default_rng([s.seed, 41])
    curve, snapshots = [], {}
    bar = progress_bar(range(s.epochs), desc="fit ICN", enabled=progress, leave=False)
    for epoch in bar:
        net.train()
        losses = []
        order = rng.permutation(len(views))
        for b in range(0, len(order), s.batch_size):
            rows = order[b:b + s.batch_size]
            x, y, sil = (torch.from_numpy(a) for a in icn_batch(views, rows, cads, sketches,
                                                                intr, rng, s.ablation))
            fake = masked_output(net(x), sil)
            loss = (fake - y).abs().mean()
            if s.adv_weight > 0:
                loss = loss + s.adv_weight * ((disc(fake) - 1) ** 2).mean()
            opt_g.zero_grad()
            loss.backward()
            opt_g.step()
            if s.adv_weight > 0:
                d_loss = ((disc(y) - 1) ** 2).mean() + (disc(fake.detach()) ** 2).mean()
                opt_d.zero_grad()
                d_loss.backward()
                opt_d.step()
            losses.append(float(loss.detach()))
        curve.append(float(np.mean(losses)))
        if epoch + 1 in s.snapshots:
            snapshots[epoch + 1] = {k: v.detach().clone() for k, v in net.state_dict().items()}
    bar.close()
    net.eval()
    return net, curve, snapshots


def icn(views: Views, cads: dict[str, Cad], sketches: np.ndarray, intr, s: TrainSettings, *,
        progress: bool = True):
    """The ICN fitted on ``views`` (cached); returns the network, its loss per epoch and, per
    epoch of ``s.snapshots``, the network as it was then."""
    from .nets import ICN

    key = make_key(code=code_version(), kind="icn", settings=s.key_part(),
                   views=views_digest(views), sketches=array_digest(sketches),
                   cads=sorted((f, c.model.model_id) for f, c in cads.items()),
                   size=int(intr.width), focal=float(intr.fx))

    def compute() -> dict:
        net, curve, snaps = fit_icn(views, cads, sketches, intr, s, progress=progress)
        state = _state_of(net, curve)
        for epoch, weights in snaps.items():
            state.update({f"snapshot{epoch}/{k}": v.cpu().numpy() for k, v in weights.items()})
        return state

    state = cached_value("novelview/icn", key, compute, codec=STATE_CODEC)
    final = {k: v for k, v in state.items() if not k.startswith("snapshot")}
    snapshots = {}
    for epoch in s.snapshots:
        prefix = f"snapshot{epoch}/"
        snapshots[epoch] = _load_into(ICN(width=s.width), {
            k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)})
    return _load_into(ICN(width=s.width), final), state["__loss__"].tolist(), snapshots


def inference_threads(threads: int = 1) -> None:
    """CPU threads of the inference passes (1: the fastest on a shared 2-core machine, as for the
    fits; a cached fit sets none)."""
    import torch

    torch.set_num_threads(threads)


def run_icn(net, inputs: np.ndarray, sils: np.ndarray, batch: int = 64) -> np.ndarray:
    """``(N, S, S, 3)`` float32 LAB outputs of the ICN on seeds ``(N, 21, S, S)``, white outside
    the silhouettes ``(N, S, S)``."""
    import torch

    inference_threads()
    out = []
    with torch.no_grad():
        for i in range(0, len(inputs), batch):
            y = masked_output(net(torch.from_numpy(inputs[i:i + batch])),
                              torch.from_numpy(sils[i:i + batch]))
            out.append(y.numpy().transpose(0, 2, 3, 1))
    return np.concatenate(out) if out else np.zeros((0, *inputs.shape[2:], 3), np.float32)


# --------------------------------------------------------------------------------------------
# the pure-learning competitor


def _pairs(views: Views, rng: np.random.Generator) -> np.ndarray:
    """For every view, another view of the same model drawn at random."""
    out = np.empty(len(views), int)
    by_model = {m: np.flatnonzero(views.model_id == m) for m in np.unique(views.model_id)}
    for i in range(len(views)):
        pool = by_model[views.model_id[i]]
        out[i] = pool[rng.integers(len(pool))]
    return out


def _codes(views: Views, src: np.ndarray, az, el):
    import torch

    from .nets import view_code

    f = torch.float32
    return torch.cat([view_code(torch.as_tensor(views.azimuth[src], dtype=f),
                                torch.as_tensor(views.elevation[src], dtype=f)),
                      view_code(torch.as_tensor(np.asarray(az, float), dtype=f),
                                torch.as_tensor(np.asarray(el, float), dtype=f))], 1)


def fit_encdec(views: Views, s: TrainSettings, *, progress: bool = True):
    """Train the competitor on pairs of ``views`` (module docstring). Returns the network and its
    loss per epoch."""
    import torch

    from .nets import ViewEncoderDecoder

    torch.set_num_threads(s.threads)
    torch.manual_seed(s.seed)
    size = views.images.shape[1]
    net = ViewEncoderDecoder(size=size, width=s.width)
    opt = torch.optim.Adam(net.parameters(), lr=s.lr, betas=(0.5, 0.999))
    lab = torch.from_numpy(np.ascontiguousarray(to_lab(views.images).transpose(0, 3, 1, 2)))
    rng = np.random.default_rng([s.seed, 43])
    curve = []
    bar = progress_bar(range(s.epochs), desc="fit encoder-decoder", enabled=progress,
                       leave=False)
    for _ in bar:
        net.train()
        dst = _pairs(views, rng)
        order = rng.permutation(len(views))
        losses = []
        for b in range(0, len(order), s.batch_size):
            r = order[b:b + s.batch_size]
            code = _codes(views, r, views.azimuth[dst[r]], views.elevation[dst[r]])
            loss = (net(lab[r], code) - lab[dst[r]]).abs().mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        curve.append(float(np.mean(losses)))
    bar.close()
    net.eval()
    return net, curve


def encdec(views: Views, s: TrainSettings, *, progress: bool = True):
    """The competitor fitted on ``views`` (cached); returns the network and its loss curve."""
    from .nets import ViewEncoderDecoder

    key = make_key(code=code_version(), kind="encdec", settings=s.key_part(),
                   views=views_digest(views))

    def compute() -> dict:
        net, curve = fit_encdec(views, s, progress=progress)
        return _state_of(net, curve)

    state = cached_value("novelview/encdec", key, compute, codec=STATE_CODEC)
    net = ViewEncoderDecoder(size=views.images.shape[1], width=s.width)
    return _load_into(net, state), state["__loss__"].tolist()


def run_encdec(net, images: np.ndarray, src_az: np.ndarray, src_el: np.ndarray,
               dst_az: np.ndarray, dst_el: np.ndarray, batch: int = 64) -> np.ndarray:
    """``(N, S, S, 3)`` float32 LAB outputs of the competitor for source images ``(N, S, S, 3)``
    uint8 and their source / target views (degrees)."""
    import torch

    from .nets import view_code

    inference_threads()
    f = torch.float32
    out = []
    with torch.no_grad():
        for i in range(0, len(images), batch):
            sl = slice(i, i + batch)
            x = torch.from_numpy(np.ascontiguousarray(to_lab(images[sl]).transpose(0, 3, 1, 2)))
            code = torch.cat([view_code(torch.as_tensor(src_az[sl], dtype=f),
                                        torch.as_tensor(src_el[sl], dtype=f)),
                              view_code(torch.as_tensor(dst_az[sl], dtype=f),
                                        torch.as_tensor(dst_el[sl], dtype=f))], 1)
            out.append(net(x, code).numpy().transpose(0, 2, 3, 1))
    return np.concatenate(out) if out else np.zeros((0, *images.shape[1:3], 3), np.float32)


# --------------------------------------------------------------------------------------------
# the feature network


def rgb_tensor(images: np.ndarray):
    """uint8 RGB ``(N, S, S, 3)`` -> float32 tensor ``(N, 3, S, S)`` in [-1, 1]."""
    import torch

    return torch.from_numpy(np.ascontiguousarray(
        (np.asarray(images, np.float32) / 127.5 - 1.0).transpose(0, 3, 1, 2)))


def fit_features(views: Views, s: TrainSettings, families: tuple[str, ...], *,
                 progress: bool = True):
    """Train the feature network on ``views``' true renders (module docstring)."""
    import torch

    from .nets import FeatureNet

    torch.set_num_threads(s.threads)
    torch.manual_seed(s.seed)
    net = FeatureNet(width=s.width, families=len(families))
    opt = torch.optim.Adam(net.parameters(), lr=s.lr)
    x = rgb_tensor(views.images)
    fam = torch.as_tensor([families.index(f) for f in views.family])
    az = torch.as_tensor(np.round(views.azimuth / 30.0).astype(int) % 12)
    rng = np.random.default_rng([s.seed, 47])
    ce = torch.nn.functional.cross_entropy
    curve = []
    for _ in progress_bar(range(s.epochs), desc="fit feature network", enabled=progress,
                          leave=False):
        net.train()
        losses = []
        order = rng.permutation(len(views))
        for b in range(0, len(order), s.batch_size):
            r = torch.from_numpy(order[b:b + s.batch_size])
            pf, pa = net(x[r])
            loss = ce(pf, fam[r]) + ce(pa, az[r])
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(float(loss.detach()))
        curve.append(float(np.mean(losses)))
    net.eval()
    return net, curve


def feature_net(views: Views, s: TrainSettings, families: tuple[str, ...], *,
                progress: bool = True):
    """The feature network fitted on ``views`` (cached); returns it and its loss curve."""
    from .nets import FeatureNet

    key = make_key(code=code_version(), kind="features", settings=s.key_part(),
                   views=views_digest(views), families=list(families))

    def compute() -> dict:
        net, curve = fit_features(views, s, families, progress=progress)
        return _state_of(net, curve)

    state = cached_value("novelview/features", key, compute, codec=STATE_CODEC)
    return _load_into(FeatureNet(width=s.width, families=len(families)), state), \
        state["__loss__"].tolist()


def activations(net, images: np.ndarray, batch: int = 128) -> list[np.ndarray]:
    """Per block of the feature network, ``(N, C_l, H_l, W_l)`` float32 for uint8 RGB
    ``(N, S, S, 3)``."""
    import torch

    inference_threads()
    parts: list[list[np.ndarray]] = []
    with torch.no_grad():
        for i in range(0, len(images), batch):
            acts = net.activations(rgb_tensor(images[i:i + batch]))
            if not parts:
                parts = [[] for _ in acts]
            for p, a in zip(parts, acts, strict=True):
                p.append(a.numpy())
    return [np.concatenate(p) for p in parts]


def timed(fn, *args, **kwargs):
    """``(fn(*args, **kwargs), seconds)``."""
    started = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - started


__all__ = ["STATE_CODEC", "TrainSettings", "activations", "encdec", "feature_net", "icn",
           "icn_batch", "inference_threads", "run_encdec", "run_icn", "timed", "views_digest"]
