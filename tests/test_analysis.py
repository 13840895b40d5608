"""The Sec. 3.1.3 analyses (dreyeve.stats) on constructed inputs with known answers."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pandas as pd
import pytest

from dreyeve.analysis import attention, segmentation, trajectory, vanishing_point


def test_moments_of_an_anisotropic_gaussian_recover_mean_and_covariance():
    mu = (130.0, 70.0)
    cov = np.array([[400.0, 90.0], [90.0, 150.0]])  # px^2, order (x, y)
    img = attention.gaussian_image((200, 300), mu, cov)
    got_mu, got_cov = attention.map_moments(img)
    np.testing.assert_allclose(got_mu, mu, atol=1e-3)
    np.testing.assert_allclose(got_cov, cov, rtol=1e-3)
    assert attention.det_sigma(img) == pytest.approx(np.linalg.det(cov), rel=0.02)
    # scale does not matter, and uint8 maps work too
    assert attention.det_sigma(np.rint(img * 255).astype(np.uint8)) == pytest.approx(
        np.linalg.det(cov), rel=0.02)


def test_moments_of_two_points_and_of_an_empty_map():
    m = np.zeros((10, 20))
    m[2, 4] = m[6, 12] = 1.0  # (x, y) = (4, 2) and (12, 6)
    mu, cov = attention.map_moments(m)
    np.testing.assert_allclose(mu, [8, 4])
    np.testing.assert_allclose(cov, [[16, 8], [8, 4]])
    assert attention.det_sigma(m) == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(attention.det_sigma(np.zeros((5, 5))))


def test_peak_xy():
    img = attention.gaussian_image((50, 80), (61.0, 12.0), np.diag([9.0, 4.0]))
    assert attention.peak_xy(img) == (61.0, 12.0)


def test_speed_bins_are_left_closed_and_mark_outside_values():
    speed = np.array([0.0, 9.99, 10.0, 29.9, 30.0, 55.0, 70.0, 140.0, np.nan, -1.0])
    np.testing.assert_array_equal(attention.speed_bins(speed), [0, 0, 1, 1, 2, 3, 4, 4, -1, -1])
    assert attention.speed_bin_names() == ["0-10", "10-30", "30-50", "50-70", "70+"]
    np.testing.assert_array_equal(attention.speed_bins([5, 15, 25], (0, 10, 20)), [0, 1, -1])


def test_trajectory_shares_on_constructed_speed_and_course():
    fps = 25.0
    n = 200
    speed = np.full(n, 50.0)
    speed[:20] = 2.0  # 20 still frames
    course = np.full(n, 350.0)
    # frames 120..159 turn at 20 deg/s (well above 5 deg/s), the course wrapping through 360
    course[120:160] = 350.0 + 20.0 / fps * np.arange(40)
    course[160:] = course[159]
    course = np.mod(course, 360.0)
    labels = trajectory.trajectory_labels(speed, course, fps)
    assert (labels[:20] == "still").all()
    assert (labels[125:155] == "curving").all()
    assert (labels[30:100] == "straight").all() and (labels[180:] == "straight").all()
    groups = np.array(["A"] * 100 + ["B"] * 100)
    table = trajectory.trajectory_shares(labels, groups)
    assert table.loc["A", "still"] == pytest.approx(20.0)
    assert table.loc["A", "curving"] == pytest.approx(0.0)
    assert table.loc["A", "straight"] == pytest.approx(80.0)
    n_curve = int(np.sum(labels[100:] == "curving"))
    assert table.loc["B", "curving"] == pytest.approx(n_curve)  # 100 frames: count = percent
    assert 40 <= n_curve <= 60
    np.testing.assert_allclose(table[["still", "straight", "curving"]].sum(axis=1), 100)
    assert list(table["frames"]) == [100, 100]


def test_trajectory_table_puts_thesis_values_in_their_own_columns():
    trajectories = pd.DataFrame({"landscape": ["Highway"] * 4 + ["Downtown"] * 2,
                                 "trajectory": ["straight"] * 3 + ["curving", "still", "still"]})
    table = trajectory.trajectory_table(trajectories)
    assert list(table.index) == ["Downtown", "Highway"]
    assert table.loc["Highway", "straight"] == 75.0 and table.loc["Downtown", "still"] == 100.0
    assert table.loc["Highway", "thesis_straight"] == 98
    assert table.loc["Downtown", "thesis_still"] == 25


def test_class_histograms_count_exactly():
    labels = np.array([[0, 0, 1, 1],
                       [0, 13, 13, 255],
                       [2, 2, 11, 11]])
    fmap = np.array([[0.0, 0.1, 0.2, 0.3],
                     [0.4, 2.0, 1.6, 2.0],  # max 2 -> normalised 0.2 .. 1.0
                     [0.0, 0.0, 0.0, 1.0]])
    counts = attention.class_histograms(labels, fmap, thresholds=(0.0, 0.1, 0.5, 1.0))
    assert counts.shape == (4, 19)
    expected = np.zeros((4, 19), dtype=np.int64)
    expected[0, [0, 1, 2, 11, 13]] = [3, 2, 2, 2, 2]  # every pixel except the 255
    expected[1, [0, 1, 11, 13]] = [1, 2, 1, 2]  # normalised >= 0.1
    expected[2, [11, 13]] = [1, 2]  # >= 0.5: 1.0, 0.8, 0.5 (class 11)
    expected[3, [13]] = [1]  # == 1.0 (the 1.00 level keeps the maximum)
    np.testing.assert_array_equal(counts, expected)
    assert not attention.class_histograms(labels, np.zeros_like(fmap)).any()
    with pytest.raises(ValueError):
        attention.class_histograms(labels, fmap[:, :2])


def test_class_shares_rows_sum_to_one():
    shares = attention.class_shares(np.array([[1, 3], [0, 0]]))
    np.testing.assert_allclose(shares[0], [0.25, 0.75])
    assert np.isnan(shares[1]).all()


def test_classify_trends_on_constructed_curves():
    t = np.array(attention.THRESHOLDS)
    rising = 0.2 + 0.5 * t
    falling = 0.6 - 0.5 * t
    flat = np.array([0.1, 0.12, 0.09, 0.11, 0.1, 0.12, 0.09, 0.11, 0.1])
    absent = np.zeros(9)
    shares = np.stack([rising, falling, flat, absent], axis=1)
    table = attention.classify_trends(shares, t, names=["a", "b", "c", "d"])
    assert list(table["trend"]) == ["rising", "falling", "flat", "absent"]
    assert table.loc["a", "kendall_tau"] == pytest.approx(1.0)
    assert table.loc["b", "slope"] == pytest.approx(-0.5)


def test_probability_map_loader_reads_the_argmax(tmp_path):
    prob = np.zeros((1, 19, 4, 6), dtype=np.float16)
    prob[0, 0] = 0.5
    prob[0, 13, 1:3, 2:5] = 0.9
    prob[0, 10, 0, :] = 0.7
    path = segmentation.probability_map_path(tmp_path, 7, 42)
    assert path == tmp_path / "07" / "000042.npz"
    path.parent.mkdir(parents=True)
    np.savez_compressed(path, prob)
    labels = segmentation.load_probability_map(path)
    assert labels.dtype == np.uint8 and labels.shape == (4, 6)
    expected = np.zeros((4, 6), dtype=np.uint8)
    expected[0, :] = 10
    expected[1:3, 2:5] = 13
    np.testing.assert_array_equal(labels, expected)
    source = segmentation.SegmentationSource("files", tmp_path, str(tmp_path))
    assert source.labels(7, 42, (8, 12)).shape == (8, 12)
    with pytest.raises(FileNotFoundError):
        segmentation.load_probability_map(tmp_path / "missing.npz")
    np.savez_compressed(tmp_path / "bad.npz", np.zeros((3, 4, 6)))
    with pytest.raises(ValueError):
        segmentation.load_probability_map(tmp_path / "bad.npz")


def test_segmentation_for_skips_without_a_source(tmp_path):
    assert segmentation.segmentation_for("none", tmp_path)[0] is None
    assert segmentation.segmentation_for("files", tmp_path, "")[0] is None  # no ROOT/segmentation
    assert segmentation.segmentation_for("oracle", tmp_path)[0] is None  # no _truth here
    assert segmentation.segmentation_for("degraded", tmp_path)[0] is None
    with pytest.raises(FileNotFoundError, match="missing"):  # a named folder must exist
        segmentation.segmentation_for("files", tmp_path, str(tmp_path / "missing"))
    (tmp_path / "segmentation").mkdir()  # the default folder, as notebook 05 reads it
    source, reason = segmentation.segmentation_for("files", tmp_path, "")
    assert reason == "" and source.probability_source.directory == tmp_path / "segmentation"


@pytest.mark.parametrize(("old", "new"), [("synthetic", "oracle"), ("probability_maps", "files")])
def test_old_source_names_are_refused_with_the_new_one(tmp_path, old, new):
    with pytest.raises(ValueError, match=f"now called '{new}'"):
        segmentation.segmentation_for(old, tmp_path)
    with pytest.raises(ValueError, match=f"now called '{new}'"):
        segmentation.SegmentationSource(old, tmp_path)


def test_synthetic_labels_are_the_truth_resized_by_nearest(tmp_path):
    rng = np.random.default_rng(0)
    blocks = rng.integers(0, 19, size=(3, 3, 4), dtype=np.uint8)
    labels = np.kron(blocks, np.ones((9, 12), np.uint8))  # (3, 27, 48), blocks of 9x12 px
    folder = tmp_path / "_truth" / "05"
    folder.mkdir(parents=True)
    np.savez_compressed(folder / "labels.npz", labels=labels)
    source, reason = segmentation.segmentation_for("oracle", tmp_path)
    assert source is not None and reason == ""
    for frame in range(3):
        got = source.labels(5, frame, (13, 20))
        assert got.dtype == np.uint8
        np.testing.assert_array_equal(
            got, cv2.resize(labels[frame], (20, 13), interpolation=cv2.INTER_NEAREST))
        np.testing.assert_array_equal(source.labels(5, frame, (27, 48)), labels[frame])
    degraded, _ = segmentation.segmentation_for("degraded", tmp_path)
    out = degraded.labels(5, 1, (27, 48))
    assert out.shape == (27, 48) and 0.3 < (out == labels[1]).mean() < 1.0
    with pytest.raises(ValueError, match="unknown segmentation source"):
        segmentation.SegmentationSource("dilation", tmp_path)


def test_vanishing_point_of_converging_road_lines():
    h, w = 180, 320
    vp = (170, 70)
    img = np.full((h, w, 3), 90, np.uint8)
    for x0 in (-40, 40, 300, 380):  # four road lines meeting at vp, drawn below it
        cv2.line(img, (x0, h - 1), vp, (255, 255, 255), 3)
    img[: vp[1] + 10] = 90  # nothing above the horizon
    x, y = vanishing_point.estimate_vanishing_point(img)
    assert math.hypot(x - vp[0], y - vp[1]) < 3.0
    blank = np.zeros((h, w), np.uint8)
    assert vanishing_point.estimate_vanishing_point(blank) == ((w - 1) / 2, (h - 1) / 2)


def test_strip_frames_fit_the_run():
    assert attention.strip_frames(7500, 5, 30) == [0, 30, 60, 90, 120]
    assert attention.strip_frames(80, 5, 30) == [0, 19, 38, 57, 76]


def _speed_table(dets):
    return pd.DataFrame({"det_sigma": dets}, index=attention.speed_bin_names())


def test_check_statements_on_constructed_results():
    trends = pd.DataFrame({"trend": ["rising", "rising", "falling"],
                           "kendall_tau": [0.9, 0.7, -0.8]}, index=["road", "car", "person"])
    trajectory = pd.DataFrame({"straight": [70.0, 90.0, 99.0],
                               "thesis_straight": [69, 92, 98]},
                              index=["Downtown", "Countryside", "Highway"])
    out = attention.check_statements(_speed_table([5e4, 3e4, 2e4, 1e4, 5e3]), trends, trajectory,
                                 0.03)
    assert list(out.columns) == ["claim", "thesis", "ours", "holds", "decidable", "reason"]
    decidable = dict(zip(out["claim"], out["decidable"], strict=True))
    # five strictly falling ranges: Kendall p = 0.017 < 0.05; the trends carry no p-value and
    # the trajectory no run counts, so those rows are not decided, and each says why
    assert decidable["spread of the mean map shrinks as speed grows (Fig. 3.7)"]
    assert not decidable["car is a true focus of attention (Fig. 3.9)"]
    assert not decidable["Highway: the car goes straight most of the time (Table 3.5)"]
    assert (out["reason"] == "").eq(out["decidable"]).all()
    holds = dict(zip(out["claim"], out["holds"], strict=True))
    assert holds["spread of the mean map shrinks as speed grows (Fig. 3.7)"]
    assert holds["gaze is attracted to the vanishing point (Fig. 3.6)"]
    assert holds["road is a true focus of attention (Fig. 3.9)"]
    assert not holds["person is a true focus of attention (Fig. 3.9)"]
    assert holds["Highway: the car goes straight most of the time (Table 3.5)"]
    assert holds["highway runs go straight the most (up to 98%, Table 3.5)"]
    assert out["holds"].dtype == bool and len(out) == 1 + 1 + 3 + 3 + 1

    growing = attention.check_statements(_speed_table([1e3, np.nan, 2e3, 3e3, 4e3]), trends,
                                     trajectory.assign(straight=[70.0, 99.5, 80.0]), 0.3)
    holds = dict(zip(growing["claim"], growing["holds"], strict=True))
    ours = dict(zip(growing["claim"], growing["ours"], strict=True))
    # not held because det(Sigma) grows over the four finite ranges (tau +1), not because the
    # NaN range made every comparison false
    assert not holds["spread of the mean map shrinks as speed grows (Fig. 3.7)"]
    spread = ours["spread of the mean map shrinks as speed grows (Fig. 3.7)"]
    assert spread.endswith("(tau 1.00)") and spread.count(":") == 4, spread
    assert not holds["gaze is attracted to the vanishing point (Fig. 3.6)"]
    assert not holds["Highway: the car goes straight most of the time (Table 3.5)"]
    assert not holds["highway runs go straight the most (up to 98%, Table 3.5)"]
