"""The object-centred vehicle world: models, medoids, splits and the renders of both rigs,
built once per settings under ``data/vehicles/<key>/`` and served from there afterwards.

The key hashes the settings (:class:`WorldSettings`) and the code of :mod:`vehicles` (every room
up to ``scenes``) and of ``dreyeve.study``'s writers (:func:`dreyeve.study.cache.make_key`), so
an edit gives a new world and a stale one is never served. The build is resumable: every model's
files are written atomically and its rows recorded in ``_done/<model>.json`` last; a rerun skips
the models done. ``world.json``, written last of all, marks the world complete.

Layout (``<root>/``)::

    models.csv                      one row per model: family, split, medoid, size, proportions
    cad/vehicle_cad_<id>.ply|.yaml  the mesh (metres) and its annotations (formats module)
    pose/triangles/<id>.npy         (T, 3, 3) standardised triangles (the original's 3D_triangles)
    pose/images|masks/<id>_<k>.png  Sec. 4.3's grid-rig renders and their masks (the input)
    pose/views.csv                  pose, intrinsics, model and family id per image
    novelview/dataset.yaml          Sec. 4.4's loader layout: class, splits, image size
    novelview/<split>/...png        turntable renders (white background)
    novelview/normal_<split>/...png normal renders (the 2.5-D sketch, (n + 1) / 2, black)
    novelview/meta_<split>/...yaml  keypoints (visible ones), viewpoint, CAD index
    standard_views.npz              the medoid step's front and side views of every model
    _truth/keypoints.csv            every keypoint of every image: u, v (px), visible
    _truth/<rig>/<id>_<k>.npz       instance, depth and normals of every image
    world.json                      settings, counts, medoids, code version (completion mark)

Splits (Sec. 4.3.3): within each family the medoid belongs to no split and is not rendered by
the rigs; the other models are split 0.6 / 0.2 / 0.2 into train / val / test (at least one
each), by a permutation drawn from the seed.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from dreyeve import paths
from dreyeve.study.atomic import atomic_write_bytes, atomic_write_text
from dreyeve.study.cache import code_version as dreyeve_code_version
from dreyeve.study.cache import make_key
from dreyeve.study.parallel import map_jobs

from .. import code_version
from ..meshes.build import standardised
from ..meshes.model import FAMILIES, KEYPOINT_NAMES, VehicleModel
from ..meshes.world import ModelSettings, make_model
from . import formats
from .medoid import medoid_index, standard_views, view_descriptor
from .render import Instance, Lighting, Renderer, keypoint_visibility
from .rigs import GridRig, TurntableRig

SPLITS: tuple[str, ...] = ("train", "val", "test")


@dataclass(frozen=True)
class WorldSettings:
    """Everything that decides the world (its cache key).

    Attributes:
        models: how many models, their seed and tessellation.
        grid: Sec. 4.3.3's rig.
        turntable: Sec. 4.4's rig.
        standard_size: side (px) of the medoid step's standard views.
        split_shares: train / val / test shares within each family (medoids excluded).
    """

    models: ModelSettings = field(default_factory=ModelSettings)
    grid: GridRig = field(default_factory=GridRig)
    turntable: TurntableRig = field(default_factory=TurntableRig)
    standard_size: int = 64
    split_shares: tuple[float, float, float] = (0.6, 0.2, 0.2)

    @property
    def seed(self) -> int:
        return self.models.seed

    def model_ids(self) -> list[int]:
        return list(range(len(FAMILIES) * self.models.per_family))

    def family_of(self, model_id: int) -> str:
        return FAMILIES[model_id // self.models.per_family]


def model_of(settings: WorldSettings, model_id: int) -> VehicleModel:
    per = settings.models.per_family
    return make_model(settings.models, FAMILIES[model_id // per], model_id % per)


def world_key(settings: WorldSettings) -> str:
    code = f"{code_version('scenes')}-{dreyeve_code_version('dreyeve.study.atomic')}"
    return make_key(code=code, settings=dataclasses.asdict(settings))


def world_root(settings: WorldSettings) -> Path:
    """``data/vehicles/<key>/``."""
    return paths.DATA_DIR / "vehicles" / world_key(settings)


def _png(path: Path, image: np.ndarray) -> None:
    import cv2

    if image.ndim == 3:
        image = image[..., ::-1]  # RGB -> OpenCV's BGR
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    atomic_write_bytes(path, buf.tobytes())


def _npz(path: Path, **arrays: np.ndarray) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def split_models(settings: WorldSettings, medoids: dict[str, int]) -> dict[int, str]:
    """Split of every model id: ``medoid`` or one of :data:`SPLITS` (module docstring)."""
    out: dict[int, str] = {}
    per = settings.models.per_family
    for f, family in enumerate(FAMILIES):
        ids = [i for i in range(f * per, (f + 1) * per) if i != medoids[family]]
        out[medoids[family]] = "medoid"
        order = np.random.default_rng([settings.seed, 11, f]).permutation(ids)
        n = len(order)
        n_val = max(1, round(settings.split_shares[1] * n)) if n >= 3 else 0
        n_test = max(1, round(settings.split_shares[2] * n)) if n >= 2 else 0
        n_train = n - n_val - n_test
        for k, model_id in enumerate(order):
            out[int(model_id)] = ("train" if k < n_train else "val" if k < n_train + n_val
                                  else "test")
    return out


# --------------------------------------------------------------------------------------------
# jobs (module-level: they run on the parallel backend's workers)


def _models_job(settings: WorldSettings, model_ids: list[int], root: str
                ) -> list[dict[str, Any]]:
    """Write each model's files and render its standard views; returns per model its row of
    ``models.csv`` and its standard views."""
    root_path = Path(root)
    out = []
    size = settings.standard_size
    with Renderer(size, size, background=(0.0, 0.0, 0.0)) as renderer:
        for model_id in model_ids:
            model = model_of(settings, model_id)
            stem = f"vehicle_cad_{model_id:03d}"
            formats.write_ply(root_path / "cad" / f"{stem}.ply", model)
            formats.write_keypoints_yaml(root_path / "cad" / f"{stem}.yaml", model)
            vertices, _ = standardised(model)
            buf = io.BytesIO()
            np.save(buf, vertices[model.faces])
            atomic_write_bytes(root_path / "pose" / "triangles" / f"{model_id:03d}.npy",
                               buf.getvalue())
            views = standard_views(model, renderer)
            length, width, height = model.extent
            row = {"model_id": model_id, "family": model.family, "family_id": model.family_id,
                   "textured": model.textured, "triangles": model.n_triangles,
                   "length_m": length, "width_m": width, "height_m": height,
                   "colour": "#" + "".join(f"{int(round(c * 255)):02x}" for c in model.colour),
                   **{f"p_{k}": v for k, v in model.params.items()}}
            out.append({"row": row, "views": views})
    return out


def _rig_job(settings: WorldSettings, model_ids: list[int], splits: dict[int, str], root: str
             ) -> list[dict[str, Any]]:
    """Render both rigs for each model (skipping the models already done); returns their
    records (also left in ``_done/<id>.json``)."""
    root_path = Path(root)
    records = []
    grid, table = settings.grid, settings.turntable
    pose_r = Renderer(grid.image_size, grid.image_size, background=(1.0, 1.0, 1.0))
    turn_r = (pose_r if table.image_size == grid.image_size
              else Renderer(table.image_size, table.image_size, background=(1.0, 1.0, 1.0)))
    try:
        for model_id in model_ids:
            done = root_path / "_done" / f"{model_id:03d}.json"
            if done.exists():
                records.append(json.loads(done.read_text()))
                continue
            records.append(_render_model(settings, model_id, splits[model_id], root_path,
                                         pose_r, turn_r))
            atomic_write_text(done, json.dumps(records[-1]))
    finally:
        pose_r.close()
        if turn_r is not pose_r:
            turn_r.close()
    return records


def _render_model(settings: WorldSettings, model_id: int, split: str, root: Path,
                  pose_r: Renderer, turn_r: Renderer) -> dict[str, Any]:
    model = model_of(settings, model_id)
    colours = model.face_colours()
    views, keypoints, meta = [], [], []
    # Sec. 4.3: grid rig, pose-world units
    vertices, kp_std = standardised(model)
    pose_r.set_scene([Instance(vertices, model.faces, colours, 1)])
    grid = settings.grid
    intr = grid.intrinsics
    rng = np.random.default_rng([settings.seed, 23, model_id])
    for k, pose in enumerate(grid.poses(rng)):
        light = Lighting.draw(np.random.default_rng([settings.seed, 29, model_id, k]))
        out = pose_r.render(pose, intr, light, near=0.1, far=100.0)
        stem = f"{model_id:03d}_{k:03d}"
        _png(root / "pose" / "images" / f"{stem}.png", out.rgb)
        _png(root / "pose" / "masks" / f"{stem}.png", out.silhouette.astype(np.uint8) * 255)
        _npz(root / "_truth" / "pose" / f"{stem}.npz", instance=out.instance.astype(np.uint8),
             depth=out.depth.astype(np.float16), normals=out.normals.astype(np.float16))
        uv, visible = keypoint_visibility(kp_std, pose, intr, out.depth, tolerance=0.06)
        views.append({"image": f"images/{stem}.png", "mask": f"masks/{stem}.png",
                      "model_id": model_id, "family_id": model.family_id, "split": split,
                      "pose": pose.tolist(), "fx": intr.fx, "fy": intr.fy, "cx": intr.cx,
                      "cy": intr.cy, "width": intr.width, "height": intr.height,
                      "mask_pixels": int(out.silhouette.sum())})
        keypoints += [{"rig": "pose", "image": stem, "keypoint": n, "u": float(u), "v": float(v),
                       "visible": bool(vis)}
                      for n, (u, v), vis in zip(KEYPOINT_NAMES, uv, visible, strict=True)]
    # Sec. 4.4: turntable rig, metres
    table = settings.turntable
    intr = table.intrinsics
    turn_r.set_scene([Instance(model.vertices, model.faces, colours, 1)])
    lo, hi = model.vertices.min(axis=0), model.vertices.max(axis=0)
    centre = (lo + hi) / 2
    for k, (az, el, distance, pose) in enumerate(table.views(float(hi[0] - lo[0]), centre)):
        light = Lighting.draw(np.random.default_rng([settings.seed, 31, model_id, k]))
        out = turn_r.render(pose, intr, light, near=0.5, far=500.0)
        stem = f"{model_id:03d}_{k:03d}"
        _png(root / "novelview" / split / f"{stem}.png", out.rgb)
        sketch = np.where(out.silhouette[..., None],
                          np.round((out.normals + 1) / 2 * 255), 0).astype(np.uint8)
        _png(root / "novelview" / f"normal_{split}" / f"{stem}.png", sketch)
        _npz(root / "_truth" / "novelview" / f"{stem}.npz",
             instance=out.instance.astype(np.uint8), depth=out.depth.astype(np.float16))
        uv, visible = keypoint_visibility(model.keypoints, pose, intr, out.depth)
        seen = {n: (float(u) / intr.width, float(v) / intr.height)
                for n, (u, v), vis in zip(KEYPOINT_NAMES, uv, visible, strict=True) if vis}
        formats.write_view_meta(root / "novelview" / f"meta_{split}" / f"{stem}.yaml",
                                kpoints_2d=seen, azimuth=az, elevation=el, distance=distance,
                                focal_px=intr.fx, cad_idx=model_id)
        meta.append({"image": f"{split}/{stem}.png", "model_id": model_id, "split": split,
                     "azimuth": az, "elevation": el, "distance": distance,
                     "visible_keypoints": len(seen), "mask_pixels": int(out.silhouette.sum())})
        keypoints += [{"rig": "novelview", "image": stem, "keypoint": n, "u": float(u),
                       "v": float(v), "visible": bool(vis)}
                      for n, (u, v), vis in zip(KEYPOINT_NAMES, uv, visible, strict=True)]
    return {"model_id": model_id, "views": views, "turntable": meta, "keypoints": keypoints}


# --------------------------------------------------------------------------------------------
# the world


@dataclass
class World:
    """A built world (see the module docstring).

    Attributes:
        root: its folder.
        settings: what built it.
        models: ``models.csv`` (one row per model).
        pose_views: Sec. 4.3's images (``pose/views.csv`` plus ``mask_pixels``).
        turntable_views: Sec. 4.4's images (azimuth, elevation, distance, split, ...).
        keypoints: ``_truth/keypoints.csv``.
        medoids: family -> model id.
        standard: the standard views, arrays (N, S, S) ``front``, ``side``, ``front_mask``,
            ``side_mask`` in model order.
    """

    root: Path
    settings: WorldSettings
    models: pd.DataFrame
    pose_views: pd.DataFrame
    turntable_views: pd.DataFrame
    keypoints: pd.DataFrame
    medoids: dict[str, int]
    standard: dict[str, np.ndarray]

    def model(self, model_id: int) -> VehicleModel:
        """A model, rebuilt from the settings (bit-identical to the one rendered)."""
        return model_of(self.settings, model_id)


def _chunks(ids: list[int], n: int) -> list[list[int]]:
    n = max(1, min(n, len(ids)))
    return [[int(i) for i in c] for c in np.array_split(np.array(ids), n) if len(c)]


def build_world(settings: WorldSettings, *, workers: int | None = None, progress: bool = True
                ) -> World:
    """The world of ``settings``: loaded when complete, otherwise built (or resumed).

    Args:
        workers: processes of the parallel backend (None or 0: one per core; 1: this process).
    """
    root = world_root(settings)
    if (root / "world.json").is_file():
        return load_world(root)
    ids = settings.model_ids()
    n_jobs = 1 if workers == 1 else 2 * max(1, workers or os.cpu_count() or 1)
    results: list[dict[str, Any]] = []
    for part in map_jobs(_models_job, [(settings, c, str(root)) for c in _chunks(ids, n_jobs)],
                         workers=workers, desc="vehicle models", progress=progress):
        results += part
    results.sort(key=lambda r: r["row"]["model_id"])
    descriptors = np.stack([view_descriptor(r["views"]) for r in results])
    medoids: dict[str, int] = {}
    per = settings.models.per_family
    for f, family in enumerate(FAMILIES):
        medoids[family] = f * per + medoid_index(descriptors[f * per:(f + 1) * per])
    splits = split_models(settings, medoids)
    rendered = [i for i in ids if splits[i] != "medoid"]
    records: list[dict[str, Any]] = []
    for part in map_jobs(_rig_job, [(settings, c, splits, str(root))
                                    for c in _chunks(rendered, n_jobs)],
                         workers=workers, desc="vehicle renders", progress=progress):
        records += part
    records.sort(key=lambda r: r["model_id"])
    # assemble
    models = pd.DataFrame([r["row"] for r in results])
    models.insert(3, "split", models["model_id"].map(splits))
    models.insert(4, "medoid", models["model_id"].isin(list(medoids.values())))
    atomic_write_text(root / "models.csv", models.to_csv(index=False, lineterminator="\n"))
    views = [v for r in records for v in r["views"]]
    formats.write_pose_views(root / "pose" / "views.csv",
                             [{k: v for k, v in row.items() if k != "mask_pixels"}
                              for row in views])
    keypoints = pd.DataFrame([k for r in records for k in r["keypoints"]])
    atomic_write_text(root / "_truth" / "keypoints.csv",
                      keypoints.to_csv(index=False, lineterminator="\n"))
    turntable = pd.DataFrame([m for r in records for m in r["turntable"]])
    atomic_write_text(root / "_truth" / "turntable_views.csv",
                      turntable.to_csv(index=False, lineterminator="\n"))
    atomic_write_text(root / "_truth" / "pose_mask_pixels.csv", pd.DataFrame(
        [{"image": v["image"], "mask_pixels": v["mask_pixels"]} for v in views]
    ).to_csv(index=False, lineterminator="\n"))
    size = settings.turntable.image_size
    atomic_write_text(root / "novelview" / "dataset.yaml",
                      "pascal_class: car\n"
                      f"splits: [{', '.join(SPLITS)}]\n"
                      f"image_size: {size}\n"
                      "cad_dir: ../cad\n")
    standard: dict[str, np.ndarray] = {
        name: np.stack([getattr(r["views"], name) for r in results])
        for name in ("front", "side", "front_mask", "side_mask")}
    _npz(root / "standard_views.npz", **standard)
    summary = {"key": world_key(settings), "settings": dataclasses.asdict(settings),
               "models": len(ids), "pose_images": len(views), "turntable_images": len(turntable),
               "medoids": medoids, "code_version": code_version("scenes")}
    atomic_write_text(root / "world.json", json.dumps(summary, indent=1, default=str))
    return load_world(root, settings)


def load_world(root: Path, settings: WorldSettings | None = None) -> World:
    """A complete world from its folder (``world.json`` present)."""
    summary = json.loads((root / "world.json").read_text())
    if settings is None:
        settings = settings_from_dict(summary["settings"])
    models = pd.read_csv(root / "models.csv")
    pose_rows = formats.read_pose_views(root / "pose" / "views.csv")
    pose_views = pd.DataFrame([{k: v for k, v in r.items() if k != "pose"} | {
        "pose": r["pose"]} for r in pose_rows])
    masks = pd.read_csv(root / "_truth" / "pose_mask_pixels.csv")
    pose_views = pose_views.merge(masks, on="image", how="left")
    with np.load(root / "standard_views.npz") as z:
        standard = {k: z[k] for k in z.files}
    return World(root=root, settings=settings, models=models, pose_views=pose_views,
                 turntable_views=pd.read_csv(root / "_truth" / "turntable_views.csv"),
                 keypoints=pd.read_csv(root / "_truth" / "keypoints.csv"),
                 medoids={k: int(v) for k, v in summary["medoids"].items()},
                 standard=standard)


def settings_from_dict(d: dict[str, Any]) -> WorldSettings:
    """Inverse of ``dataclasses.asdict`` for :class:`WorldSettings`."""
    from ..meshes.build import Tessellation

    m = d["models"]
    models = ModelSettings(per_family=m["per_family"], seed=m["seed"], tessellation=Tessellation(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in m["tessellation"].items()}))
    grid = GridRig(**d["grid"])
    table = TurntableRig(**{k: tuple(v) if isinstance(v, list) else v
                            for k, v in d["turntable"].items()})
    return WorldSettings(models=models, grid=grid, turntable=table,
                         standard_size=d["standard_size"], split_shares=tuple(d["split_shares"]))


def statistics(world: World) -> pd.DataFrame:
    """One row per family (and ``all``): models per split, triangles, size (metres), textured
    share, medoid, images per rig, the share of each image the vehicle covers, and the share of
    keypoints the z-buffer sees."""
    models = world.models
    pose = world.pose_views.merge(models[["model_id", "family"]], on="model_id")
    table = world.turntable_views.merge(models[["model_id", "family"]], on="model_id")
    kp = world.keypoints.copy()
    kp["model_id"] = kp["image"].str.slice(0, 3).astype(int)
    kp = kp.merge(models[["model_id", "family"]], on="model_id")
    grid_area = world.settings.grid.image_size ** 2
    table_area = world.settings.turntable.image_size ** 2
    rows = []
    for family in (*FAMILIES, "all"):
        def pick(frame: pd.DataFrame, family: str = family) -> pd.DataFrame:
            return frame if family == "all" else frame[frame["family"] == family]

        m = pick(models)
        row: dict[str, Any] = {"family": family, "models": len(m)}
        for split in ("train", "val", "test"):
            row[f"models_{split}"] = int((m["split"] == split).sum())
        row["medoid"] = (world.medoids[family] if family != "all" else -1)
        row["triangles_mean"] = m["triangles"].mean()
        row["triangles_min"] = int(m["triangles"].min())
        row["triangles_max"] = int(m["triangles"].max())
        for dim in ("length_m", "width_m", "height_m"):
            row[f"{dim[:-2]}_mean_m"] = m[dim].mean()
            row[f"{dim[:-2]}_sd_m"] = m[dim].std(ddof=0)
        row["textured_share"] = m["textured"].mean()
        row["pose_images"] = len(pick(pose))
        row["pose_mask_share"] = pick(pose)["mask_pixels"].mean() / grid_area
        row["turntable_images"] = len(pick(table))
        row["turntable_mask_share"] = pick(table)["mask_pixels"].mean() / table_area
        for rig in ("pose", "novelview"):
            row[f"{rig}_keypoints_visible"] = pick(kp[kp["rig"] == rig])["visible"].mean()
        rows.append(row)
    return pd.DataFrame(rows).set_index("family")


#: The caveat every report on this world shows.
WORLD_DISCLAIMER = (
    "These results were computed on the synthetic vehicle world, whose truth is known by "
    "construction. They check the code, not the science: thesis numbers are shown beside ours "
    "as references only."
)


def check_world(world: World, *, max_images: int = 200) -> pd.DataFrame:
    """The properties the four systems rely on, measured on the built world.

    Returns:
        one row per check: ``check``, ``ours`` (the measured value), ``bound`` (what it must
        stay within) and ``holds``.
    """
    import cv2

    from ..meshes.build import mirror_model
    from ..meshes.topology import edge_report, point_triangle_distance

    models = [world.model(int(i)) for i in world.models["model_id"]]
    closed = np.mean([edge_report(m.faces).closed_and_oriented for m in models])
    on_surface = max(float(point_triangle_distance(m.keypoints, m.vertices, m.faces).max())
                     for m in models)
    mirror = max(float(np.abs(mirror_model(m)[1] - m.keypoints).max()) for m in models)
    major = max(abs(float(np.ptp(standardised(m)[0], axis=0).max()) - 6.0) for m in models)
    medoid_splits = set(world.models.loc[world.models["medoid"], "split"])
    kp = world.keypoints[(world.keypoints["rig"] == "pose") & world.keypoints["visible"]]
    names = kp["image"].drop_duplicates().head(max_images)
    on_mask = []
    for name in names:
        mask = cv2.imread(str(world.root / "pose" / "masks" / f"{name}.png"),
                          cv2.IMREAD_GRAYSCALE) > 0
        mask = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        for u, v in kp.loc[kp["image"] == name, ["u", "v"]].to_numpy():
            on_mask.append(bool(mask[int(v), int(u)]))
    rows = [
        ("share of meshes closed and consistently oriented", closed, "= 1", closed == 1.0),
        ("largest keypoint distance from the surface (m)", on_surface, "< 1e-6",
         on_surface < 1e-6),
        ("largest keypoint error under the left-right mirror (m)", mirror, "< 1e-9",
         mirror < 1e-9),
        ("largest deviation of the pose meshes' major dimension from 6", major, "< 1e-6",
         major < 1e-6),
        ("medoids outside every split", float(medoid_splits == {"medoid"}), "= 1",
         medoid_splits == {"medoid"}),
        ("share of visible pose keypoints on their mask", float(np.mean(on_mask)), "= 1",
         bool(np.all(on_mask))),
    ]
    return pd.DataFrame(rows, columns=["check", "ours", "bound", "holds"])


def _cached_rig(kind: str, settings: Any, build: Any) -> tuple[Path, pd.DataFrame]:
    """``build(settings, root)`` once per settings and code version under
    ``data/vehicles/<kind>-<key>/`` (complete when ``done.csv``, its returned table, exists)."""
    code = f"{code_version('scenes')}-{dreyeve_code_version('dreyeve.study.atomic')}"
    root = paths.DATA_DIR / "vehicles" / f"{kind}-{make_key(code=code, kind=kind, settings=dataclasses.asdict(settings))}"
    done = root / "done.csv"
    if not done.is_file():
        table = build(settings, root)
        atomic_write_text(done, table.to_csv(index=False, lineterminator="\n"))
    return root, pd.read_csv(done)


def traffic_world(settings: Any, *, workers: int | None = None) -> tuple[Path, pd.DataFrame]:
    """Sec. 4.1's sequences (:mod:`.traffic`), cached; returns the root and the identities.

    Args:
        workers: processes rendering the sequences (None or 0: one per core; 1: this one).
    """
    from .traffic import build_traffic

    return _cached_rig("traffic", settings,
                       lambda s, root: build_traffic(s, root, workers=workers))


def sva_world(settings: Any) -> tuple[Path, pd.DataFrame]:
    """Sec. 4.2's pairs (:mod:`.sva`), cached; returns the root and the entities' truth."""
    from .sva import build_sva

    return _cached_rig("sva", settings, build_sva)


#: Table 4.1 (SVA statistics), the thesis's values.
TABLE_4_1_THESIS: dict[str, int] = {"runs": 300, "bounding boxes": 1125187,
                                    "unique entity IDs": 56454, "unique entity models": 198}


def sva_statistics(entities: pd.DataFrame) -> pd.DataFrame:
    """Table 4.1's analogue: runs, boxes (entities seen in both views, before and after the
    filter of occluded and truncated ones), unique entity ids and models, with the thesis's
    values beside."""
    kept = entities[entities["in_both"] & ~entities["occluded"] & ~entities["truncated"]]
    both = entities[entities["in_both"]]
    rows = [("runs", entities["run"].nunique()), ("bounding boxes", len(both)),
            ("bounding boxes kept by the filter", len(kept)),
            ("unique entity IDs", both["entity_id"].nunique()),
            ("unique entity models", both["model_id"].nunique())]
    return pd.DataFrame([{"statistic": name, "ours": value,
                          "thesis": TABLE_4_1_THESIS.get(name)} for name, value in rows]
                        ).astype({"thesis": "Int64"}).set_index("statistic")
