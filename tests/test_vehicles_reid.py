"""vehicles.reid (Sec. 4.1): detection rules, the tracker, MOTA / IDF1, the triplet labels and
their errors, the hinge loss, mAP / CMC, the threshold rule."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from vehicles.reid import labels, match, metrics
from vehicles.reid.detect import DetectSettings, Sequence, noisy_truth, roi_filter
from vehicles.reid.track import TrackSettings, iou_matrix, keep_long, track
from vehicles.scenes.formats import FormatError
from vehicles.scenes.traffic import read_mot, write_mot


def boxes(rows):
    """MOT rows (frame, id, left, top, width, height) -> a table."""
    return pd.DataFrame(rows, columns=["frame", "id", "left", "top", "width", "height"]).assign(
        conf=1.0)


def moving(ident, start, velocity, frames, size=(20, 10)):
    return [(f, ident, start[0] + velocity[0] * (f - 1), start[1] + velocity[1] * (f - 1),
             *size) for f in frames]


# --------------------------------------------------------------------------------------------
# files


def test_mot_files_round_trip_and_bad_lines_name_file_and_line(tmp_path):
    rows = [(1, 3, 10, 20, 30, 40, 1, 1, 0.5), (2, 3, 11, 21, 30, 40, 1, 1, 1.0)]
    path = write_mot(tmp_path / "gt.txt", rows)
    table = read_mot(path)
    assert table[["frame", "id", "left", "width", "visibility"]].values.tolist() == [
        [1, 3, 10, 30, 0.5], [2, 3, 11, 30, 1.0]]
    path.write_text("1,3,10,20,30,40\n2,3,10,20,0,40\n")
    with pytest.raises(FormatError, match=r"gt.txt.*2"):
        read_mot(path)


# --------------------------------------------------------------------------------------------
# detection


def seq(tmp_path, w=100, h=60):
    import cv2

    folder = tmp_path / "L2_C3"
    folder.mkdir(parents=True, exist_ok=True)
    roi = np.zeros((h, w), np.uint8)
    roi[:, : w // 2] = 255
    cv2.imwrite(str(folder / "roi.png"), roi)
    return Sequence("L2_C3", folder, 10, w, h, 10.0)


def test_the_roi_and_edge_rules_keep_centres_inside_only(tmp_path):
    s = seq(tmp_path)
    assert (s.location, s.camera) == (2, 3)
    dets = boxes([(1, -1, 20, 20, 10, 10),   # centre (24, 24): in the ROI
                  (1, -1, 70, 20, 10, 10),   # right half: outside the ROI
                  (1, -1, 1, 20, 4, 4)])     # centre at x = 2: inside the ROI, on the edge
    kept = roi_filter(dets, s, DetectSettings(edge_px=5, min_area_px=1))
    assert kept["left"].tolist() == [20]
    # the thesis's margin scales with the width: 100 px at 1920 is 5.2 px at 100
    assert DetectSettings().edge(100) == pytest.approx(100 * 100 / 1920)


def test_noisy_truth_misses_at_its_rate_and_is_seeded(tmp_path):
    s = seq(tmp_path, w=400, h=200)
    gt = boxes([(f, i, 10 + i, 10, 20, 10) for f in range(1, 11) for i in range(1, 101)]).assign(
        visibility=1.0)
    settings = DetectSettings(miss_rate=0.3, jitter=0.0, false_rate=0.0)
    a = noisy_truth(gt, s, settings)
    assert len(a) == pytest.approx(0.7 * len(gt), rel=0.08)
    assert a.equals(noisy_truth(gt, s, settings))
    assert (a["id"] == -1).all()  # the detector never sees the identities


# --------------------------------------------------------------------------------------------
# tracking and its quality


def test_iou_of_hand_boxes():
    iou = iou_matrix(np.array([[0, 0, 10, 10]]), np.array([[5, 0, 15, 10], [20, 20, 30, 30]]))
    assert iou[0].tolist() == pytest.approx([50 / 150, 0.0])


def test_two_cars_crossing_keep_their_tracklets():
    """Two cars on crossing diagonals: the Kalman prediction carries each through the frames
    where their boxes overlap most."""
    a = moving(1, (0, 0), (6, 3), range(1, 21))
    b = moving(2, (0, 57), (6, -3), range(1, 21))
    gt = boxes(a + b)
    hyp = track(gt.assign(id=-1), TrackSettings(iou_min=0.1, max_age=1))
    assert hyp["id"].nunique() == 2
    q = metrics.mot_metrics(gt, hyp)
    assert q["id_switches"] == 0 and q["mota"] == 1.0 and q["idf1"] == 1.0


def test_a_gap_longer_than_max_age_starts_a_new_tracklet():
    frames = [f for f in range(1, 13) if f not in (4, 8, 9, 10)]
    hyp = track(boxes(moving(1, (0, 0), (2, 0), frames)).assign(id=-1),
                TrackSettings(max_age=2))
    # one missed frame (4) is bridged; three (8-10) are not
    assert hyp.groupby("id")["frame"].apply(list).tolist() == [[1, 2, 3, 5, 6, 7], [11, 12]]
    assert keep_long(hyp, 3)["id"].nunique() == 1


def test_mota_and_idf1_of_a_swap_a_miss_and_a_false_alarm():
    a = moving(1, (0, 0), (5, 0), range(1, 11))
    b = moving(2, (0, 40), (5, 0), range(1, 11))
    gt = boxes(a + b)
    # hypotheses: 7 follows car 1 for frames 1-5, then car 2; 8 the other way round
    hyp = boxes([(r[0], 7 if (r[1] == 1) == (r[0] <= 5) else 8, *r[2:]) for r in a + b])
    q = metrics.mot_metrics(gt, hyp)
    assert q["id_switches"] == 2 and q["fn"] == 0 and q["fp"] == 0
    assert q["mota"] == pytest.approx(1 - 2 / 20)
    assert q["idf1"] == pytest.approx(2 * 10 / 40)  # each truth keeps a hypothesis for 5 frames
    # drop car 2's box in frame 3 and add a far false alarm in frame 4
    hyp2 = pd.concat([boxes(a), boxes(b)[lambda t: t["frame"] != 3].assign(id=2),
                      boxes([(4, 9, 300, 300, 10, 10)])], ignore_index=True)
    q2 = metrics.mot_metrics(gt, hyp2)
    assert (q2["fn"], q2["fp"], q2["id_switches"]) == (1, 1, 0)
    assert q2["mota"] == pytest.approx(1 - 2 / 20)
    assert q2["idf1"] == pytest.approx(2 * 19 / (20 + 20))


# --------------------------------------------------------------------------------------------
# labels


def test_triplets_follow_eqs_4_1_to_4_3():
    tracklet = np.repeat([1, 2, 3, 4], 5)
    sequence = np.repeat(["a", "a", "b", "b"], 5)
    t = labels.sample_triplets(tracklet, sequence, 500, seed=3)
    assert (tracklet[t[:, 0]] == tracklet[t[:, 1]]).all() and (t[:, 0] != t[:, 1]).all()
    assert (tracklet[t[:, 0]] != tracklet[t[:, 2]]).all()
    assert (sequence[t[:, 0]] == sequence[t[:, 2]]).all()  # the thesis's per-video negatives
    assert np.array_equal(t, labels.sample_triplets(tracklet, sequence, 500, seed=3))
    anywhere = labels.sample_triplets(tracklet, sequence, 500, seed=3, negatives="any")
    assert (sequence[anywhere[:, 0]] != sequence[anywhere[:, 2]]).any()


def test_a_tracker_switch_makes_wrong_positives_in_the_measured_share():
    # tracklet 1 holds car 10 for 4 detections, then car 20 for 4 (a switch); tracklet 2: car 30
    tracklet = np.array([1] * 8 + [2] * 8)
    truth = np.array([10] * 4 + [20] * 4 + [30] * 8)
    t = labels.sample_triplets(tracklet, np.zeros(16), 20000, seed=0)
    errors = labels.label_errors(t, truth)
    # an anchor of tracklet 1 (half the anchors) draws a positive of the other car 4 times in 7
    assert errors["wrong_positive"] == pytest.approx(0.5 * 4 / 7, abs=0.015)
    assert errors["wrong_negative"] == 0.0
    hand = labels.label_errors(np.array([[0, 1, 8], [0, 5, 8], [8, 9, 0], [0, 1, 2]]), truth)
    assert hand["wrong_positive"] == 0.25 and hand["wrong_negative"] == 0.25
    assert labels.purity(tracklet, truth)["purity"].tolist() == [0.5, 1.0]


# --------------------------------------------------------------------------------------------
# the loss


def test_the_hinge_loss_of_eq_4_4_on_hand_embeddings():
    import torch

    from vehicles.reid.nets import Embedding, triplet_loss

    a = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    p = torch.tensor([[1.0, 0.0], [0.0, 3.0]])
    n = torch.tensor([[0.0, 2.0], [1.0, 0.0]])
    # d = |a-p|^2 - |a-n|^2 = 1 - 4 = -3 and 9 - 1 = 8; with gamma = 1: max(0, -2), max(0, 9)
    assert float(triplet_loss(a, p, n, 1.0, "sum")) == pytest.approx(9.0)
    assert float(triplet_loss(a, p, n, 1.0)) == pytest.approx(4.5)
    assert float(triplet_loss(a, p, n, 4.0, "sum")) == pytest.approx(1.0 + 12.0)
    net = Embedding("small", d=7, width=4).eval()
    out = net(torch.zeros(3, 3, 16, 16))
    assert out.shape == (3, 7)
    assert torch.allclose(out.norm(dim=1), torch.ones(3))


def test_a_saved_embedding_loads_from_its_state_dict(tmp_path):
    import torch

    from vehicles.reid.nets import Embedding, build

    torch.manual_seed(1)
    net = Embedding("small", d=5, width=4)
    torch.save(net.state_dict(), tmp_path / "w.pth")
    again = build("small", 5, 4, str(tmp_path / "w.pth"))
    x = torch.randn(2, 3, 16, 16)
    assert torch.allclose(net.eval()(x), again.eval()(x))


# --------------------------------------------------------------------------------------------
# retrieval and matching


def brute_force(dist, ids, cams, k):
    aps, hits = [], []
    for q in range(len(ids)):
        gallery = [g for g in range(len(ids)) if cams[g] != cams[q]]
        ranked = sorted(gallery, key=lambda g: (dist[q, g], g))
        right = [ids[g] == ids[q] for g in ranked]
        if not any(right):
            continue
        precisions = [sum(right[: i + 1]) / (i + 1) for i, r in enumerate(right) if r]
        aps.append(sum(precisions) / len(precisions))
        hits.append(any(right[:k]))
    return np.mean(aps), np.mean(hits)


def test_map_and_cmc_of_a_hand_ranking_and_against_brute_force():
    # query 0 (id 1, camera a): gallery of camera b ranked 2 (id 2), 3 (id 1), 4 (id 1)
    dist = np.array([[0, 0.1, 1, 2, 3], [0.1, 0, 9, 9, 9], [1, 9, 0, 9, 9], [2, 9, 9, 0, 9],
                     [3, 9, 9, 9, 0]], float)
    ids = np.array([1, 1, 2, 1, 1])
    cams = np.array(["a", "a", "b", "b", "b"])
    s = metrics.retrieval_scores(dist, ids, cams).set_index("query")
    # its same-camera twin (query 1) is left out: AP = (1/2 + 2/3) / 2, first hit at rank 2
    assert s.loc[0, "ap"] == pytest.approx((1 / 2 + 2 / 3) / 2)
    assert (s.loc[0, "rank1"], s.loc[0, "rank5"]) == (0.0, 1.0)
    assert 2 not in s.index  # id 2 has no match in another camera
    rng = np.random.default_rng(5)
    for _ in range(5):
        n = 30
        v = rng.normal(size=(n, 4))
        d = match.distances(v)
        ids, cams = rng.integers(1, 6, n), rng.integers(0, 3, n)
        s = metrics.retrieval_scores(d, ids, cams)
        for k in (1, 5):
            ap, hit = brute_force(d, ids, cams, k)
            assert s["ap"].mean() == pytest.approx(ap)
            assert s[f"rank{k}"].mean() == pytest.approx(hit)


def test_distances_are_euclidean():
    v = np.array([[0.0, 0.0], [3.0, 4.0]])
    assert match.distances(v)[0, 1] == pytest.approx(5.0)


def test_the_threshold_rule_groups_nearest_unassigned_below_theta():
    # locations 1, 2, 3; tracklets 0 (l1), 1 (l2), 2 (l2), 3 (l3), 4 (l1)
    locs = np.array([1, 2, 2, 3, 1])
    d = np.full((5, 5), 9.0)
    np.fill_diagonal(d, 0)
    for i, j, v in [(0, 1, 1.0), (0, 2, 2.0), (0, 3, 1.0), (1, 3, 1.0), (4, 1, 0.5),
                    (4, 2, 1.5), (4, 3, 5.0), (2, 3, 1.0)]:
        d[i, j] = d[j, i] = v
    groups = match.threshold_groups(d, locs, theta=3.0)
    members = [set(m) for m in groups["members"]]
    # 0 takes 1 and 3; 4 then finds 1 and 3 assigned: it takes 2 (1.5 < 3), and 3 is gone
    assert {0, 1, 3} in members and {4, 2} in members and len(groups) == 2
    best = groups.iloc[0]
    assert set(best["members"]) == {0, 1, 3} and best["confidence"] > 0
    assert groups["confidence"].min() == 0.0
    tight = match.threshold_groups(d, locs, theta=1.0)  # below theta: strict
    assert [set(m) for m in tight["members"]][:1] != [{0, 1, 3}]
    ids = np.array([7, 7, 8, 7, 8])
    score = match.challenge_score(groups, ids, {7, 8}, n_locations=3)
    assert score == {"groups": 1, "right_groups": 1, "group_precision": 1.0, "tdr": 0.5}


def test_colour_histograms_tell_colours_apart():
    red = np.zeros((1, 8, 8, 3), np.uint8)
    red[..., 0] = 250
    blue = np.zeros((1, 8, 8, 3), np.uint8)
    blue[..., 2] = 250
    h = match.colour_histograms(np.concatenate([red, red, blue]))
    d = match.distances(h)
    assert d[0, 1] == 0 and d[0, 2] == pytest.approx(np.sqrt(2))


@pytest.mark.parametrize("n", [1, 3])
def test_median_rows_pick_the_middle_frame(n):
    t = pd.DataFrame({"tracklet": [5] * n + [2] * 4, "frame": [*range(10, 10 + n), 4, 1, 3, 2]})
    rows = match.median_rows(t)
    assert t.loc[rows, "frame"].tolist() == [2, 10 + (n - 1) // 2]


def test_bootstrap_interval_contains_the_mean():
    s = pd.DataFrame({"ap": np.linspace(0, 1, 50)})
    mean, lo, hi = metrics.bootstrap_means(s, ["ap"], 500, 0)["ap"]
    assert lo < mean < hi and mean == pytest.approx(0.5)


def test_tracklet_means_follow_the_median_rows_order():
    v = np.array([[1.0, 0.0], [0.0, 1.0], [3.0, 0.0]])
    means = match.tracklet_means(v, np.array([9, 9, 4]))
    assert means.tolist() == [[1.0, 0.0], [pytest.approx(0.5 ** 0.5), pytest.approx(0.5 ** 0.5)]]


def test_background_subtraction_and_mot_file_detectors_read_the_challenge_layout(tmp_path):
    import cv2

    from vehicles.reid.detect import detect, sequences

    folder = tmp_path / "traffic" / "L1_C1"
    (folder / "img1").mkdir(parents=True)
    (folder / "seqinfo.ini").write_text("[Sequence]\nname=L1_C1\nimDir=img1\nframeRate=10\n"
                                        "seqLength=12\nimWidth=96\nimHeight=64\nimExt=.jpg\n")
    for f in range(1, 13):
        image = np.full((64, 96, 3), 90, np.uint8)
        image[20:32, 5 + 6 * f: 21 + 6 * f] = (20, 200, 240)  # a 16x12 car moving right
        cv2.imwrite(str(folder / "img1" / f"{f:06d}.jpg"), image)
    (seq,) = sequences(tmp_path)
    found = detect(tmp_path, seq, DetectSettings(detector="background", edge_px=0))
    assert found["frame"].value_counts().max() == 1 and len(found) >= 10
    f6 = found[found["frame"] == 6].iloc[0]
    assert abs(f6["left"] - 1 - 41) <= 2 and abs(f6["width"] - 16) <= 3
    write_mot(folder / "det" / "det.txt", [(3, -1, 10, 10, 8, 8, 0.9, -1, 1.0)])
    from_file = detect(tmp_path, seq, DetectSettings(detector="file", edge_px=0))
    assert from_file[["frame", "left", "width"]].values.tolist() == [[3, 10, 8]]


def test_the_verdict_reads_the_intervals():
    from vehicles.reid.evaluate import verdict

    table = pd.DataFrame({"map": [0.8, 0.3, 0.75], "map_lo": [0.7, 0.2, 0.6],
                          "map_hi": [0.9, 0.4, 0.85]}, index=["u", "r", "h"])
    text = verdict(table, "u", ["r", "h"])
    assert "**ahead of** the r" in text and "not told apart" in text


def test_every_traffic_camera_has_an_roi_where_the_road_projects():
    """Fig. 4.4's ROI of each camera: the ground points of the ROI rectangle that the camera
    sees land on the mask, points beyond it do not (a camera with part of the rectangle behind
    it included)."""
    from vehicles.scenes.camera import Intrinsics, project
    from vehicles.scenes.traffic import ROI_HALF_LENGTH, TrafficSettings, camera_poses, roi_mask

    s = TrafficSettings(locations=4, cameras_per_location=2, width=160, height=90,
                        focal_px=128.0)
    intr = Intrinsics.centred(s.width, s.height, s.focal_px)
    inside = np.array([[x, y, 0] for x in np.linspace(-0.95, 0.95, 9) * ROI_HALF_LENGTH
                       for y in (-6.0, 0.0, 6.0)])
    beyond = np.array([[x, y, 0] for x in (-40.0, -32.0, 32.0, 40.0) for y in (-6.0, 0.0, 6.0)]
                      + [[x, y, 0] for x in (-10.0, 0.0, 10.0) for y in (-12.0, 12.0)])
    for location in range(s.locations):
        for pose in camera_poses(s, location):
            mask = roi_mask(s, pose)
            assert mask.any()
            for points, expected in ((inside, True), (beyond, False)):
                uv, z = project(points, pose, intr)
                ok = (z > 0) & (uv[:, 0] >= 1) & (uv[:, 0] < s.width - 1) & (
                    uv[:, 1] >= 1) & (uv[:, 1] < s.height - 1)
                hit = mask[uv[ok, 1].astype(int), uv[ok, 0].astype(int)] > 0
                assert (hit == expected).all()


@pytest.mark.slow
def test_the_triplet_fit_is_seeded_and_learns_colours():
    """Two colours of crops, one tracklet each per 'video': the fit repeats exactly for a seed,
    its loss falls, and it puts same-colour crops nearer than other-colour ones."""
    from vehicles.reid.train import TrainSettings, embed, fit

    rng = np.random.default_rng(0)
    crops = rng.integers(0, 60, (40, 16, 16, 3)).astype(np.uint8)
    crops[:20, 4:12, 4:12] = (220, 30, 30)
    crops[20:, 4:12, 4:12] = (30, 30, 220)
    tracklet = np.repeat([1, 3, 2, 4], 10)  # red: 1 (video a), 3 (b); blue: 2 (a), 4 (b)
    video = np.repeat(["a", "b", "a", "b"], 10)
    s = TrainSettings(d=8, width=4, epochs=3, triplets_per_epoch=256, seed=2)
    net_a, losses = fit(crops, tracklet, video, s, progress=False)
    net_b, _ = fit(crops, tracklet, video, s, progress=False)
    e = embed(net_a, crops)
    assert np.array_equal(e, embed(net_b, crops))
    assert losses[-1] < losses[0]
    d = match.distances(e)
    red, blue = np.arange(20), np.arange(20, 40)
    assert d[np.ix_(red, red)].mean() < d[np.ix_(red, blue)].mean()


@pytest.mark.slow
def test_cached_embeddings_come_back_with_their_fit_losses(tmp_path, monkeypatch):
    """A second call is served from the cache with the same embeddings AND the same loss curve
    (a cached run draws the figure a fresh one draws); the untrained network has no curve."""
    from dreyeve import paths
    from vehicles.reid.train import TrainSettings, embeddings

    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    rng = np.random.default_rng(1)
    crops = rng.integers(0, 255, (24, 16, 16, 3)).astype(np.uint8)
    tracklet, video = np.repeat([1, 2, 3, 4], 6), np.repeat(["a", "b", "a", "b"], 6)
    s = TrainSettings(d=8, width=4, epochs=2, triplets_per_epoch=64, seed=0)
    first, first_losses = embeddings(crops, tracklet, video, s, progress=False)
    again, again_losses = embeddings(crops, tracklet, video, s, progress=False)
    assert len(first_losses) == s.epochs and again_losses == first_losses
    assert np.array_equal(first, again)
    assert embeddings(crops, tracklet, video, s, train=False, progress=False)[1] == []


def test_a_car_entering_where_another_left_is_merged_and_the_labels_say_so():
    """A constructed tracker failure: car 1 leaves after frame 5, car 2 appears at frame 7 where
    car 1's prediction stands; the tracker (max_age 2) continues car 1's tracklet with car 2.
    IDF1 counts the merge and the labelling step measures the wrong positives it causes."""
    a = moving(1, (0, 0), (5, 0), range(1, 6))
    b = moving(2, (5, 0), (5, 0), range(7, 13))  # at x = 35 in frame 7
    gt = boxes(a + b)
    hyp = track(gt.assign(id=-1), TrackSettings(max_age=2))
    assert hyp["id"].nunique() == 1  # merged
    q = metrics.mot_metrics(gt, hyp)
    assert q["mota"] == 1.0 and q["idtp"] == 6 and q["idf1"] == pytest.approx(2 * 6 / 22)
    truth = labels.truth_identity(hyp, gt)
    assert truth.tolist() == [1] * 5 + [2] * 6
    # one tracklet has no negatives: add a second, clean one
    tracks = np.r_[hyp["id"].to_numpy(), [99] * 4]
    truth = np.r_[truth, [3] * 4]
    t = labels.sample_triplets(tracks, np.zeros(len(tracks)), 4000, seed=1)
    errors = labels.label_errors(t, truth)
    # anchors: 11 of 15 rows in the merged tracklet; its positive is the other car with
    # probability 6/10 (car-1 anchors) or 5/10 (car-2 anchors)
    expected = (5 * 6 / 10 + 6 * 5 / 10) / 15
    assert errors["wrong_positive"] == pytest.approx(expected, abs=0.02)


def test_the_statements_decide_from_intervals_counts_and_the_sweep():
    from vehicles.reid.evaluate import statements

    def row(m, lo, hi, q=40):
        return {"queries": q, "map": m, "map_lo": lo, "map_hi": hi}

    table = pd.DataFrame([row(0.8, 0.75, 0.85), row(0.3, 0.2, 0.4), row(0.78, 0.7, 0.86)],
                         index=["u", "r", "h"])
    rep = pd.DataFrame([{"representation": "median frame", **row(0.8, 0.75, 0.85)},
                        {"representation": "tracklet mean", **row(0.9, 0.86, 0.94)}])
    sweep = pd.DataFrame({"theta": [0.3, 0.5, 0.7, 0.9, 1.1, 1.3, 1.5],
                          "group_precision": [1.0, 0.9, 0.6, 0.5, 0.4, 0.3, 0.2]})
    claims = statements(table, {"wrong_any": 0.05, "triplets": 5000},
                        pd.DataFrame({"id_switches": [2, 3]}), rep, "u", "r", "h", sweep)
    assert claims["holds"].tolist() == [True, True, True, False, True]
    assert claims["decidable"].tolist() == [True, False, True, True, True]
    assert "overlap" in claims.loc[1, "reason"]
