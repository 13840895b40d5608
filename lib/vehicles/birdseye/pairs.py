"""The pairs SDPN learns from (Sec. 4.2.2): per entity seen in both views (Eq. 4.6), its frontal
box and crop, its bird's-eye box, distance, yaw and model; the splits.

The pairs come from the SVA rig of :mod:`vehicles.scenes.sva` in **parts**: part ``k`` is one
SVA world of ``sva.runs`` runs drawn with seed ``sva.seed * 1000 + k`` (so part 0 of seed 0 is
notebook 11's world, served from its cache), built once per settings and code version
(:func:`vehicles.scenes.world.sva_world`), the parts on the study's parallel backend. A run of
part ``k`` is run ``k * sva.runs + r`` of the pairs; entity ids are made unique the same way
(``k * 1_000_000 + id``).

Each part's list is read through the released format's reader
(:func:`vehicles.scenes.sva.read_sva`): the method sees only what the original list holds.
The world's truth (``occluded``, ``truncated``, ``visibility``, the entity's place ``x, y``) is
joined beside it for evaluation only (columns ``truth_*``).

Splits: **by run** (no entity or scene in two splits), a seeded permutation of the runs cut
``split_shares`` (train / val / test; at least one run each when there are three or more).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from dreyeve.study.cache import cached_array, make_key
from dreyeve.study.parallel import map_jobs

from ..meshes.model import FAMILIES
from ..scenes.sva import SvaSettings, read_sva
from ..scenes.world import sva_world
from . import code_version

SPLITS: tuple[str, ...] = ("train", "val", "test")
#: Entity ids of part ``k`` are offset by ``k * ENTITY_STRIDE``.
ENTITY_STRIDE = 1_000_000
FRONTAL = ["frontal_x_min", "frontal_y_min", "frontal_x_max", "frontal_y_max"]
BIRDEYE = ["birdeye_x_min", "birdeye_y_min", "birdeye_x_max", "birdeye_y_max"]


@dataclass(frozen=True)
class PairSettings:
    """Which pairs (module docstring).

    Attributes:
        sva: one part's SVA settings (its seed is the pairs' seed).
        parts: how many parts.
        split_shares: train / val / test shares of the runs.
    """

    sva: SvaSettings
    parts: int = 1
    split_shares: tuple[float, float, float] = (0.6, 0.2, 0.2)

    def part(self, k: int) -> SvaSettings:
        return dataclasses.replace(self.sva, seed=self.sva.seed * 1000 + k)


def _part_job(settings: SvaSettings) -> str:
    root, _ = sva_world(settings)
    return str(root)


def part_roots(settings: PairSettings, *, workers: int | None = None,
               progress: bool = True) -> list[Path]:
    """Every part's folder, built where missing (on the parallel backend)."""
    jobs = [(settings.part(k),) for k in range(settings.parts)]
    for _ in map_jobs(_part_job, jobs, workers=workers, desc="SVA parts", progress=progress):
        pass
    # in part order (the map yields in completion order); each is served from its cache now
    return [Path(_part_job(job[0])) for job in jobs]


def split_runs(runs: np.ndarray, shares: tuple[float, float, float], seed: int) -> dict[int, str]:
    """Run -> split (module docstring)."""
    runs = np.unique(runs)
    order = np.random.default_rng([seed, 83]).permutation(runs)
    n = len(order)
    n_val = max(1, round(shares[1] * n)) if n >= 3 else 0
    n_test = max(1, round(shares[2] * n)) if n >= 2 else 0
    n_train = n - n_val - n_test
    return {int(r): ("train" if k < n_train else "val" if k < n_train + n_val else "test")
            for k, r in enumerate(order)}


def read_part(root: Path, k: int, runs_per_part: int, per_family: int) -> pd.DataFrame:
    """One part's list (the released format) with its truth joined (module docstring)."""
    listed = read_sva(root / "sva" / "sva_data.txt")
    truth = pd.read_csv(root / "_truth" / "sva" / "entities.csv")
    truth = truth[truth["in_both"]].set_index("entity_id")
    t = truth.loc[listed["entity_id"].to_numpy()]
    out = listed.copy()
    out.insert(0, "part", k)
    stem = out["frontal_image"].str.split("_")
    out.insert(1, "run", k * runs_per_part + stem.str[0].astype(int))
    out.insert(2, "frame", stem.str[1].astype(int))
    out["entity_id"] = k * ENTITY_STRIDE + out["entity_id"]
    out["family"] = [FAMILIES[m // per_family] for m in out["model_id"]]
    out["root"] = str(root)
    for name in ("occluded", "truncated", "visibility", "x", "y"):
        out[f"truth_{name}"] = t[name].to_numpy()
    return out


def load_pairs(settings: PairSettings, *, workers: int | None = None,
               progress: bool = True) -> pd.DataFrame:
    """Every candidate pair (one row per entity seen in both views, Eq. 4.6), with ``split``,
    ``orientation`` (``same`` way, ``oncoming``, ``crossing``: the yaw's nearest of 0, 180 and
    90/270 degrees) and the truth (``truth_*``, evaluation only)."""
    roots = part_roots(settings, workers=workers, progress=progress)
    table = pd.concat([read_part(root, k, settings.sva.runs, settings.sva.models.per_family)
                       for k, root in enumerate(roots)], ignore_index=True)
    splits = split_runs(table["run"].to_numpy(), settings.split_shares, settings.sva.seed)
    table["split"] = table["run"].map(splits)
    yaw = table["yaw"].to_numpy() % 360.0
    away = np.minimum(yaw, 360.0 - yaw)  # 0: same way, 180: oncoming
    table["orientation"] = np.where(away < 45, "same", np.where(away > 135, "oncoming",
                                                                 "crossing"))
    table["truth_bad"] = table["truth_occluded"] | table["truth_truncated"]
    return table


def crop(image: np.ndarray, box: np.ndarray, size: int) -> np.ndarray:
    """The frontal box's pixels (box in fractions; at least one pixel) resized to
    ``size x size`` (area interpolation).

    Returns:
        ``(size, size, 3)`` uint8, the image's channel order.
    """
    import cv2

    h, w = image.shape[:2]
    x0, x1 = int(np.floor(box[0] * w)), int(np.ceil(box[2] * w))
    y0, y1 = int(np.floor(box[1] * h)), int(np.ceil(box[3] * h))
    x0, y0 = min(max(x0, 0), w - 1), min(max(y0, 0), h - 1)
    x1, y1 = max(x1, x0 + 1), max(y1, y0 + 1)
    return cv2.resize(np.ascontiguousarray(image[y0:y1, x0:x1]), (size, size),
                      interpolation=cv2.INTER_AREA)


def crops(pairs: pd.DataFrame, size: int) -> np.ndarray:
    """The frontal crops of ``pairs`` (RGB), cached per part folders, rows and size.

    Returns:
        ``(N, size, size, 3)`` uint8, in the rows' order.
    """
    import cv2

    def compute() -> np.ndarray:
        out = np.empty((len(pairs), size, size, 3), dtype=np.uint8)
        images: dict[str, np.ndarray] = {}
        for i, (root, name, box) in enumerate(zip(pairs["root"], pairs["frontal_image"],
                                                  pairs[FRONTAL].to_numpy(), strict=True)):
            path = str(Path(root) / "sva" / "frames" / name)
            if path not in images:
                images = {path: cv2.imread(path)[..., ::-1]}  # frames in order: keep one
            out[i] = crop(images[path], box, size)
        return out

    key = make_key(code=code_version(), kind="crops", size=size,
                   rows=[f"{Path(r).name}/{n}/{e}" for r, n, e in
                         zip(pairs["root"], pairs["frontal_image"], pairs["entity_id"],
                             strict=True)])
    return cached_array("birdseye/crops", key, compute, shape=(len(pairs), size, size, 3),
                        dtype=np.uint8)
