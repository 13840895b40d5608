"""Warp and Learn (vehicles.novelview): the geometric half against the renderer, the visibility
model on a box, the symmetric mapping, the networks' shapes and ranges, the metrics."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
import pytest

from vehicles.meshes import KEYPOINT_NAMES, PLANES, ModelSettings, plane_indices
from vehicles.meshes.world import make_model
from vehicles.novelview import geometry as geo
from vehicles.novelview import metrics
from vehicles.novelview.data import WHITE_LAB, Ablation, Cad, from_lab, seed, to_lab
from vehicles.scenes.camera import Intrinsics
from vehicles.scenes.render import Instance, Lighting, Renderer

SIZE = 128
INTR = Intrinsics.centred(SIZE, SIZE, 300.0)


@pytest.fixture(scope="module")
def sedan():
    return make_model(ModelSettings(), "sedan", 1)


@pytest.fixture(scope="module")
def renders(sedan):
    """The sedan at four views under one overhead sun (a Lambertian planar face then has one
    colour from every view, and the two sides the same)."""
    cad = Cad.of(sedan)
    views = {"a": (60.0, 10.0, 3.0), "b": (120.0, 20.0, 3.0), "left": (90.0, 10.0, 3.0),
             "right": (270.0, 10.0, 3.0)}
    out = {}
    with Renderer(SIZE, SIZE) as r:
        r.set_scene([Instance(sedan.vertices, sedan.faces, sedan.face_colours(), 1)])
        for name, view in views.items():
            out[name] = r.render(geo.view_pose(view, cad.length, cad.centre), INTR,
                                 Lighting(sun_elevation_deg=89.0), normals=False).rgb
    return cad, views, out


def _warp_error(cad, views, images, src: str, dst: str, plane: str, target: str,
                h: np.ndarray | None = None) -> tuple[float, int]:
    ks, kd = cad.keypoints(views[src], INTR), cad.keypoints(views[dst], INTR)
    dst_idx = plane_indices(target) if target == plane else geo.mirror_points(plane)
    if h is None:
        h = geo.homography(ks[plane_indices(plane)], kd[dst_idx])
    carry = [geo.Carry(n, target if n == plane else None, h if n == plane else None)
             for n in geo.PLANE_NAMES]
    patches, masks = geo.warp_patches(images[src].astype(np.float32), ks, carry, SIZE)
    q = geo.PLANE_NAMES.index(target)
    truth = cv2.erode(geo.plane_masks(kd, SIZE)[q].astype(np.uint8), np.ones((5, 5))) > 0
    sel = masks[q] & truth
    err = np.abs(patches[q][sel] - images[dst][sel].astype(np.float32)).max(axis=1)
    # the share of pixels off by more than 25 grey levels (edges between parts alias a little)
    return float(np.mean(err > 25)), int(sel.sum())


def test_homography_carries_a_planar_face_onto_its_true_render(renders):
    cad, views, images = renders
    err, n = _warp_error(cad, views, images, "a", "b", "left", "left")
    assert n > 300, "the left side must cover the destination's patch"
    # the same patch with a wrong homography (a 5-pixel shift) must be far worse
    ks, kd = cad.keypoints(views["a"], INTR), cad.keypoints(views["b"], INTR)
    shifted = geo.homography(ks[plane_indices("left")], kd[plane_indices("left")] + [5.0, 0.0])
    wrong, _ = _warp_error(cad, views, images, "a", "b", "left", "left", shifted)
    assert err < 0.15, f"{err:.0%} of the left side's pixels off by more than 25 grey levels"
    assert wrong > 1.8 * err


def test_symmetric_homography_carries_the_left_side_onto_the_right(renders):
    cad, views, images = renders
    err, n = _warp_error(cad, views, images, "left", "right", "left", "right")
    assert n > 300
    assert err < 0.05, f"{err:.0%} of the mirrored side's pixels off by more than 25 levels"


def test_symmetry_maps_left_keypoints_to_right(sedan):
    names = [KEYPOINT_NAMES[i] for i in geo.mirror_points("left")]
    assert names == [n.replace("left", "right") for n in PLANES["left"]]
    kp = sedan.keypoints
    left = kp[plane_indices("left")]
    right = kp[geo.mirror_points("left")]
    np.testing.assert_allclose(right, left * [1.0, -1.0, 1.0], atol=1e-9)
    assert geo.mirror_points("roof") == [plane_indices("roof")[i] for i in (1, 0, 3, 2)]


def test_plan_carries_uses_the_mirror_only_where_the_rule_says():
    kp = np.random.default_rng(0).uniform(10, 100, (12, 2))
    vis = dict(zip(geo.PLANE_NAMES, range(5), strict=True))

    def flags(*names):
        out = np.zeros(5, bool)
        out[[vis[n] for n in names]] = True
        return out

    plan = {c.plane: c.target for c in geo.plan_carries(kp, kp + 1, flags("left", "front"),
                                                        flags("right", "front"))}
    assert plan == {"left": "right", "right": None, "roof": None, "front": "front",
                    "back": None}
    plan = {c.plane: c.target for c in geo.plan_carries(kp, kp + 1, flags("left", "front"),
                                                        flags("right", "front"),
                                                        symmetry=False)}
    assert plan["left"] is None and plan["front"] == "front"


def _box_keypoints(length=4.0, width=2.0, low=0.8, high=1.5) -> np.ndarray:
    """A box whose five planes are its faces: wheels at the bottom corners, lights and trunk at
    ``low`` on the end faces, the windows' corners on the top."""
    x, y = length / 2, width / 2
    pts = {"left_front_wheel": (x, y, 0), "right_front_wheel": (x, -y, 0),
           "left_back_wheel": (-x, y, 0), "right_back_wheel": (-x, -y, 0),
           "upper_left_windshield": (x, y, high), "upper_right_windshield": (x, -y, high),
           "upper_left_rearwindow": (-x, y, high), "upper_right_rearwindow": (-x, -y, high),
           "left_front_light": (x, y, low), "right_front_light": (x, -y, low),
           "left_back_trunk": (-x, y, low), "right_back_trunk": (-x, -y, low)}
    return np.array([pts[n] for n in KEYPOINT_NAMES], float)


@pytest.mark.parametrize("view, expected", [
    ((0.0, 0.0), {"front"}),
    ((90.0, 0.0), {"left"}),
    ((270.0, 0.0), {"right"}),
    ((180.0, 0.0), {"back"}),
    ((45.0, 40.0), {"front", "left", "roof"}),
    ((225.0, 40.0), {"back", "right", "roof"}),
    ((0.0, 89.0), {"roof"}),
])
def test_visibility_model_on_a_box(view, expected):
    kp = _box_keypoints()
    centre = np.array([0.0, 0.0, 0.75])
    visible = geo.visible_planes(kp, (*view, 3.0), 4.0, centre, INTR)
    assert {n for n, v in zip(geo.PLANE_NAMES, visible, strict=True) if v} == expected


def test_plane_masks_fill_the_polygon():
    kp = np.zeros((12, 2))
    kp[plane_indices("roof")] = [(10, 10), (30, 10), (30, 20), (10, 20)]
    mask = geo.plane_masks(kp, 40)[geo.PLANE_NAMES.index("roof")]
    assert 20 * 10 <= mask.sum() <= 21 * 11  # fillPoly takes the boundary pixels too
    assert mask[15, 20] and not mask[25, 20]


def test_central_crop_is_a_tenth_of_the_side():
    im = np.zeros((40, 40, 3), np.float32)
    im[18:22, 18:22] = 1.0
    crop = geo.central_crop(im)
    assert crop.shape == im.shape and np.allclose(crop, 1.0)


def test_seed_layout_and_ablations(renders):
    cad, views, images = renders
    lab = to_lab(images["a"])
    ks = cad.keypoints(views["a"], INTR)
    sketch = np.zeros((SIZE, SIZE, 3), np.float32)
    sketch[40:80, 30:90] = 0.5
    x, masks = seed(lab, ks, cad, views["a"], views["b"], sketch, INTR, dewarp=False)
    assert x.shape == (21, SIZE, SIZE) and masks.shape == (5, SIZE, SIZE)
    assert np.allclose(x[:3].transpose(1, 2, 0), sketch)
    assert masks[geo.PLANE_NAMES.index("left")].sum() > 300
    x2, _ = seed(lab, ks, cad, views["a"], views["b"], sketch, INTR, dewarp=True,
                 ablation=Ablation(sketch=False, prior=False))
    assert not x2[:6].any() and x2[6:].any()


def test_lab_round_trip():
    rgb = np.random.default_rng(1).integers(0, 256, (2, 8, 8, 3)).astype(np.uint8)
    lab = to_lab(rgb)
    assert lab.min() >= -1 and lab.max() <= 1
    back = np.abs(from_lab(lab).astype(int) - rgb)
    assert back.mean() < 1.5 and back.max() <= 12  # 8-bit LAB quantises a little
    white = to_lab(np.full((1, 1, 1, 3), 255, np.uint8))[0, 0, 0]
    np.testing.assert_allclose(white, WHITE_LAB, atol=1e-6)


def test_networks_output_shape_and_range():
    import torch

    from vehicles.novelview.nets import ICN, FeatureNet, PatchDiscriminator, ViewEncoderDecoder

    torch.manual_seed(0)
    x = torch.randn(2, 21, 32, 32) * 3
    y = ICN(width=4)(x)
    assert y.shape == (2, 3, 32, 32) and y.abs().max() <= 1
    d = PatchDiscriminator(width=4)(y)
    assert d.shape[:2] == (2, 1)
    z = ViewEncoderDecoder(size=32, width=4)(torch.randn(2, 3, 32, 32), torch.randn(2, 8))
    assert z.shape == (2, 3, 32, 32) and z.abs().max() <= 1
    f = FeatureNet(width=4)
    fam, az = f(torch.randn(3, 3, 32, 32))
    assert fam.shape == (3, 3) and az.shape == (3, 12)
    assert f.features(torch.randn(3, 3, 32, 32)).shape == (3, 16)


def test_metrics_on_identical_and_shifted_images():
    rng = np.random.default_rng(0)
    im = cv2.GaussianBlur(rng.integers(0, 256, (32, 32, 3)).astype(np.uint8), (5, 5), 1.5)
    shifted = np.roll(im, 3, axis=1)
    assert metrics.l1(im, im)[0] == 0
    assert metrics.ssim(im, im)[0] == pytest.approx(1.0)
    assert metrics.l1(im, shifted)[0] > 0.01
    assert metrics.ssim(im, shifted)[0] < 0.9
    acts = [rng.normal(size=(1, 4, 8, 8))]
    assert metrics.perceptual_distance(acts, acts)[0] == pytest.approx(0.0)
    assert metrics.perceptual_distance(acts, [a + rng.normal(size=a.shape) for a in acts])[0] > 0


def test_ssim_of_two_constant_images_is_the_luminance_term():
    a, b = 0.2, 0.6
    got = metrics.ssim(np.full((16, 16, 3), a), np.full((16, 16, 3), b))[0]
    c1 = metrics.SSIM_K1 ** 2
    assert got == pytest.approx((2 * a * b + c1) / (a * a + b * b + c1))


def test_frechet_distance_of_shifted_gaussians_is_the_squared_shift():
    x = np.random.default_rng(0).normal(size=(4000, 3))
    assert metrics.frechet_distance(x, x) == pytest.approx(0.0, abs=1e-6)
    assert metrics.frechet_distance(x, x + [2.0, 0.0, 0.0]) == pytest.approx(4.0, rel=1e-6)
    assert np.isnan(metrics.frechet_distance(x[:1], x))


@pytest.mark.slow
def test_icn_fit_is_cached_and_reloaded(tmp_path, renders, monkeypatch):
    """Cache-or-train: a second call with the same data, settings and code loads the weights
    (training again would raise), and they are the fitted ones."""
    import torch

    from vehicles.novelview import train as train_mod
    from vehicles.novelview.data import SketchRenderer, Views

    from conftest import private_data

    cad, views, images = renders
    size = 32
    intr = Intrinsics.centred(size, size, 300.0 * size / SIZE)
    names = ["a", "b", "left", "right"]
    small = np.stack([cv2.resize(images[n], (size, size), interpolation=cv2.INTER_AREA)
                      for n in names])
    vs = Views(images=small, keypoints=np.stack([cad.keypoints(views[n], intr) for n in names]),
               model_id=np.full(4, 1), family=np.full(4, "sedan"), split=np.full(4, "train"),
               azimuth=np.array([views[n][0] for n in names]),
               elevation=np.array([views[n][1] for n in names]), factor=np.full(4, 3.0))
    with SketchRenderer(intr) as r:
        sk = np.stack([r.sketch(cad, views[n]) for n in names])
    s = train_mod.TrainSettings(width=2, epochs=2, batch_size=2, snapshots=(1,))
    with private_data(tmp_path / "data"):
        net, curve, snaps = train_mod.icn(vs, {"sedan": cad}, sk, intr, s, progress=False)

        def refuse(*args, **kwargs):
            raise AssertionError("trained again instead of loading the cache")

        monkeypatch.setattr(train_mod, "fit_icn", refuse)
        again, curve2, snaps2 = train_mod.icn(vs, {"sedan": cad}, sk, intr, s, progress=False)
        # the outputs of Table 4.5's methods: computed once, then read back, until a network
        # changes
        from vehicles.novelview import evaluate as evaluate_mod

        pairs = pd.DataFrame({"model_id": 1, "family": "sedan", "src": [0, 0, 1],
                              "tgt": [1, 2, 3], "src_azimuth": views["a"][0],
                              "azimuth": [views[n][0] for n in ("b", "left", "right")],
                              "elevation": 10.0})
        target_sketches = sk[pairs["tgt"].to_numpy()]
        nets = {"ours": net}
        outputs = evaluate_mod.generate(["patches", "ours"], nets, vs, pairs, {"sedan": cad},
                                        target_sketches, intr)
        assert {k: v.shape for k, v in outputs.items()} == {"patches": (3, size, size, 3),
                                                           "ours": (3, size, size, 3)}
        computed = []
        real_generate = evaluate_mod._generate
        monkeypatch.setattr(evaluate_mod, "_generate",
                            lambda *a, **k: computed.append(1) or real_generate(*a, **k))
        again_out = evaluate_mod.generate(["patches", "ours"], nets, vs, pairs, {"sedan": cad},
                                          target_sketches, intr, chunk=2)
        assert computed == [] and all(np.array_equal(again_out[m], outputs[m]) for m in outputs)
        evaluate_mod.generate(["patches", "ours"], {"ours": snaps2[1]}, vs, pairs,
                              {"sedan": cad}, target_sketches, intr)  # other weights
        assert computed == [1]
    assert len(curve) == 2 and curve == curve2 and set(snaps2) == {1}
    for a, b in zip(net.state_dict().values(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert any(not torch.equal(a, b) for a, b in zip(net.state_dict().values(),
                                                     snaps2[1].state_dict().values(),
                                                     strict=True))


def test_scores_are_cached_by_the_images_and_the_feature_network(tmp_path, monkeypatch):
    import torch

    from vehicles.novelview import evaluate
    from vehicles.novelview.nets import FeatureNet

    from conftest import private_data

    rng = np.random.default_rng(0)
    true = rng.integers(0, 256, (5, 32, 32, 3), dtype=np.uint8)
    outputs = {"ours": np.clip(true.astype(int) + rng.integers(-30, 30, true.shape), 0, 255)
               .astype(np.uint8), "patches": true[::-1].copy()}
    torch.manual_seed(0)
    features = FeatureNet(width=4).eval()
    with private_data(tmp_path / "data"):
        first = evaluate.score_outputs(outputs, true, features)
        assert set(first) == {"ours", "patches"} and all(len(t) == 5 for t in first.values())
        direct = evaluate.score(outputs["ours"], true, lambda im: _feature_acts(features, im))
        pd.testing.assert_frame_equal(first["ours"], direct)
        calls = []
        real = evaluate.score
        monkeypatch.setattr(evaluate, "score", lambda *a: calls.append(1) or real(*a))
        again = evaluate.score_outputs(outputs, true, features)
        assert calls == []
        for m in outputs:
            pd.testing.assert_frame_equal(again[m], first[m])
        with torch.no_grad():
            next(features.parameters()).add_(0.5)  # other weights: scored again
        evaluate.score_outputs(outputs, true, features)
        assert calls == [1, 1]
        evaluate.score_outputs({"ours": true}, true, features)  # other images: scored again
        assert calls == [1, 1, 1]


def _feature_acts(features, images):
    from vehicles.novelview.train import activations

    return activations(features, images)
