"""Table 4.5's protocol on the vehicle world, against the true renders, and the statements.

Every test model is seen from a few source azimuths at one elevation and distance; each method
generates it at Table 4.5's twelve azimuths (same elevation and distance, the rotation the
pairwise competitors handle, l.1527), and each output is scored against the world's true render
of that view (which Pascal3D+ could not give): L1, SSIM and the perceptual distance per image
(:mod:`.metrics`), and per azimuth the Frechet distance between the features of the outputs and
those of every model's true render at that view (the "real" set; ours, not Inception's).

Intervals: 95% percentile bootstrap over the test **models** (an output's errors correlate
within a model), ``draws`` resamples, seeded; the differences between two methods are
bootstrapped paired (the same resample for both).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from dreyeve.study import statements as decide
from dreyeve.study.cache import array_digest, cached_value, make_key

from ..scenes.rigs import TABLE_4_5_AZIMUTHS
from . import code_version, metrics
from .data import (
                   WHITE_LAB,
                   Ablation,
                   Cad,
                   SketchRenderer,
                   Views,
                   from_lab,
                   seed,
                   silhouette,
                   to_lab,
)

#: Table 4.5 (l.1513-1523), FID for car by azimuth, the thesis's values: method -> 12 values.
TABLE_4_5_THESIS: dict[str, tuple[float, ...]] = {
    "ours_real+synth": (174.2, 57.0, 47.9, 53.8, 52.9, 59.9, 168.8, 61.2, 52.1, 54.2, 46.8, 60.2),
    "ours_real": (178.9, 54.6, 51.0, 53.2, 56.8, 58.1, 202.5, 62.2, 54.1, 49.8, 46.3, 56.1),
    "MV2NV": (144.5, 170.9, 136.5, 192.3, 144.7, 163.1, 152.2, 179.1, 137.5, 186.0, 136.0, 161.3),
    "MV3D": (257.5, 263.9, 259.7, 284.2, 273.0, 271.9, 267.7, 263.7, 261.5, 277.9, 266.5, 265.3),
    "TVSN": (70.8, 71.3, 74.1, 78.9, 79.0, 82.2, 89.4, 81.1, 79.0, 78.9, 78.0, 72.9),
    "VUnet": (202.4, 90.7, 79.9, 88.3, 78.8, 96.3, 203.3, 94.0, 77.5, 85.2, 82.0, 92.6),
    "VON": (134.1, 107.2, 150.0, 126.5, 124.4, 114.4, 151.7, 113.8, 127.2, 128.9, 132.0, 107.3),
    "VON_FT": (165.2, 100.6, 137.8, 125.9, 137.6, 108.1, 190.5, 155.7, 134.8, 123.1, 117.1,
               102.1),
}
#: The methods, in the tables' order, with their names in sentences.
METHODS: dict[str, str] = {
    "ours": "ours (warped patches + sketch + prior, ICN)",
    "patches": "warped patches alone (pure geometry)",
    "encdec": "viewpoint-conditioned encoder-decoder (pure learning)",
    "no_sketch": "ours without the sketch",
    "no_prior": "ours without the appearance prior",
    "no_symmetry": "ours without the symmetric warping",
    "ours_short": "ours after the ablations' epochs (their equal-budget reference)",
    "ours_retrieved": "ours with the CAD retrieved by the source's silhouette",
}
#: The seeds each ICN-based method gets at inference.
INFERENCE_ABLATIONS: dict[str, Ablation] = {
    "ours": Ablation(), "no_symmetry": Ablation(symmetry=False),
    "no_sketch": Ablation(sketch=False), "no_prior": Ablation(prior=False),
    "ours_short": Ablation(), "ours_retrieved": Ablation(),
}
#: Per-image metrics and whether lower is better.
IMAGE_METRICS: dict[str, bool] = {"l1": True, "ssim": False, "perceptual": True}


def eval_pairs(views: Views, source_azimuths: list[float], elevation: float) -> pd.DataFrame:
    """The (source, target) pairs of the test models (module docstring).

    Returns:
        one row per pair: ``model_id, family, src, tgt`` (indices into ``views``),
        ``src_azimuth, azimuth`` (the target's), ``elevation``.
    """
    rows = []
    for m in np.unique(views.model_id[views.split == "test"]):
        for a_s in source_azimuths:
            src = views.find(int(m), float(a_s), elevation)
            if src < 0:
                continue
            for a_t in TABLE_4_5_AZIMUTHS:
                tgt = views.find(int(m), a_t, elevation)
                if tgt >= 0:
                    rows.append({"model_id": int(m), "family": views.family[src], "src": src,
                                 "tgt": tgt, "src_azimuth": float(a_s), "azimuth": a_t,
                                 "elevation": elevation})
    if not rows:
        raise ValueError(f"no test views at elevation {elevation} and source azimuths "
                         f"{source_azimuths}")
    return pd.DataFrame(rows)


def seeds_for(views: Views, pairs: pd.DataFrame, cads: dict[str, Cad], target_sketches,
              intr, ablation: Ablation, rows: np.ndarray, cad_column: str = "family"
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inference seeds of ``pairs.iloc[rows]`` (warped to the target view, the CAD
    ``cads[pair[cad_column]]``): ``(B, 21, S, S)``, the patches' masks ``(B, P, S, S)`` and the
    output silhouettes ``(B, S, S)``."""
    xs, ms, sils = [], [], []
    for r in rows:
        p = pairs.iloc[int(r)]
        i, j = int(p["src"]), int(p["tgt"])
        lab = to_lab(views.images[i])
        x, m = seed(lab, views.keypoints[i], cads[p[cad_column]], views.view(i),
                    views.view(j), target_sketches[r], intr, dewarp=False, ablation=ablation)
        xs.append(x)
        ms.append(m)
        sils.append(silhouette(target_sketches[r]) if ablation.sketch
                    else np.ones(x.shape[1:], bool))
    return np.stack(xs), np.stack(ms), np.stack(sils)


def patches_only(inputs: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """The pure-geometry output: the warped patches painted over white, ``(B, S, S, 3)`` uint8.
    """
    s = inputs.shape[-1]
    out = np.broadcast_to(WHITE_LAB, (len(inputs), s, s, 3)).copy()
    planes = inputs[:, 6:].reshape(len(inputs), -1, 3, s, s).transpose(0, 1, 3, 4, 2)
    for p in range(planes.shape[1]):
        sel = masks[:, p]
        out[sel] = planes[:, p][sel]
    return from_lab(out)


def _net_digest(net) -> str:
    """Short hash of a network's weights (every tensor of its state, by name and value)."""
    import hashlib

    digest = hashlib.sha256()
    for name, tensor in net.state_dict().items():
        a = tensor.detach().cpu().contiguous().numpy()
        digest.update(f"{name}{a.shape}{a.dtype}".encode())
        digest.update(a.tobytes())
    return digest.hexdigest()[:20]


def _cad_digest(cad: Cad) -> str:
    return array_digest(np.concatenate([np.asarray(cad.model.vertices, np.float64).ravel(),
                                        np.asarray(cad.model.keypoints, np.float64).ravel(),
                                        np.asarray(cad.centre, np.float64).ravel(),
                                        [float(cad.length)]]))


def generate(methods: list[str], nets: dict, views: Views, pairs: pd.DataFrame,
             cads: dict[str, Cad], target_sketches: np.ndarray, intr, *, chunk: int = 256,
             retrieved_sketches: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Every method's output for every pair, ``(N, S, S, 3)`` uint8 RGB per method
    (:data:`METHODS`; ``nets[m]`` the method's network: an ICN or the competitor; the patches
    alone need none). The seeds are built once per symmetry setting and a method's ablation
    zeroes its channels (as its training did). ``ours_retrieved`` runs ``nets["ours"]`` with the
    CAD of ``pairs["retrieved"]`` (a key of ``cads``) and its sketches
    ``retrieved_sketches``.

    Cached under ``data/cache/novelview/outputs/``, keyed by the methods, their networks'
    weights, the views, the pairs, the CADs, both sets of sketches, the camera and this room's
    code (``chunk`` only bounds the memory of a computation, not its result).
    """
    from .train import STATE_CODEC, views_digest

    used = sorted({"ours" if m == "ours_retrieved" else m for m in methods} & set(nets))
    key = make_key(code=code_version(), kind="outputs", methods=list(methods),
                   nets={m: _net_digest(nets[m]) for m in used}, views=views_digest(views),
                   pairs=array_digest(pd.util.hash_pandas_object(pairs, index=False)
                                      .to_numpy()),
                   cads={name: _cad_digest(cad) for name, cad in sorted(cads.items())},
                   target_sketches=array_digest(np.asarray(target_sketches)),
                   retrieved_sketches="" if retrieved_sketches is None
                   else array_digest(np.asarray(retrieved_sketches)), intr=repr(intr))

    def check(value) -> str | None:
        if not isinstance(value, dict) or set(value) != set(methods):
            return "does not hold one output per method"
        if any(v.dtype != np.uint8 or len(v) != len(pairs) for v in value.values()):
            return f"does not hold {len(pairs)} uint8 images per method"
        return None

    return cached_value("novelview/outputs", key,
                        lambda: _generate(methods, nets, views, pairs, cads, target_sketches,
                                          intr, chunk=chunk,
                                          retrieved_sketches=retrieved_sketches),
                        codec=STATE_CODEC, check=check)


def _generate(methods: list[str], nets: dict, views: Views, pairs: pd.DataFrame,
              cads: dict[str, Cad], target_sketches: np.ndarray, intr, *, chunk: int = 256,
              retrieved_sketches: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """:func:`generate`, computed."""
    from .train import run_encdec, run_icn

    out: dict[str, list[np.ndarray]] = {m: [] for m in methods}
    for start in range(0, len(pairs), chunk):
        rows = np.arange(start, min(start + chunk, len(pairs)))
        built: dict[bool, tuple] = {}
        for method in methods:
            if method == "encdec":
                p = pairs.iloc[rows]
                src, tgt = p["src"].to_numpy(), p["tgt"].to_numpy()
                out[method].append(from_lab(run_encdec(
                    nets[method], views.images[src], views.azimuth[src], views.elevation[src],
                    views.azimuth[tgt], views.elevation[tgt])))
                continue
            if method == "ours_retrieved":
                x, _, sils = seeds_for(views, pairs, cads, retrieved_sketches, intr, Ablation(),
                                       rows, cad_column="retrieved")
                out[method].append(from_lab(run_icn(nets["ours"], x, sils)))
                continue
            ab = INFERENCE_ABLATIONS.get(method, Ablation())
            if ab.symmetry not in built:
                built[ab.symmetry] = seeds_for(views, pairs, cads, target_sketches, intr,
                                               Ablation(symmetry=ab.symmetry), rows)
            x, masks, sils = built[ab.symmetry]
            if method == "patches":
                out[method].append(patches_only(x, masks))
                continue
            if not (ab.sketch and ab.prior):
                x = x.copy()
                x[:, 0:3] *= ab.sketch
                x[:, 3:6] *= ab.prior
            if not ab.sketch:
                sils = np.ones_like(sils)
            out[method].append(from_lab(run_icn(nets[method], x, sils)))
    return {m: np.concatenate(v) for m, v in out.items()}


def single_views(net, image: np.ndarray, keypoints: np.ndarray, cad: Cad, src_view: tuple,
                 dst_views: list[tuple], intr, *, dst_cad: Cad | None = None,
                 ablation: Ablation | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """One source image seen from each of ``dst_views`` (figures): the ICN's outputs and the
    warped patches alone, uint8 RGB each; ``dst_cad`` shapes the destination (shape
    transfer)."""
    from .train import run_icn

    ablation = ablation or Ablation()
    dst_cad = dst_cad or cad
    with SketchRenderer(intr) as r:
        sk = np.stack([r.sketch(dst_cad, v) for v in dst_views])
    lab = to_lab(image)
    seeds = [seed(lab, keypoints, cad, src_view, v, sk[k], intr, dewarp=False,
                  ablation=ablation, dst_cad=dst_cad) for k, v in enumerate(dst_views)]
    x = np.stack([a for a, _ in seeds])
    masks = np.stack([m for _, m in seeds])
    sils = silhouette(sk) if ablation.sketch else np.ones(sk.shape[:3], bool)
    return list(from_lab(run_icn(net, x, sils))), list(patches_only(x, masks))


def true_views(cad: Cad, dst_views: list[tuple], intr) -> list[np.ndarray]:
    """The model of ``cad`` rendered at ``dst_views`` (one default light), uint8 RGB each."""
    with SketchRenderer(intr) as r:
        return [r.rgb(cad, v) for v in dst_views]


def score(pred: np.ndarray, true: np.ndarray, feature_acts) -> pd.DataFrame:
    """Per image: ``l1``, ``ssim``, ``perceptual`` (:mod:`.metrics`).

    Args:
        pred, true: ``(N, S, S, 3)`` uint8 RGB.
        feature_acts: uint8 images -> per-layer activations (:func:`.train.activations`).
    """
    return pd.DataFrame({"l1": metrics.l1(pred, true), "ssim": metrics.ssim(pred, true),
                         "perceptual": metrics.perceptual_distance(feature_acts(pred),
                                                                   feature_acts(true))})


def score_outputs(outputs: dict[str, np.ndarray], true: np.ndarray, features) -> dict[str, pd.DataFrame]:
    """:func:`score` of each method's outputs against ``true`` (``(N, S, S, 3)`` uint8 RGB
    each), the perceptual distance on ``features``' activations (:func:`.train.activations`).

    Cached under ``data/cache/novelview/scores/``, keyed by every output image, the true
    images, the feature network's weights and this room's code.
    """
    from dreyeve.study.pickle_codec import PICKLE_CODEC

    from .train import activations

    key = make_key(code=code_version(), kind="scores",
                   outputs={m: array_digest(np.asarray(v)) for m, v in sorted(outputs.items())},
                   true=array_digest(np.asarray(true)), features=_net_digest(features))

    def compute() -> dict[str, pd.DataFrame]:
        return {m: score(v, true, lambda images: activations(features, images))
                for m, v in outputs.items()}

    def check(value) -> str | None:
        if not isinstance(value, dict) or set(value) != set(outputs):
            return "does not hold one table per method"
        if any(len(t) != len(true) for t in value.values()):
            return f"does not hold {len(true)} rows per method"
        return None

    return cached_value("novelview/scores", key, compute, codec=PICKLE_CODEC, check=check)


def model_means(per_pair: pd.DataFrame, metric: str) -> pd.DataFrame:
    """``metric`` averaged per (method, azimuth, model): a table ``(method, azimuth) x model``."""
    return per_pair.pivot_table(index=["method", "azimuth"], columns="model_id",
                                values=metric, aggfunc="mean")


def _boot_idx(n: int, draws: int, seed: int) -> np.ndarray:
    return np.random.default_rng([seed, 101]).integers(0, n, (draws, n))


def per_azimuth(per_pair: pd.DataFrame, *, draws: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Per method and azimuth: each image metric's mean with ``_lo`` / ``_hi`` (95% bootstrap
    over the test models) and the pairs behind it; plus an ``all`` azimuth row per method."""
    rows = []
    frames = {m: model_means(per_pair, m) for m in IMAGE_METRICS}
    also = {m: per_pair.pivot_table(index="method", columns="model_id", values=m,
                                    aggfunc="mean") for m in IMAGE_METRICS}
    n_models = frames["l1"].shape[1]
    idx = _boot_idx(n_models, draws, seed)
    counts = per_pair.groupby(["method", "azimuth"]).size()
    for method in per_pair["method"].unique():
        for az in [*sorted(per_pair["azimuth"].unique()), "all"]:
            row = {"method": method, "azimuth": az,
                   "pairs": int(counts.loc[method].sum() if az == "all"
                                else counts.loc[(method, az)])}
            for m in IMAGE_METRICS:
                v = (also[m].loc[method] if az == "all" else frames[m].loc[(method, az)]
                     ).to_numpy(float)
                boot = v[idx].mean(axis=1)
                row[m] = float(v.mean())
                row[f"{m}_lo"], row[f"{m}_hi"] = np.percentile(boot, [2.5, 97.5])
            rows.append(row)
    return pd.DataFrame(rows)


def paired_difference(per_pair: pd.DataFrame, a: str, b: str, metric: str, azimuth=None, *,
                      draws: int = 1000, seed: int = 0) -> tuple[float, float, float]:
    """Mean of ``a - b`` (``metric``, per-model means over the same models; one azimuth or all)
    and its 95% paired bootstrap interval over the models."""
    sel = per_pair if azimuth is None else per_pair[per_pair["azimuth"] == azimuth]
    t = sel.pivot_table(index="method", columns="model_id", values=metric, aggfunc="mean")
    d = (t.loc[a] - t.loc[b]).to_numpy(float)
    boot = d[_boot_idx(len(d), draws, seed)].mean(axis=1)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(d.mean()), float(lo), float(hi)


def frechet_table(features: dict[str, np.ndarray], per_pair: pd.DataFrame,
                  reference: dict[float, np.ndarray]) -> pd.DataFrame:
    """Table 4.5's form: per method (rows) and azimuth (columns), the Frechet distance between
    the features of the method's outputs at that azimuth and the reference features of the true
    renders there; ``avg`` the mean of the twelve (as the thesis's Avg).

    Args:
        features: method -> ``(N, D)`` pooled features of its outputs, rows as in ``per_pair``'s
            rows of that method.
        reference: azimuth -> ``(M, D)`` features of the true renders.
    """
    rows = {}
    for method, feats in features.items():
        az = per_pair.loc[per_pair["method"] == method, "azimuth"].to_numpy()
        rows[method] = {a: metrics.frechet_distance(feats[az == a], reference[a])
                        for a in sorted(reference)}
    table = pd.DataFrame(rows).T
    table.columns = [f"{int(a)}" for a in table.columns]
    table["avg"] = table.mean(axis=1)
    return table


def thesis_table() -> pd.DataFrame:
    """Table 4.5 as the thesis prints it (FID, Inception features, Pascal3D+): for the shape of
    the curves only."""
    cols = [f"{int(a)}" for a in TABLE_4_5_AZIMUTHS]
    t = pd.DataFrame(TABLE_4_5_THESIS, index=cols).T
    t["avg"] = t.mean(axis=1)
    return t


def _peaks_at_front_back(values: pd.Series) -> bool:
    """The two largest of twelve values per azimuth are at 0 and 180 degrees."""
    top = set(values.sort_values(ascending=False).index[:2])
    return top == {"0", "180"}


def statements(per_pair: pd.DataFrame, table: pd.DataFrame, fd: pd.DataFrame, *,
               draws: int = 1000, seed: int = 0) -> pd.DataFrame:
    """The thesis's claims of Sec. 4.4.3 that this world can check, on our numbers
    (``claim, thesis, ours, holds, decidable, reason``, :mod:`dreyeve.study.statements`).

    A "beats" claim holds when the paired bootstrap interval of the difference (over test
    models) lies on the better side of zero, and is decided when it excludes zero; "at every
    azimuth" needs that at all twelve. "Peaks at 0 and 180 degrees" holds when those two
    azimuths carry the two largest values; on L1 it is decided when the smaller of the two
    peaks' intervals lies above every other azimuth's; the Frechet distance has no interval and
    decides nothing. The retrained ablations are compared with ``ours_short`` (ours after as
    many epochs) when the run has it, "no symmetry" (the same network) with ours."""
    th = thesis_table()
    rows = []
    methods = set(per_pair["method"])

    def beats(a: str, b: str, metric: str, claim: str, thesis: str, every: bool) -> None:
        lower = IMAGE_METRICS[metric]
        if every:
            diffs = [paired_difference(per_pair, a, b, metric, az, draws=draws, seed=seed)
                     for az in TABLE_4_5_AZIMUTHS]
            good = [(hi < 0) if lower else (lo > 0) for _, lo, hi in diffs]
            decided = [(hi < 0) or (lo > 0) for _, lo, hi in diffs]
            ours = (f"{sum(good)} of 12 azimuths better beyond the noise; differences "
                    + ", ".join(f"{d:+.3f}" for d, _, _ in diffs))
            holds = all(good)
            why = (decide.DECIDED if all(decided) else
                   (False, f"at {12 - sum(decided)} azimuth(s) the paired 95% interval "
                           "contains 0"))
        else:
            d, lo, hi = paired_difference(per_pair, a, b, metric, draws=draws, seed=seed)
            ta = table[(table["method"] == a) & (table["azimuth"] == "all")].iloc[0]
            tb = table[(table["method"] == b) & (table["azimuth"] == "all")].iloc[0]
            ours = (f"{metric} {ta[metric]:.3f} vs {tb[metric]:.3f}; difference {d:+.3f} "
                    f"[{lo:+.3f}, {hi:+.3f}]")
            holds = bool(hi < 0) if lower else bool(lo > 0)
            why = (decide.DECIDED if (lo > 0 or hi < 0) else
                   (False, f"the paired 95% interval [{lo:+.3f}, {hi:+.3f}] contains 0"))
        rows.append((claim, thesis, ours, bool(holds), why))

    vunet = "FID ours_real 77.0 vs VUnet 105.9 (avg); lower at 11 of 12 azimuths"
    for metric in ("l1", "ssim"):
        beats("ours", "encdec", metric, f"ours beats the pure-learning model on {metric} "
              "(Table 4.5, l.1535)", vunet, False)
        if "ours_retrieved" in methods:
            beats("ours_retrieved", "encdec", metric, "ours with the retrieved CAD beats the "
                  f"pure-learning model on {metric} (Table 4.5, l.1535)", vunet, False)
        beats("ours", "encdec", metric, f"ours beats the pure-learning model on {metric} at "
              "every azimuth (Table 4.5)", vunet, True)
    beats("ours", "patches", "l1", "the network improves on the warped patches alone "
          "(l.1383: patches 'far from being useful on their own')", "qualitative (Fig. 4.25)",
          False)
    for abl, text in (("no_prior", "without the appearance prior the ICN fails where no patch "
                                   "lands (Fig. 4.27, l.1541)"),
                      ("no_sketch", "the 2.5-D sketch guides the shape (Fig. 4.27, l.1541)"),
                      ("no_symmetry", "symmetry-aware warping helps (Sec. 4.4.2)")):
        if abl in methods:
            ref = "ours_short" if abl != "no_symmetry" and "ours_short" in methods else "ours"
            beats(ref, abl, "l1", f"{METHODS[ref].split(' (')[0]} beats {METHODS[abl]} on L1: "
                  f"{text}", "qualitative", False)
    th_peak = _peaks_at_front_back(th.loc["ours_real", th.columns[:-1]])
    fd_ours = fd.loc["ours", fd.columns[:-1]]
    rows.append(("our FID-style distance peaks at 0 and 180 degrees (Table 4.5)",
                 f"ours_real: 178.9 at 0, 202.5 at 180, 46-62 elsewhere (peaks there: {th_peak})",
                 "Frechet distance (from-scratch features) per azimuth "
                 + ", ".join(f"{c}: {v:.2f}" for c, v in fd_ours.items()),
                 _peaks_at_front_back(fd_ours),
                 (False, "the Frechet distance per azimuth carries no interval")))
    l1 = table[(table["method"] == "ours") & (table["azimuth"] != "all")].copy()
    l1["az"] = [f"{int(a)}" for a in l1["azimuth"]]
    l1 = l1.set_index("az")
    peak = _peaks_at_front_back(l1["l1"])
    others = l1.drop(index=["0", "180"])
    low_peak = min(l1.loc["0", "l1_lo"], l1.loc["180", "l1_lo"])
    decided = bool(low_peak > others["l1_hi"].max())
    rows.append(("our L1 error peaks at 0 and 180 degrees (Table 4.5's shape)",
                 "FID worst at 0 and 180 degrees",
                 "L1 per azimuth " + ", ".join(f"{c}: {v:.3f}" for c, v in l1["l1"].items()),
                 bool(peak),
                 decide.DECIDED if decided else
                 (False, "the 95% intervals at 0 and 180 degrees overlap another azimuth's")))
    return decide.statements_table(rows)
