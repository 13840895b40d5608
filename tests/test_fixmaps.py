"""Registration, homography composition, lower bound and Eq. 3.1 maps on constructed inputs."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
import pytest

from dreyeve import data
from dreyeve.fixmaps import drifts, homography, pipeline, registration, render


def textured(size=(270, 480), seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.uniform(0, 255, size).astype(np.float32), (0, 0), 2)
    grey = np.clip((noise - noise.mean()) * 6 + 128, 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)


def test_homography_recovered_from_a_warped_texture():
    image = textured()
    H = np.array([[0.92, 0.04, 18.0], [-0.03, 0.95, 9.0], [8e-5, -4e-5, 1.0]])
    warped = cv2.warpPerspective(image, H, (480, 270))
    est = homography.register(homography.detect(image), homography.detect(warped))
    assert est.ok and est.inliers >= 100
    probe = np.array([[120.0, 80.0], [300.0, 200.0], [240.0, 135.0]])
    error = np.abs(homography.apply(est.H, probe) - homography.apply(H, probe)).max()
    assert error < 0.5


def test_gate_rejects_a_featureless_pair():
    flat = np.full((270, 480, 3), 128, np.uint8)
    est = homography.register(homography.detect(flat), homography.detect(textured()))
    assert not est.ok and est.H is None


def test_sift_runs_at_most_at_max_height_and_reports_input_pixels():
    image = textured((540, 960))
    half = homography.detect(image, homography.RegistrationParams(max_height=270))
    assert half.points[:, 0].max() > 480  # back in the input's coordinates
    assert len(half.points) > 50


def random_near_identity(rng, n):
    H = np.tile(np.eye(3), (n, 1, 1))
    H[:, :2, :2] += rng.normal(0, 0.01, (n, 2, 2))
    H[:, :2, 2] += rng.normal(0, 2, (n, 2))
    H[:, 2, :2] += rng.normal(0, 1e-5, (n, 2))
    return H


def test_window_homographies_compose_consecutive_links():
    rng = np.random.default_rng(0)
    n, hw = 30, 4
    H_next = random_near_identity(rng, n - 1)
    W = pipeline.window_homographies(H_next, hw)
    t = 10
    forward = np.eye(3)  # frame t+3 -> frame t
    for k in range(t, t + 3):
        forward = forward @ np.linalg.inv(H_next[k])
    np.testing.assert_allclose(W[hw + 3, t], forward, atol=1e-9)
    backward = H_next[t - 1] @ H_next[t - 2]  # frame t-2 -> t
    np.testing.assert_allclose(W[hw - 2, t], backward, atol=1e-9)
    np.testing.assert_allclose(W[hw, t], np.eye(3))
    assert np.isnan(W[hw + 1, n - 1]).all() and np.isnan(W[hw - 1, 0]).all()  # outside the run
    H_next[20] = np.nan  # a failed link cuts windows that span it
    W = pipeline.window_homographies(H_next, hw)
    assert np.isnan(W[hw + 1, 20]).all() and np.isnan(W[hw - 2, 22]).all()
    assert np.isfinite(W[hw - 1, 20]).all()


def test_lower_bound_rule():
    rng = np.random.default_rng(0)
    y = rng.normal(500, 20, 5000)
    bound = pipeline.lower_bound(np.concatenate([y, [780, 790]]), 800)
    assert 500 + 5 * 20 < bound < 500 + 7 * 20  # 6 robust sigmas below the median
    assert pipeline.lower_bound(rng.normal(300, 5, 100), 1080) == pytest.approx(0.70 * 1080)
    assert pipeline.lower_bound(np.array([np.nan]), 1080) == 1080


def test_etg_index_per_garmin_frame():
    table = pd.DataFrame({"frame_gar": [0, 0, 0, 2, 2, 5], "frame_etg": [0, 1, 1, 2, 3, 6]})
    index = data.etg_index_per_garmin(table, 6, 8)
    # medians 1 (frame 0), int(2.5) = 2 (frame 2), 6 (frame 5); gaps interpolated and rounded
    assert index.tolist() == [1, 2, 2, 3, 5, 6]


@pytest.mark.parametrize("size", [(270, 480), (112, 112)])
def test_scatter_max_maps_equal_the_straightforward_definition(size):
    rng = np.random.default_rng(3)
    sigma = render.sigma_at(size)
    points = [rng.uniform([0, 0], [size[1], size[0]], size=(rng.integers(1, 40), 2))
              for _ in range(6)]
    points.append(np.zeros((0, 2)))
    points.append(np.array([[-20.0, 5.0], [size[1] + 15.0, size[0] + 9.0]]))  # off the image
    fast = render.render_maps(points, size, sigma=sigma, max_patch_elements=200_000)
    slow = render.render_maps_reference(points, size, sigma=sigma)
    np.testing.assert_allclose(fast, slow, atol=1e-6)
    assert fast.dtype == np.float32 and fast.shape == (8, *size)
    assert not fast[6].any()
    nonzero = fast[fast > 0]
    assert nonzero.min() >= data.MAP_CUTOFF and fast[:6].max(axis=(1, 2)) == pytest.approx(1.0)


def test_sigma_follows_the_working_resolution():
    assert data.SIGMA_FULL_RES_PX == pytest.approx(31.62, abs=0.01)  # sqrt(40) at 1/5 scale
    assert render.sigma_at((270, 480)) == pytest.approx((31.62 / 4, 31.62 / 4), abs=0.01)
    sy, sx = render.sigma_at((448, 448))
    assert sy == pytest.approx(31.62 * 448 / 1080, abs=0.01) and sx < sy


def test_drift_detection_on_constructed_cc():
    cc = np.full(40, 0.8)
    cc[5:12] = 0.1  # a drift
    cc[13:15] = 0.2  # bridged by the 1-frame gap at 12
    cc[30] = 0.1  # a single-frame dip: dropped
    cc[20] = np.nan  # no map: not a drift
    mask = drifts.detect(cc, min_length=3, merge_gap=2)
    assert drifts.segments(mask) == [(5, 14)]
    annotated = np.zeros(40, bool)
    annotated[8:20] = True
    scores = drifts.agreement(mask, annotated)
    assert scores["precision"] == pytest.approx(7 / 10) and scores["recall"] == pytest.approx(7 / 12)
    assert scores["detected_share"] == pytest.approx(10 / 40)
    table = pd.DataFrame({"run": [1, 1], "start": [2, 30], "end": [4, 45], "type": ["k", "u"]})
    assert data.subsequence_mask(table, 40, drifts.DRIFT_TYPES).sum() == 3  # `u` is not a drift type; clipped


def test_cc_to_mean():
    maps = np.zeros((4, 10, 10), np.float32)
    maps[0, 2, 2] = maps[1, 2, 2] = maps[2, 7, 7] = 1
    cc = drifts.cc_to_mean(maps)
    assert np.isnan(cc[3]) and cc[0] == pytest.approx(cc[1]) and cc[2] < cc[0]


def test_equalisation_rescues_a_dark_pair():
    image = textured(seed=5)
    H = np.array([[0.95, 0.02, 10.0], [-0.02, 0.97, 6.0], [0.0, 0.0, 1.0]])
    dark = (image.astype(np.float32) * 0.1 + 2).astype(np.uint8)  # a night frame
    warped = cv2.warpPerspective(dark, H, (480, 270))
    plain = homography.RegistrationParams()
    equalised = homography.RegistrationParams(equalise=True)
    n_plain = len(homography.detect(dark, plain).points)
    n_eq = len(homography.detect(dark, equalised).points)
    assert n_plain < 20 < 500 < n_eq
    est = homography.register(homography.detect(dark, equalised),
                                homography.detect(warped, equalised), equalised)
    assert est.ok


def test_window_modes_use_the_right_estimates():
    rng = np.random.default_rng(7)
    n, hw = 30, 12
    absolute = random_near_identity(rng, n)  # frame t -> a common reference
    def true_h(s, t):  # frame s -> frame t
        return np.linalg.inv(absolute[t]) @ absolute[s]
    H_next = np.array([true_h(t, t + 1) for t in range(n - 1)])
    H_back = np.full((n, hw, 3, 3), np.nan)
    for t in range(n):
        for i in range(1, hw + 1):
            if t - i >= 0:
                H_back[t, i - 1] = true_h(t - i, t)
    H_back[:, 2] = np.eye(3) * 5  # a wrong offset-3 estimate: only "direct" may use it
    reg = registration.RunRegistration(
        run=1, etg_index=np.zeros(n, int), H_etg2roof=np.tile(np.eye(3), (n, 1, 1)),
        etg_matches=np.zeros(n), etg_inliers=np.zeros(n), H_next=H_next,
        next_inliers=np.zeros(n - 1), roof_size=(270, 480), etg_size=(180, 240), H_back=H_back)
    t = 15
    binary = pipeline.run_window_homographies(reg, hw, "binary")
    direct = pipeline.run_window_homographies(reg, hw, "direct")
    for i in (-12, -7, -3, 3, 5, 12):
        expected = true_h(t + i, t)
        np.testing.assert_allclose(binary[hw + i, t] / binary[hw + i, t, 2, 2],
                                   expected / expected[2, 2], atol=1e-8)
    assert not np.allclose(direct[hw - 3, t], true_h(t - 3, t))
    assert pipeline.direct_offsets("binary", 12) == (1, 2, 4, 8)
    with pytest.raises(ValueError, match="roof_homographies"):
        pipeline.direct_offsets("sideways", 12)
