"""The object-centred world: built once per settings, cached, resumable, its files consistent
with its truth."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dreyeve import paths
from vehicles.meshes import FAMILIES, KEYPOINT_NAMES, ModelSettings
from vehicles.scenes import formats
from vehicles.scenes.camera import Intrinsics, project
from vehicles.scenes.world import (
    GridRig,
    TurntableRig,
    WorldSettings,
    build_world,
    world_key,
    world_root,
)

SETTINGS = WorldSettings(models=ModelSettings(per_family=4, seed=1),
                         grid=GridRig(views_per_model=2, image_size=64, focal_px=70.0),
                         turntable=TurntableRig(azimuths_deg=(0.0, 90.0, 180.0, 270.0),
                                                elevations_deg=(10.0,), image_size=64,
                                                focal_px=150.0),
                         standard_size=64)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    data = tmp_path_factory.mktemp("data")
    saved = paths.DATA_DIR
    paths.DATA_DIR = data
    try:
        yield build_world(SETTINGS, workers=1, progress=False)
    finally:
        paths.DATA_DIR = saved


@pytest.mark.slow
def test_medoids_and_splits(world):
    models = world.models
    assert len(models) == 12
    for family in FAMILIES:
        rows = models[models["family"] == family]
        assert rows["medoid"].sum() == 1
        assert world.medoids[family] == int(rows.loc[rows["medoid"], "model_id"].iloc[0])
        assert set(rows["split"]) == {"medoid", "train", "val", "test"}
    rendered = set(world.pose_views["model_id"]) | set(world.turntable_views["model_id"])
    assert not rendered & set(world.medoids.values())
    assert len(world.pose_views) == 9 * 2 and len(world.turntable_views) == 9 * 4
    assert world.standard["side_mask"].shape == (12, 64, 64)


def test_the_world_is_cached_and_keyed_by_its_settings(world):
    assert (world.root / "world.json").is_file()
    paths_before = paths.DATA_DIR
    paths.DATA_DIR = world.root.parents[1]
    try:
        again = build_world(SETTINGS, workers=1, progress=False)
        assert again.root == world.root == world_root(SETTINGS)
    finally:
        paths.DATA_DIR = paths_before
    assert again.medoids == world.medoids
    other = WorldSettings(models=ModelSettings(per_family=4, seed=2), grid=SETTINGS.grid,
                          turntable=SETTINGS.turntable, standard_size=64)
    assert world_key(other) != world_key(SETTINGS)


def test_masks_views_and_truth_agree(world):
    rows = formats.read_pose_views(world.root / "pose" / "views.csv")
    assert len(rows) == len(world.pose_views)
    for row in rows[:4]:
        mask = cv2.imread(str(world.root / "pose" / row["mask"]), cv2.IMREAD_GRAYSCALE)
        stem = row["image"].split("/")[-1][:-4]
        with np.load(world.root / "_truth" / "pose" / f"{stem}.npz") as truth:
            np.testing.assert_array_equal(mask > 0, truth["instance"] > 0)
            depth = truth["depth"].astype(np.float32)
        assert np.isfinite(depth[mask > 0]).all() and np.isnan(depth[mask == 0]).all()
        assert row["width"] == 64 and row["fx"] == 70.0
        # the pose-world triangles project onto the mask
        tri = np.load(world.root / "pose" / "triangles" / f"{row['model_id']:03d}.npy")
        intr = Intrinsics.centred(64, 64, 70.0)
        uv, z = project(tri.reshape(-1, 3), row["pose"], intr)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < 64) & (uv[:, 1] >= 0) & (uv[:, 1] < 64) & (z > 0)
        assert (mask[uv[inside, 1].astype(int), uv[inside, 0].astype(int)] > 0).mean() > 0.9


def test_novel_view_meta_keypoints_land_on_the_mask(world):
    views = world.turntable_views
    for _, view in views.head(8).iterrows():
        split, name = view["image"].split("/")
        meta = formats.read_view_meta(world.root / "novelview" / f"meta_{split}" /
                                      name.replace(".png", ".yaml"))
        assert meta["cad_idx"] == view["model_id"]
        assert (meta["azimuth"], meta["elevation"]) == (view["azimuth"], view["elevation"])
        with np.load(world.root / "_truth" / "novelview" / name.replace(".png", ".npz")) as t:
            silhouette = t["instance"] > 0
        for u, v in meta["kpoints_2d"].values():
            r, c = int(v * 64), int(u * 64)
            assert silhouette[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2].any()
        sketch = cv2.imread(str(world.root / "novelview" / f"normal_{split}" / name))
        assert ((sketch.max(axis=2) > 0) == silhouette).mean() > 0.99
    side = views[views["azimuth"] == 90.0]
    kp = world.keypoints[world.keypoints["rig"] == "novelview"]
    seen = kp[kp["image"].isin([n.split("/")[1][:-4] for n in side["image"]])]
    by_name = seen.groupby("keypoint")["visible"].mean()
    assert by_name["left_front_wheel"] == 1.0 and by_name["right_front_wheel"] == 0.0
    assert set(by_name.index) == set(KEYPOINT_NAMES)


@pytest.mark.slow
def test_an_interrupted_build_resumes_to_the_same_files(world):
    first = world.pose_views.iloc[0]
    mask_path = world.root / "pose" / first["mask"]
    before = mask_path.read_bytes()
    (world.root / "world.json").unlink()
    (world.root / "_done" / f"{first['model_id']:03d}.json").unlink()
    mask_path.unlink()
    saved = paths.DATA_DIR
    paths.DATA_DIR = world.root.parents[1]
    try:
        again = build_world(SETTINGS, workers=1, progress=False)
    finally:
        paths.DATA_DIR = saved
    assert mask_path.read_bytes() == before
    assert len(again.pose_views) == len(world.pose_views)
