"""Sec. 4.3's newer parts: the nano-CNN (shape, frozen), the PTN-like voxel renderer against a
hard silhouette, render meshes, the object-centred refinement and its safeguard, the Fig. 4.20
scene placements."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vehicles.pose import metrics, rasterizer, scene, voxels
from vehicles.pose.geometry import angles_zyx
from vehicles.pose.nets import NANO_LAYERS, NanoCNN, frozen
from vehicles.pose.refine import RefineSettings, chosen, refine, silhouettes
from vehicles.pose.render_mesh import area_share, simplified
from vehicles.scenes.camera import Intrinsics, look_at

from test_vehicles_pose import INTR, SIZE, _box


def _sphere(n: int = 40) -> np.ndarray:
    """A UV sphere of radius 2 as triangles (many small ones)."""
    import pyvista as pv

    s = pv.Sphere(radius=2.0, theta_resolution=n, phi_resolution=n).triangulate()
    return np.asarray(s.points)[np.asarray(s.faces).reshape(-1, 4)[:, 1:]]


def test_nano_cnn_has_the_thesis_layers_keeps_the_shape_and_freezes():
    net = NanoCNN()
    convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size[0]) for c in convs] == list(NANO_LAYERS)
    assert sum(isinstance(m, torch.nn.ReLU) for m in net.modules()) == 4
    for side in (16, 37):
        assert net(torch.rand(2, 1, side, side)).shape == (2, 1, side, side)
    frozen(net)
    assert not net.training and sum(p.requires_grad for p in net.parameters()) == 0
    x = torch.rand(1, 1, 16, 16, requires_grad=True)
    net(x).sum().backward()                     # gradients still reach the input
    assert x.grad is not None and all(p.grad is None for p in net.parameters())


def test_voxel_renderer_of_a_box_matches_its_hard_silhouette():
    tri = _box()
    pose = look_at(np.array([8.0, 5.0, 1.5]), np.array([0.5, 0.0, 0.0]))
    grid = voxels.occupancy(tri, 32, 3.2)
    assert grid.shape == (32, 32, 32) and 0 < grid.mean() < 0.2     # a shell, not a solid
    for size in (32, 64):
        intr = Intrinsics.centred(size, size, 35.0 * size / 32.0)
        hard = rasterizer.hard_silhouette(tri, pose, intr.K, size, size)
        p = torch.tensor(pose[None], dtype=torch.float32, requires_grad=True)
        out = voxels.render(torch.tensor(grid), p, torch.tensor(intr.K, dtype=torch.float32),
                            size, size)
        assert out.shape == (1, size, size) and 0 <= float(out.detach().min()) <= float(out.detach().max()) <= 1
        assert metrics.iou(hard, out[0].detach().numpy() > 0.5) > 0.8
        out.sum().backward()
        assert torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0
    # the box moved out of view leaves an empty image
    away = look_at(np.array([8.0, 5.0, 1.5]), np.array([40.0, 30.0, 1.5]))
    empty = voxels.render(torch.tensor(grid), torch.tensor(away[None], dtype=torch.float32),
                          torch.tensor(INTR.K, dtype=torch.float32), SIZE, SIZE)
    assert float(empty.max()) == 0.0


def test_a_render_mesh_keeps_the_silhouette_with_fewer_wider_triangles():
    tri = _sphere()
    small = simplified(tri, 300)
    assert 200 <= len(small) <= 330 < len(tri)
    assert area_share(rasterizer.widest_triangles(small, 300), small) == pytest.approx(1.0)
    pose = look_at(np.array([9.0, 3.0, 1.5]), np.zeros(3))
    a = rasterizer.hard_silhouette(tri, pose, INTR.K, SIZE, SIZE)
    b = rasterizer.hard_silhouette(small, pose, INTR.K, SIZE, SIZE)
    assert metrics.iou(a, b) > 0.95
    assert simplified(tri[:10], 300).shape == (10, 3, 3)          # fewer than the target: kept


@pytest.mark.slow
def test_object_centred_refinement_improves_the_iou_of_a_perturbed_true_pose():
    tri = _box()
    truth = look_at(np.array([8.0, 5.0, 1.5]), np.array([0.5, 0.0, 0.0]))
    mask = rasterizer.hard_silhouette(tri, truth, INTR.K, SIZE, SIZE)
    a_true, t_true = angles_zyx(truth[:3, :3]), truth[:3, 3]
    start_a = a_true + np.radians([3.0, -2.0, 4.0])
    start_t = t_true + np.array([0.3, -0.3, 0.1])
    s = RefineSettings(steps=25, resolution=SIZE, learning_rate=0.01, blur_px=2.0,
                       blur_final_px=0.5)
    out = refine(tri[None], start_a[None], start_t[None], mask[None], INTR.K, s,
                 progress=False)
    sil = [silhouettes(tri[None], out["angles"][:, i], out["translations"][:, i], INTR.K, SIZE)
           for i in (0, int(out["best"][0]))]
    before, after = (float(metrics.iou(mask, x[0])) for x in sil)
    assert after > before + 0.05
    assert out["align"][0, out["best"][0]] <= out["align"][0, 0]
    # the object-centred parameters start exactly at the given pose
    assert np.allclose(out["angles"][0, 0], start_a, atol=1e-5)
    assert np.allclose(out["translations"][0, 0], start_t, atol=1e-4)


def test_the_safeguard_returns_the_step_of_lowest_alignment_error():
    align = np.array([[0.3, 0.2, 0.25], [0.1, 0.2, 0.3]])
    assert chosen(align, RefineSettings(safeguard=True)).tolist() == [1, 0]
    assert chosen(align, RefineSettings(safeguard=False)).tolist() == [2, 2]


def test_scene_placements_put_every_camera_at_one_centre():
    poses = np.stack([look_at(np.array([8.0, 5.0, 1.5]), np.zeros(3)),
                      look_at(np.array([-6.0, 9.0, 1.5]), np.array([0.5, 0.5, 0.0]))])
    m = scene.placements(poses, [-30.0, 20.0])
    cams = m @ poses
    assert np.allclose(cams[:, :3, 3], [0.0, 0.0, 1.5])
    for mi, az in zip(m, (-30.0, 20.0), strict=True):          # the object at its azimuth
        assert np.degrees(np.arctan2(mi[1, 3], mi[0, 3])) == pytest.approx(az)
        assert np.allclose(mi[:3, :3] @ [0, 0, 1], [0, 0, 1])  # a turn about the vertical
    assert np.allclose(scene.predicted_placements(m, poses, poses[:, :3]), m)


def test_the_nano_cnn_fit_brings_the_raw_output_towards_the_hard_silhouette():
    from vehicles.pose import post

    tri = _box()
    rng = np.random.default_rng(4)
    poses = np.stack([look_at(np.array([9.0 * np.cos(a), 9.0 * np.sin(a), 1.5]), np.zeros(3))
                      for a in rng.uniform(0, 2 * np.pi, 6)])
    masks = np.stack([rasterizer.hard_silhouette(tri, p, INTR.K, SIZE, SIZE) for p in poses])
    s = post.NanoSettings(resolutions=(16,), steps=60, batch=6, learning_rate=1e-2)
    net, hist = post.fit(np.repeat(tri[None], 6, 0), poses, masks, INTR.K, s, progress=False)
    assert hist["loss_last"] < 0.5 * hist["loss_first"]
    assert sum(p.requires_grad for p in net.parameters()) == 0 and not net.training
