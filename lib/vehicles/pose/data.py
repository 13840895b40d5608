"""Sec. 4.3.3's data from notebook 11's world: the grid rig's masks with their camera poses,
family and model ids and splits; more views of the training models from the same rig; the
triangles (pose-world units) of every model and of the family medoids.

Masks are the encoder's input (the thesis's "object mask", Fig. 4.14); the world's camera pose
is the truth the encoder regresses. Extra views are rendered through pyvista with the world's
rig and intrinsics at new draws of its (camera, target) pairs (seeded), for the training models
only; they are cached by the world's key, the count, the seed and this room's code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from dreyeve.study.cache import cached_table, make_key
from dreyeve.study.progress import progress_bar

from . import code_version


@dataclass
class PoseViews:
    """Images of the grid rig.

    Attributes:
        masks: ``(N, S, S)`` bool silhouettes.
        poses: ``(N, 4, 4)`` camera poses (Blender convention).
        family: ``(N,)`` family ids (0 sedan, 1 SUV, 2 cargo).
        model_id: ``(N,)``.
        split: ``(N,)`` split names.
        K: ``(3, 3)`` calibration of the masks' camera.
    """

    masks: np.ndarray
    poses: np.ndarray
    family: np.ndarray
    model_id: np.ndarray
    split: np.ndarray
    K: np.ndarray

    def __len__(self) -> int:
        return len(self.masks)

    def subset(self, rows: np.ndarray) -> PoseViews:
        return PoseViews(self.masks[rows], self.poses[rows], self.family[rows],
                         self.model_id[rows], self.split[rows], self.K)

    @staticmethod
    def concat(a: PoseViews, b: PoseViews) -> PoseViews:
        return PoseViews(*(np.concatenate([getattr(a, n), getattr(b, n)])
                           for n in ("masks", "poses", "family", "model_id", "split")), a.K)


def world_views(world) -> PoseViews:
    """The world's grid-rig images (every split)."""
    import cv2

    v = world.pose_views
    masks = np.stack([cv2.imread(str(world.root / "pose" / m), cv2.IMREAD_GRAYSCALE) > 127
                      for m in v["mask"]])
    return PoseViews(masks=masks, poses=np.stack([np.asarray(p, float) for p in v["pose"]]),
                     family=v["family_id"].to_numpy(int), model_id=v["model_id"].to_numpy(int),
                     split=v["split"].to_numpy().astype(str), K=world.settings.grid.intrinsics.K)


def extra_views(world, per_model: int, seed: int, *, progress: bool = True) -> PoseViews:
    """``per_model`` new grid-rig views of every training model (module docstring)."""
    train = world.models[world.models["split"] == "train"]["model_id"].to_numpy(int)
    grid = world.settings.grid
    size = grid.image_size
    key = make_key(code=code_version(), world=world.root.name, per_model=per_model, seed=seed)
    if per_model <= 0 or len(train) == 0:
        return PoseViews(np.zeros((0, size, size), bool), np.zeros((0, 4, 4)), np.zeros(0, int),
                         np.zeros(0, int), np.zeros(0, str), grid.intrinsics.K)

    def rows() -> pd.DataFrame:
        from dataclasses import replace

        from vehicles.meshes.build import standardised
        from vehicles.scenes.render import Instance, Renderer

        rig = replace(grid, views_per_model=per_model)
        out = []
        with Renderer(size, size, background=(1.0, 1.0, 1.0)) as r:
            for model_id in progress_bar(train, desc="extra views", enabled=progress,
                                         leave=False):
                model = world.model(int(model_id))
                vertices, _ = standardised(model)
                r.set_scene([Instance(vertices, model.faces, model.face_colours(), 1)])
                rng = np.random.default_rng([seed, 131, int(model_id)])
                for pose in rig.poses(rng):
                    sil = r.render(pose, grid.intrinsics, near=0.1, far=100.0,
                                   normals=False).silhouette
                    out.append({"model_id": int(model_id), "family_id": model.family_id,
                                "pose": pose.ravel().tolist(),
                                "mask": np.packbits(sil).tolist()})
        return pd.DataFrame(out)

    table = cached_table("pose/extra_views", key, rows,
                         columns=["model_id", "family_id", "pose", "mask"])
    masks = np.stack([np.unpackbits(np.asarray(m, np.uint8))[:size * size].reshape(size, size)
                      for m in table["mask"]]).astype(bool)
    return PoseViews(masks=masks, poses=np.stack([np.reshape(p, (4, 4)) for p in table["pose"]]),
                     family=table["family_id"].to_numpy(int),
                     model_id=table["model_id"].to_numpy(int),
                     split=np.full(len(table), "train"), K=grid.intrinsics.K)


def triangles(world, model_id: int) -> np.ndarray:
    """``(T, 3, 3)`` a model's triangles in pose-world units (``pose/triangles/<id>.npy``)."""
    return np.load(world.root / "pose" / "triangles" / f"{int(model_id):03d}.npy")


def medoid_triangles(world) -> dict[int, np.ndarray]:
    """Family id -> the family medoid's triangles."""
    from vehicles.meshes.model import FAMILIES

    return {FAMILIES.index(f): triangles(world, m) for f, m in world.medoids.items()}


def resized(masks: np.ndarray, size: int) -> np.ndarray:
    """``(N, S, S)`` bool -> ``(N, size, size)`` float32 area averages (the share of each new
    pixel the silhouette covers); ``size`` must divide S or be a multiple of it."""
    m = np.asarray(masks, np.float32)
    s = m.shape[-1]
    if size == s:
        return m
    if s % size == 0:
        f = s // size
        return m.reshape(len(m), size, f, size, f).mean(axis=(2, 4))
    if size % s == 0:
        f = size // s
        return np.repeat(np.repeat(m, f, axis=1), f, axis=2)
    raise ValueError(f"cannot resize {s} px masks to {size} px")


__all__ = ["PoseViews", "extra_views", "medoid_triangles", "resized",
           "triangles", "world_views"]
