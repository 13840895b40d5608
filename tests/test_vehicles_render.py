"""Off-screen rendering: deterministic, silhouettes equal to an independent projection of the
mesh, exact instance numbers, metric depth, camera-frame normals, quiet stderr."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from dreyeve import paths
from vehicles.meshes import KEYPOINT_NAMES, ModelSettings, make_models
from vehicles.scenes.camera import (
    Intrinsics,
    extrinsics,
    look_at,
    project,
    viewpoint_of,
    viewpoint_pose,
)
from vehicles.scenes.medoid import hog, medoid_index
from vehicles.scenes.render import Instance, Lighting, Renderer, keypoint_visibility


def rasterise(uv: np.ndarray, faces: np.ndarray, h: int, w: int) -> np.ndarray:
    """Pixels (bool (h, w)) whose centre (c + 0.5, r + 0.5) lies in a projected triangle, by
    edge functions: written here, independent of VTK."""
    mask = np.zeros((h, w), dtype=bool)
    rows, cols = np.mgrid[0:h, 0:w]
    px, py = cols + 0.5, rows + 0.5
    for a, b, c in uv[faces]:
        x0, x1 = int(max(0, np.floor(min(a[0], b[0], c[0])))), int(min(w - 1, max(a[0], b[0],
                                                                                    c[0])))
        y0, y1 = int(max(0, np.floor(min(a[1], b[1], c[1])))), int(min(h - 1, max(a[1], b[1],
                                                                                    c[1])))
        if x1 < x0 or y1 < y0:
            continue
        x, y = px[y0:y1 + 1, x0:x1 + 1], py[y0:y1 + 1, x0:x1 + 1]
        e = [(q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0])
             for p, q in ((a, b), (b, c), (c, a))]
        inside = ((e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)) | ((e[0] <= 0) & (e[1] <= 0)
                                                              & (e[2] <= 0))
        mask[y0:y1 + 1, x0:x1 + 1] |= inside
    return mask


@pytest.fixture(scope="module")
def model():
    return make_models(ModelSettings(per_family=1, seed=5))[2]  # a cargo model


@pytest.fixture(scope="module")
def renderer():
    with Renderer(96, 96) as r:
        yield r


def test_camera_conventions():
    pose = look_at(np.array([10.0, 0.0, 0.0]), np.zeros(3))
    assert np.allclose(pose[:3, 2], [1, 0, 0])  # Blender: the camera looks along its -z
    intr = Intrinsics.centred(100, 80, 50.0)
    uv, z = project(np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), pose, intr)
    assert z == pytest.approx([10.0, 10.0, 10.0])
    assert uv[0] == pytest.approx([50.0, 40.0])
    assert uv[1][0] > 50  # facing a car's front, its left side (+y) is on the image's right
    assert uv[2][1] < 40  # up is up
    assert np.allclose(extrinsics(pose)[:, :3] @ pose[:3, :3], np.diag([1, -1, -1]))
    for az, el, d in ((0.0, 10.0, 7.0), (90.0, 30.0, 12.0), (330.0, 0.0, 5.0)):
        assert viewpoint_of(viewpoint_pose(az, el, d)) == pytest.approx((az, el, d))
    assert viewpoint_pose(0.0, 0.0, 5.0)[0, 3] == pytest.approx(5.0)  # az 0: the front (+x)
    assert viewpoint_pose(90.0, 0.0, 5.0)[1, 3] == pytest.approx(5.0)  # az 90: the left (+y)
    assert Intrinsics.blender_default().fx == pytest.approx(140.0)


@pytest.mark.slow
def test_silhouette_equals_the_projection_of_the_mesh(model, renderer):
    intr = Intrinsics.centred(96, 96, 180.0)
    renderer.set_scene([Instance(model.vertices, model.faces, model.face_colours(), 1)])
    for az, el in ((30.0, 15.0), (90.0, 5.0), (200.0, 40.0)):
        pose = viewpoint_pose(az, el, 3.2 * model.extent[0], np.array([0, 0, 1.0]))
        out = renderer.render(pose, intr)
        uv, _ = project(model.vertices, pose, intr)
        expected = rasterise(uv, model.faces, 96, 96)
        iou = (out.silhouette & expected).sum() / (out.silhouette | expected).sum()
        assert iou > 0.99, (az, el, iou)


def test_render_is_deterministic_and_lighting_changes_only_rgb(model, renderer):
    intr = Intrinsics.centred(96, 96, 180.0)
    renderer.set_scene([Instance(model.vertices, model.faces, model.face_colours(), 1)])
    pose = viewpoint_pose(60.0, 20.0, 20.0, np.array([0, 0, 1.0]))
    light = Lighting.draw(np.random.default_rng(0))
    a = renderer.render(pose, intr, light)
    b = renderer.render(pose, intr, Lighting.draw(np.random.default_rng(0)))
    for name in ("rgb", "instance", "depth", "normals"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    c = renderer.render(pose, intr, Lighting(sun_azimuth_deg=250, sun_elevation_deg=20,
                                             sun_intensity=0.6, ambient=0.2))
    assert not np.array_equal(a.rgb, c.rgb)
    np.testing.assert_array_equal(a.instance, c.instance)
    assert (a.rgb[~a.silhouette] == 255).all()  # white background


def test_instance_numbers_depth_and_normals_of_a_known_scene():
    """Two squares facing the camera at 4 m and 6 m: exact numbers, depths, normals."""
    square = np.array([[0, -1, -1], [0, 1, -1], [0, 1, 1], [0, -1, 1]], dtype=float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])  # normal +x, towards a camera on +x
    near = Instance(square * [1, 0.5, 0.5] + [4.0, 0, 0], faces, np.full((2, 3), 200, np.uint8),
                    1)
    far = Instance(square * [1, 2, 2] + [2.0, 0, 0], faces, np.full((2, 3), 90, np.uint8), 70000)
    intr = Intrinsics.centred(64, 64, 64.0)
    pose = look_at(np.array([8.0, 0.0, 0.0]), np.zeros(3))
    with Renderer(64, 64) as r:
        r.set_scene([near, far])
        out = r.render(pose, intr, near=0.5, far=50.0)
    assert set(np.unique(out.instance)) == {0, 1, 70000}
    assert out.depth[out.instance == 1] == pytest.approx(4.0, abs=2e-3)
    assert out.depth[out.instance == 70000] == pytest.approx(6.0, abs=2e-3)
    assert np.isnan(out.depth[out.instance == 0]).all()
    n = out.normals[out.instance > 0]
    assert n == pytest.approx(np.tile([0.0, 0.0, -1.0], (len(n), 1)), abs=0.01)
    # the near square spans 2 * 0.5 m at 4 m: 16 px wide at f = 64
    cols = np.where((out.instance == 1).any(axis=0))[0]
    assert len(cols) == 16


def test_keypoint_visibility_follows_the_side_seen(model, renderer):
    intr = Intrinsics.centred(96, 96, 180.0)
    renderer.set_scene([Instance(model.vertices, model.faces, model.face_colours(), 1)])
    pose = viewpoint_pose(90.0, 10.0, 3.5 * model.extent[0], np.array([0, 0, 1.0]))
    out = renderer.render(pose, intr)
    uv, visible = keypoint_visibility(model.keypoints, pose, intr, out.depth)
    seen = {n for n, v in zip(KEYPOINT_NAMES, visible, strict=True) if v}
    assert {"left_front_wheel", "left_back_wheel", "upper_left_windshield"} <= seen
    assert not {"right_front_wheel", "right_back_wheel"} & seen
    for (u, v), vis in zip(uv, visible, strict=True):
        if vis:  # a visible keypoint lands on (or next to) the silhouette
            r, c = int(v), int(u)
            assert out.silhouette[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2].any()


def test_hog_by_hand_and_medoid():
    image = np.zeros((64, 64), dtype=np.uint8)
    image[32:] = 200  # one horizontal edge: vertical gradients, orientation 90 degrees
    d = hog(image).reshape(-1, 9)
    assert d.shape == (7 * 7 * 4, 9)
    assert np.argmax(d.sum(axis=0)) == 4  # the bin centred on 90 degrees
    assert hog(image * 0.5 + 10).round(3) == pytest.approx(hog(image).round(3), abs=2e-3)
    points = np.array([[0.0, 0.0], [1.0, 0.0], [0.4, 0.1], [5.0, 5.0]])
    assert medoid_index(points) == 2


@pytest.mark.slow
def test_headless_render_prints_nothing_on_stderr(tmp_path):
    code = ("import numpy as np\n"
            "from vehicles.scenes.render import Renderer, Instance\n"
            "from vehicles.scenes.camera import Intrinsics, look_at\n"
            "r = Renderer(32, 32)\n"
            "v = np.array([[0, -1, -1], [0, 1, -1], [0, 1, 1.0]])\n"
            "r.set_scene([Instance(v, np.array([[0, 1, 2]]), np.full((1, 3), 99, np.uint8), 1)])\n"
            "out = r.render(look_at(np.array([5.0, 0, 0]), np.zeros(3)), "
            "Intrinsics.centred(32, 32, 32.0))\n"
            "print(int(out.silhouette.sum()))\n")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["PYTHONPATH"] = str(paths.REPO_ROOT / "lib")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env=env, timeout=120, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip()) > 0
    assert result.stderr == ""
