"""Sec. 4.2's bird's-eye mapping: the metrics on hand-made boxes, the homography baseline exact
on a planar mapping, the grid baseline's densities, SDPN's shapes and ranges, the filter on
constructed occlusions, the splits and the statements."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from vehicles.birdseye import evaluate, metrics, nets
from vehicles.birdseye.baselines import GridModel, HomographyModel, apply_homography
from vehicles.birdseye.pairs import FRONTAL, split_runs
from vehicles.birdseye.postprocess import FilterSettings, discriminate, filter_quality

# --------------------------------------------------------------------------------------------
# metrics


def test_iou_of_nested_disjoint_and_equal_boxes():
    true = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 4, 2]], float)
    pred = np.array([[2, 2, 7, 7], [20, 0, 30, 10], [0, 0, 10, 10], [2, 0, 6, 2]], float)
    assert metrics.iou(pred, true) == pytest.approx([25 / 100, 0.0, 1.0, 4 / 12])
    assert metrics.iou(true, pred) == pytest.approx(metrics.iou(pred, true))


def test_centroid_size_and_aspect_errors_by_hand():
    true = np.array([[0, 0, 10, 20]], float)  # w 10, h 20, centre (5, 10)
    pred = np.array([[3, 4, 18, 14]], float)  # w 15, h 10, centre (10.5, 9)
    assert metrics.centroid_distance(pred, true) == pytest.approx([np.hypot(5.5, 1.0)])
    assert metrics.height_error(pred, true) == pytest.approx([0.5])
    assert metrics.width_error(pred, true) == pytest.approx([0.5])
    assert metrics.aspect_error(pred, true) == pytest.approx([abs(15 / 10 - 10 / 20)])
    flat = np.array([[0, 5, 10, 5]], float)  # zero height: floored at MIN_SIDE_PX
    assert np.isfinite(metrics.aspect_error(flat, true)).all()


def test_ordering_counts_the_swapped_boxes():
    boxes, n = metrics.ordered(np.array([[5, 0, 1, 2], [0, 0, 1, 1], [0, 3, 1, 1]], float))
    assert n == 2
    assert (boxes[:, 0] <= boxes[:, 2]).all() and (boxes[:, 1] <= boxes[:, 3]).all()


# --------------------------------------------------------------------------------------------
# baselines


def _planar_pairs(h: np.ndarray, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Frontal boxes and bird's-eye boxes whose bottom corners are the frontal ones mapped by
    ``h`` (which keeps rows rows: a level camera over a plane), height 0.1."""
    rng = np.random.default_rng(seed)
    x0 = rng.uniform(0.05, 0.6, n)
    y1 = rng.uniform(0.55, 0.95, n)
    frontal = np.stack([x0, y1 - 0.1, x0 + rng.uniform(0.05, 0.3, n), y1], axis=1)
    left = apply_homography(h, frontal[:, [0, 3]])
    right = apply_homography(h, frontal[:, [2, 3]])
    assert np.allclose(left[:, 1], right[:, 1])
    birdeye = np.stack([left[:, 0], left[:, 1] - 0.1, right[:, 0], left[:, 1]], axis=1)
    return frontal, birdeye


def test_homography_baseline_is_exact_on_a_planar_mapping():
    h = np.array([[1.3, 0.2, -0.1], [0.0, 2.0, -0.9], [0.0, 1.5, 1.0]])
    frontal, birdeye = _planar_pairs(h, 40)
    model = HomographyModel().fit(frontal, birdeye)
    assert model.h == pytest.approx(h / h[2, 2], abs=1e-6)
    test_f, test_b = _planar_pairs(h, 10, seed=1)
    assert model.predict(test_f) == pytest.approx(test_b, abs=1e-6)
    assert model.mean_height == pytest.approx(0.1)


def test_grid_densities_count_both_corners_and_sampling_follows_them():
    grid = GridModel(rows=2, cols=2, seed=3)
    # frontal TL in cell 0 twice -> bird's-eye TL cells 1 and 3; BR in cell 3 -> cell 2, twice
    frontal = np.array([[0.1, 0.1, 0.9, 0.9], [0.2, 0.2, 0.8, 0.8]])
    birdeye = np.array([[0.6, 0.1, 0.3, 0.6], [0.6, 0.7, 0.2, 0.9]])
    grid.fit(frontal, birdeye)
    cells, p = grid.density(0)
    assert dict(zip(cells.tolist(), p.tolist(), strict=True)) == {1: 0.5, 3: 0.5}
    cells, p = grid.density(3)
    assert dict(zip(cells.tolist(), p.tolist(), strict=True)) == {2: 1.0}
    assert grid.density(1)[0].size == 0
    many = grid.predict(np.tile([[0.1, 0.1, 0.9, 0.9]], (400, 1)))
    # TL sampled from {cell 1 centre (0.75, 0.25), cell 3 centre (0.75, 0.75)}, BR cell 2 (0.25, 0.75)
    assert set(np.round(many[:, 1], 2)) <= {0.25, 0.75}
    assert abs((many[:, 1] == 0.25).mean() - 0.5) < 0.1
    assert np.allclose(many[:, [0, 2]], [0.25, 0.75])  # ordered: x from BR's 0.25 to TL's 0.75
    # an unseen frontal cell borrows its nearest seen cell's distribution (cell 1 -> 0 or 3)
    again = grid.predict(np.array([[0.9, 0.1, 0.9, 0.9]]))
    assert again.shape == (1, 4)
    assert np.array_equal(grid.predict(frontal), grid.predict(frontal))  # seeded


# --------------------------------------------------------------------------------------------
# networks


def test_sdpn_and_mlp_shapes_ranges_and_matched_parameters():
    torch.manual_seed(0)
    sdpn = nets.build("sdpn", width_scale=0.125, cnn_channels=(8, 16))
    mlp = nets.build("mlp", width_scale=0.125, cnn_channels=(8, 16))
    n_sdpn, n_mlp = nets.trainable_parameters(sdpn), nets.trainable_parameters(mlp)
    assert abs(n_sdpn - n_mlp) / n_sdpn < 0.01
    crops, boxes = torch.randn(5, 3, 16, 16) * 10, torch.rand(5, 4)
    for net in (sdpn, mlp):
        net.eval()
        out = net(crops, boxes * 100)
        assert out.shape == (5, 4) and (out.abs() <= 1).all()
    drops = [m.p for m in nets.build("sdpn", encoder_dropout=0.0).encoder
             if isinstance(m, torch.nn.Dropout)]
    assert drops == [0.0, 0.0, 0.0]
    assert all(m.p == 0.25 for m in sdpn.modules() if isinstance(m, torch.nn.Dropout))
    # the thesis's sizes with ResNet50's 2048 features: 4,232,324 trainable parameters
    assert nets.trainable_parameters(nets.SDPN(None, feature_dim=2048)) == 4_232_324


def test_sdpn_appearance_changes_the_output_and_the_mlp_ignores_it():
    torch.manual_seed(1)
    sdpn, mlp = nets.build("sdpn", width_scale=0.125), nets.build("mlp", width_scale=0.125)
    boxes = torch.rand(2, 4)
    a, b = torch.randn(2, 3, 16, 16), torch.randn(2, 3, 16, 16)
    for net in (sdpn, mlp):
        net.eval()
    assert not torch.allclose(sdpn(a, boxes), sdpn(b, boxes))
    assert torch.equal(mlp(a, boxes), mlp(b, boxes))


def test_resnet50_loads_a_torchvision_style_state_dict(tmp_path):
    torch.manual_seed(2)
    net = nets.ResNet50()
    state = net.state_dict()
    state["fc.weight"], state["fc.bias"] = torch.zeros(1000, 2048), torch.zeros(1000)
    torch.save(state, tmp_path / "resnet50.pth")
    loaded = nets.load_resnet50(tmp_path / "resnet50.pth")
    assert nets.trainable_parameters(loaded) == 0
    assert sum(p.numel() for p in loaded.parameters()) == 23_508_032  # torchvision's, no fc
    assert torch.equal(loaded.layer3[5].conv2.weight, net.layer3[5].conv2.weight)
    assert loaded(torch.rand(1, 3, 64, 64)).shape == (1, 2048)
    del state["layer1.0.bn1.running_mean"]
    torch.save(state, tmp_path / "broken.pth")
    with pytest.raises(RuntimeError, match="running_mean"):
        nets.load_resnet50(tmp_path / "broken.pth")


# --------------------------------------------------------------------------------------------
# the filter


def _candidates() -> pd.DataFrame:
    """A level pinhole (f = 100 px, 1.3 m up, horizon at row 50 of 200x100) sees vehicles 1.5 m
    tall on a plane; some constructed occluded (bottom hidden) or truncated."""
    rows, f, cam, horizon = [], 100.0, 1.3, 50.0
    rng = np.random.default_rng(0)
    for k in range(60):
        d = rng.uniform(6, 30)
        bottom = horizon + f * cam / d
        top = horizon - f * (1.5 - cam) / d
        x0 = rng.uniform(20, 140)
        w = f * 1.8 / d
        kind = "ok" if k % 4 else ("occluded" if k % 8 else "truncated")
        if kind == "occluded":  # the lower 60 % hidden behind a nearer vehicle
            bottom = top + 0.4 * (bottom - top)
        if kind == "truncated":
            x0 = 0.0
        rows.append({"frontal_x_min": x0 / 200, "frontal_y_min": top / 100,
                     "frontal_x_max": (x0 + w) / 200, "frontal_y_max": bottom / 100,
                     "distance": d, "model_id": k % 3, "truth_bad": kind != "ok"})
    return pd.DataFrame(rows)


def test_the_filter_rejects_constructed_occlusions_and_truncations():
    c = _candidates()
    verdicts = discriminate(c, (200, 100), FilterSettings(min_area_px=1.0))
    assert (~verdicts.loc[c["frontal_x_min"] == 0, "inside"]).all()
    q = filter_quality(verdicts, c["truth_bad"]).set_index("rule")
    assert q.loc["filter (all rules)", "recall"] == 1.0
    assert q.loc["filter (all rules)", "precision"] == 1.0
    assert q.loc["filter (all rules)", "bad_share_kept"] == 0.0
    # the filter reads no truth: shuffling the truth leaves its verdicts unchanged
    shuffled = c.assign(truth_bad=np.random.default_rng(1).permutation(c["truth_bad"]))
    assert discriminate(shuffled, (200, 100), FilterSettings(min_area_px=1.0)).equals(verdicts)
    # a lax size rule and no ground rule miss the occlusions
    lax = discriminate(c, (200, 100), FilterSettings(size_ratio=0.1, ground_tol=1.0,
                                                     min_area_px=1.0))
    assert filter_quality(lax, c["truth_bad"]).iloc[-1]["recall"] < 1.0
    assert set(FRONTAL) <= set(c.columns)


# --------------------------------------------------------------------------------------------
# splits and evaluation


def test_splits_are_by_run_seeded_and_cover_each_split():
    runs = np.repeat(np.arange(10), 3)
    a, b = split_runs(runs, (0.6, 0.2, 0.2), 0), split_runs(runs, (0.6, 0.2, 0.2), 0)
    assert a == b and sorted(pd.Series(a).value_counts().tolist()) == [2, 2, 6]
    assert set(split_runs(np.arange(3), (0.6, 0.2, 0.2), 5).values()) == {"train", "val", "test"}


def test_table_and_statements_on_constructed_scores():
    rng = np.random.default_rng(0)
    n = 200
    true = np.c_[rng.uniform(0.1, 0.4, (n, 2)), rng.uniform(0.6, 0.9, (n, 2))]
    noise = {"homo": 0.2, "grid": 0.15, "mlp": 0.05, "sdpn": 0.02}
    per_pair, swapped = {}, {}
    for model, s in noise.items():
        pred = true + rng.normal(0, s, true.shape)
        per_pair[model], swapped[model] = evaluate.scores(pred, true)
    table = evaluate.table_4_2(per_pair, swapped, draws=200)
    assert list(table.index) == list(noise)
    assert (table["iou_lo"] <= table["iou"]).all() and (table["iou"] <= table["iou_hi"]).all()
    assert table.loc["sdpn", "iou_thesis"] == 0.37
    assert table["iou"].is_monotonic_increasing  # less noise, better IoU
    distance = rng.uniform(5, 30, n)
    curve = evaluate.by_distance(per_pair, distance, draws=100)
    assert len(curve) == 4 * 5 and curve["pairs"].sum() == 4 * n
    claims = evaluate.statements(per_pair, table, curve, draws=200).set_index("claim")
    assert list(claims.columns) == ["thesis", "ours", "holds", "decidable", "reason"]
    beats = claims[claims.index.str.contains("beats")]
    assert beats["holds"].all()
    assert beats["decidable"].all() and (beats["reason"] == "").all()  # 200 pairs, clear gaps
    # the distance bins hold constant noise: no trend in the gap to decide on
    widens = claims[claims.index.str.contains("widens")].iloc[0]
    assert not widens["decidable"] and "distance bins" in widens["reason"]
