"""Sec. 4.3's room: the rasterizer (gradients, projection, in/out test, pyvista), the Euler
composition, the metrics, the encoder's shapes and the refinement on a fixed example."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from vehicles.pose import evaluate, metrics, rasterizer
from vehicles.pose.geometry import angles_zyx, euler_zyx, pose_matrix, project
from vehicles.pose.nets import Encoder
from vehicles.pose.refine import RefineSettings, refine
from vehicles.scenes.camera import Intrinsics, extrinsics, look_at

SIZE = 32
INTR = Intrinsics.centred(SIZE, SIZE, 35.0)


def _box(length=6.0, width=2.6, height=1.8) -> np.ndarray:
    """(12, 3, 3) a closed box's triangles, centred at the origin."""
    x, y, z = length / 2, width / 2, height / 2
    c = np.array([[sx * x, sy * y, sz * z] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return np.array([c[list(t)] for a, b, cc, d in quads for t in ((a, b, cc), (a, cc, d))])


def test_euler_composition_is_orthonormal_and_inverts():
    rng = np.random.default_rng(0)
    angles = rng.uniform(-np.pi, np.pi, (50, 3))
    angles[:, 1] = rng.uniform(-1.5, 1.5, 50)
    r = euler_zyx(torch.tensor(angles)).numpy()
    assert np.allclose(r @ r.transpose(0, 2, 1), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    assert np.allclose(angles_zyx(r), angles, atol=1e-9)
    # R = R_z(c) R_y(b) R_x(a): a quarter turn about z alone sends x to y
    quarter = euler_zyx(torch.tensor([0.0, 0.0, np.pi / 2], dtype=torch.float64)).numpy()
    assert np.allclose(quarter @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_projection_matches_opencv_and_the_camera_module():
    import cv2

    pose = look_at(np.array([9.0, -4.0, 1.5]), np.array([0.5, 0.3, 0.0]))
    pts = np.random.default_rng(1).uniform(-2, 2, (20, 3))
    ext = extrinsics(pose)
    rvec, _ = cv2.Rodrigues(ext[:, :3])
    ref, _ = cv2.projectPoints(pts, rvec, ext[:, 3], INTR.K, None)
    ours = project(torch.tensor(pts), torch.tensor(pose[None]), torch.tensor(INTR.K))[0].numpy()
    assert np.allclose(ours, ref[:, 0], atol=1e-9)


def test_a_triangle_is_positive_inside_and_zero_outside_for_both_windings():
    tri = np.array([[4.0, 4.0], [20.0, 6.0], [8.0, 24.0]])
    for v in (tri, tri[::-1].copy()):
        g = rasterizer.raster_raw(torch.tensor(v[None, None]), SIZE, SIZE)[0].numpy()
        assert g[12, 10] > 0.1            # pixel (row 12, column 10) is inside
        assert g[2, 30] == 0 and g[30, 2] == 0
        assert g.max() == pytest.approx(np.tanh(1.0), rel=1e-6)  # F_norm's peak


def test_tiles_equal_the_dense_rasterizer():
    rng = np.random.default_rng(2)
    v2d = torch.tensor(rng.uniform(-4, SIZE + 4, (2, 30, 3, 2)))
    dense = rasterizer.raster_raw(v2d, SIZE, SIZE)
    tiles = rasterizer.raster_tiles(v2d, SIZE, SIZE)
    assert torch.allclose(dense, tiles, atol=1e-10)


@pytest.mark.slow
def test_gradients_match_finite_differences():
    tri = torch.tensor([[[5.3, 4.1], [13.7, 6.2], [7.9, 14.6]],
                        [[9.1, 9.4], [15.2, 10.3], [10.4, 15.7]]], dtype=torch.float64)[None]
    tri.requires_grad_(True)
    for fn in (rasterizer.raster_raw, rasterizer.raster_tiles):
        assert torch.autograd.gradcheck(lambda v, fn=fn: fn(v, 16, 16), (tri,), atol=1e-6)
    pose = torch.tensor(look_at(np.array([9.0, -3.0, 1.5]), np.zeros(3))[None],
                        requires_grad=True)
    box = torch.tensor(_box()[:4])
    k = torch.tensor(Intrinsics.centred(16, 16, 18.0).K)
    assert torch.autograd.gradcheck(
        lambda p: rasterizer.render(box, p, k, 16, 16, dense=True), (pose,), atol=1e-5)


@pytest.mark.slow
def test_the_in_out_test_matches_pyvista():
    from vehicles.scenes.render import Instance, Renderer

    tri = _box()
    faces = np.arange(len(tri) * 3).reshape(-1, 3)
    pose = look_at(np.array([8.0, 5.0, 1.5]), np.array([0.5, 0.0, 0.0]))
    with Renderer(SIZE, SIZE) as r:
        r.set_scene([Instance(tri.reshape(-1, 3), faces, np.full((12, 3), 200, np.uint8), 1)])
        truth = r.render(pose, INTR, near=0.1, far=100.0, normals=False).silhouette
    ours = rasterizer.hard_silhouette(tri, pose, INTR.K, SIZE, SIZE)
    assert truth.sum() > 50
    assert metrics.iou(ours, truth) > 0.97


def test_widest_triangles_keep_the_largest():
    tri = _box()
    tri[0] *= 0.01
    kept = rasterizer.widest_triangles(tri, 11)
    assert len(kept) == 11 and not np.any(np.all(kept == tri[0], axis=(1, 2)))


def test_geodesic_distance_of_known_rotations():
    r = euler_zyx(torch.tensor([[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [0.0, 0.0, 2.5]],
                               dtype=torch.float64)).numpy()
    eye = np.repeat(np.eye(3)[None], 3, 0)
    assert np.allclose(metrics.geodesic(eye, r), [0.0, 0.3, 2.5])
    assert metrics.geodesic_log(eye[1], r[1]) == pytest.approx(0.3, abs=1e-9)
    assert metrics.accuracy_at(np.array([0.1, 0.6])).tolist() == [1.0, 0.0]
    a = np.zeros((4, 4), bool)
    a[:2] = True
    assert metrics.iou(a, a.T) == pytest.approx(4 / 12)


def test_encoder_shapes_and_valid_poses():
    for head in ("cos_sin", "cos"):
        net = Encoder(input_px=32, channels=(4, 4, 8, 8, 8), hidden=16, angles=head)
        logits, angles, t = net(torch.zeros(2, 1, 32, 32))
        assert logits.shape == (2, 3) and angles.shape == (2, 3) and t.shape == (2, 3)
        r = pose_matrix(angles, t)[:, :, :3]
        assert torch.allclose(r @ r.transpose(1, 2), torch.eye(3).expand(2, 3, 3), atol=1e-5)


@pytest.mark.slow
def test_refinement_moves_a_shifted_pose_towards_the_truth():
    """The camera's own parameters (the first version's); the object-centred ones are tested in
    test_vehicles_pose_parts.py."""
    tri = _box()
    truth = look_at(np.array([8.0, 5.0, 1.5]), np.array([0.5, 0.0, 0.0]))
    mask = rasterizer.hard_silhouette(tri, truth, INTR.K, SIZE, SIZE)
    a_true, t_true = angles_zyx(truth[:3, :3]), truth[:3, 3]
    start_t = t_true + np.array([0.6, -0.6, 0.0])
    s = RefineSettings(steps=25, resolution=SIZE, learning_rate=0.01, blur_px=2.0,
                       blur_final_px=1.0, parameters="camera")
    out = refine(tri[None], a_true[None], start_t[None], mask[None], INTR.K, s, progress=False)
    err = metrics.translation_error(t_true, out["translations"][0])
    assert err[-1] < 0.95 * err[0]
    assert out["loss"][0, -1] < out["loss"][0, 0]


def test_statements_and_tables_have_their_columns():
    rng = np.random.default_rng(3)
    n = 40
    eye = np.repeat(np.eye(3)[None], n, 0)
    masks = rng.random((n, 8, 8)) > 0.5
    before = evaluate.scores(eye, np.zeros((n, 3)), eye, np.ones((n, 3)), np.zeros(n),
                             np.zeros(n), masks, masks)
    after = before.assign(iou=before["iou"] * 0 + 0.9)
    table = evaluate.table_4_3({"encoder": before, "encoder+refinement": after}, draws=50)
    g = evaluate.gains(before, after, draws=50)
    t44 = evaluate.table_4_4({16: (before, after), 32: (before, after)}, draws=50)
    steps = evaluate.error_by_step(eye, np.repeat(eye[:, None], 3, 1), np.zeros((n, 3)),
                                   np.zeros((n, 3, 3)))
    claims = evaluate.statements(table, g, t44, steps)
    assert list(claims.columns) == ["claim", "thesis", "ours", "holds", "decidable", "reason"]
    assert bool(claims.iloc[0]["holds"]) is False and table.loc["encoder", "miou"] == 1.0
    assert len(steps) == 3 and t44["d_iou"].tolist() == pytest.approx([0.9 - before["iou"].mean()] * 2)
