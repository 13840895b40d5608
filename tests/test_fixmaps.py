"""Registration, homography composition, lower bound and Eq. 3.1 maps on constructed inputs."""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest

from dreyeve import data, synth
from dreyeve.data import truth
from dreyeve.evaluation import metrics
from dreyeve.fixmaps import drifts, homography, pipeline, registration, render, truth_checks

from conftest import private_data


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


#: The profiles' registration settings (params/base.yaml, which ci keeps): CLAHE, 500 SIFT
#: features, SIFT on at most 190 rows (the 270-row roof video is shrunk by 190 / 270).
PROFILE_REGISTRATION = homography.RegistrationParams(equalise=True, sift_features=500,
                                                     max_height=190)


def blobs(size=(270, 480), spacing=40, sigma=3.0, seed=0) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian blobs on a dark ground, one per ``spacing`` px cell at a random sub-pixel
    centre: the image (RGB uint8) and the (N, 2) centres (x, y) in the pixel-centre convention
    (pixel i's value is the blob at coordinate i)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size[0], 0:size[1]].astype(np.float64)
    centres = np.array([(x + rng.uniform(-4, 4), y + rng.uniform(-4, 4))
                        for y in range(spacing // 2 + 10, size[0] - 20, spacing)
                        for x in range(spacing // 2 + 10, size[1] - 20, spacing)])
    image = sum(np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * sigma**2)) for cx, cy in centres)
    grey = np.clip(40 + 200 * image, 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB), centres


def offsets_to_nearest(points: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(M, 2) offset of the nearest point from each centre that has one within 1.5 px."""
    out = []
    for c in centres:
        d = points - c
        j = np.argmin(np.hypot(d[:, 0], d[:, 1]))
        if np.hypot(*d[j]) < 1.5:
            out.append(d[j])
    return np.array(out)


@pytest.mark.parametrize("scale, params", [
    (1, homography.RegistrationParams()),  # 270 rows: nothing shrunk
    (1, PROFILE_REGISTRATION),  # 270 rows shrunk to 190: the profiles' roof video
    (2, PROFILE_REGISTRATION),  # 540 rows shrunk to 190: any back-mapping bias 4.4 times larger
], ids=["270-rows-as-is", "270-to-190-rows", "540-to-190-rows"])
def test_keypoints_sit_on_known_blob_centres(scale, params):
    """Gaussian blobs at known sub-pixel centres: SIFT's keypoint on each is at the centre, in
    the input image's pixels, whatever the detection height. Pins the back-mapping from the
    shrunk frame (``points / scale`` instead of the pixel-centre rule puts every point
    0.5 / scale - 0.5 px up and left: 0.21 px at 190 of 270 rows, 0.92 px at 190 of 540) and
    SIFT's own offset (OpenCV reports points 0.25 px right of and below the centre)."""
    image, centres = blobs((270 * scale, 480 * scale), spacing=40 * scale, sigma=3.0 * scale)
    found = offsets_to_nearest(homography.detect(image, params).points, centres)
    assert len(found) >= 0.9 * len(centres)  # 55 blobs
    median = np.median(found, axis=0)
    assert np.abs(median).max() < 0.07, f"keypoints off the blob centres by {median} px"


def test_sift_reports_points_a_quarter_pixel_off_the_centre():
    """OpenCV's SIFT itself, on the blobs at known centres, reports them 0.25 px right of and
    below the centre (:data:`homography.SIFT_POSITION_OFFSET`, which detect removes): an OpenCV
    that changes its convention fails here rather than shifting every registered point."""
    image, centres = blobs(seed=1)
    keypoints = cv2.SIFT_create().detect(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), None)
    found = offsets_to_nearest(cv2.KeyPoint_convert(keypoints).reshape(-1, 2), centres)
    median = np.median(found, axis=0)
    np.testing.assert_allclose(median, homography.SIFT_POSITION_OFFSET, atol=0.05)


def test_shrunk_and_full_resolution_keypoints_coincide():
    """Over hundreds of textured keypoints, the points SIFT finds on the frame shrunk to the
    profiles' 190 rows and those it finds on the frame itself match at the same input pixels:
    the median displacement of the matches, and the translation of the homography between the
    two sets (the identity, as both are the same image), stay under 0.05 px (measured 0.002 and
    0.016 px, 389 matches). Mapping back as ``points / scale`` displaces them by 0.21 px."""
    image = textured(seed=4)
    small = homography.detect(image, PROFILE_REGISTRATION)
    full = homography.detect(image, homography.RegistrationParams(equalise=True))
    src, dst = homography.match(small, full, homography.RegistrationParams().ratio)
    moved = src - dst
    close = np.hypot(moved[:, 0], moved[:, 1]) < 1.5
    assert close.sum() > 200
    assert np.abs(np.median(moved[close], axis=0)).max() < 0.05
    est = homography.register(small, full)
    centre = np.array([[240.0, 135.0]])
    assert est.ok and np.abs(homography.apply(est.H, centre) - centre).max() < 0.05


@pytest.mark.slow
def test_matching_by_product_equals_the_brute_force_matcher():
    """match_many keeps exactly OpenCV's knnMatch(k=2) + ratio-test matches, in the same order,
    for each query set of one call; a single-query call is the same; descriptors that are not
    integer-valued go to the brute-force matcher itself."""
    base = textured(seed=11)
    frames = [cv2.warpPerspective(base, np.array([[1.0, 0.01 * k, 3.0 * k],
                                                  [-0.01 * k, 1.0, 2.0 * k], [0, 0, 1.0]]),
                                  (480, 270)) for k in range(4)]
    feats = [homography.detect(f) for f in frames]
    assert all(homography._integer_descriptors(f.descriptors) for f in feats)
    ratio = homography.RegistrationParams().ratio
    together = homography.match_many(feats[1:], feats[0], ratio)
    for query, (src, dst) in zip(feats[1:], together, strict=True):
        ref_src, ref_dst = homography._match_bf(query, feats[0], ratio)
        assert len(ref_src) > 50
        np.testing.assert_array_equal(src, ref_src)
        np.testing.assert_array_equal(dst, ref_dst)
        single = homography.match(query, feats[0], ratio)
        np.testing.assert_array_equal(single[0], src)
        np.testing.assert_array_equal(single[1], dst)
    # the estimates of register_many are register's, pair by pair
    many = homography.register_many(feats[1:], feats[0])
    for query, est in zip(feats[1:], many, strict=True):
        one = homography.register(query, feats[0])
        assert est.inliers == one.inliers and est.matches == one.matches
        np.testing.assert_array_equal(est.H, one.H)
    # non-integer descriptors: the brute-force matcher's own result
    halved = [homography.Features(f.points, f.descriptors * np.float32(0.5)) for f in feats[:2]]
    assert not homography._integer_descriptors(halved[0].descriptors)
    src, dst = homography.match(halved[1], halved[0], ratio)
    ref_src, ref_dst = homography._match_bf(halved[1], halved[0], ratio)
    np.testing.assert_array_equal(src, ref_src)
    # empty and one-keypoint feature sets give no match, next to a usable query
    empty = homography.Features(np.zeros((0, 2), np.float32), None)
    one_point = homography.Features(feats[1].points[:1], feats[1].descriptors[:1])
    out = homography.match_many([empty, one_point, feats[1]], feats[0], ratio)
    assert len(out[0][0]) == 0 and len(out[1][0]) == 0
    np.testing.assert_array_equal(out[2][0], together[0][0])


@pytest.mark.slow
def test_register_frames_is_register_run_on_the_frames(world_ds):
    """register_run is register_frames on the run's (roof, glasses) pairs; ``frames`` limits it
    to the first frames, whose homographies are those of the whole run's registration."""
    run = world_ds.run(2)
    rp = homography.RegistrationParams()
    offsets = pipeline.direct_offsets("binary", 12)
    head = registration.register_run(run, rp, offsets, frames=12)
    assert head.n_frames == 12 and head.H_back.shape == (12, 8, 3, 3)
    index = run.etg_indices()
    pairs = [(roof, run.etg_frame(int(index[t]))) for t, roof in run.garmin_frames(0, 12)]
    arrays = registration.register_frames(pairs, 12, rp, offsets)
    for name, value in arrays.items():
        np.testing.assert_array_equal(getattr(head, name), value, err_msg=name)
    full = pipeline.registration_for(run)
    np.testing.assert_array_equal(full.H_etg2roof[:12], head.H_etg2roof)
    np.testing.assert_array_equal(full.H_back[:12], head.H_back)
    np.testing.assert_array_equal(full.H_next[:11], head.H_next)
    with pytest.raises(ValueError, match="more than"):
        registration.register_frames(pairs, 5, rp, offsets)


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


def test_window_homographies_of_a_run_shorter_than_the_window():
    rng = np.random.default_rng(1)
    n, hw = 6, 12
    H_next = random_near_identity(rng, n - 1)
    W = pipeline.window_homographies(H_next, hw)
    assert W.shape == (2 * hw + 1, n, 3, 3)
    np.testing.assert_allclose(W[hw + 1, 0], np.linalg.inv(H_next[0]), atol=1e-12)
    np.testing.assert_allclose(W[hw - 2, 5], H_next[4] @ H_next[3], atol=1e-12)
    assert np.isnan(W[hw + n:]).all() and np.isnan(W[: hw - n + 1]).all()
    reg = registration.RunRegistration(
        run=1, etg_index=np.zeros(n, int), H_etg2roof=np.tile(np.eye(3), (n, 1, 1)),
        etg_matches=np.zeros(n), etg_inliers=np.zeros(n), H_next=H_next,
        next_inliers=np.zeros(n - 1), roof_size=(270, 480), etg_size=(180, 240),
        H_back=np.full((n, 8, 3, 3), np.nan))
    binary = pipeline.run_window_homographies(reg, hw, "binary")
    np.testing.assert_allclose(binary[hw - 2, 5], H_next[4] @ H_next[3], atol=1e-12)
    assert np.isnan(binary[hw + n:]).all()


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
    assert np.isfinite(fast).all()  # assert_allclose would take NaN for NaN
    np.testing.assert_allclose(fast, slow, atol=1e-6)
    assert fast.dtype == np.float32 and fast.shape == (8, *size)
    assert not fast[6].any()
    nonzero = fast[fast > 0]
    assert nonzero.min() >= data.MAP_CUTOFF and fast[:6].max(axis=(1, 2)) == pytest.approx(1.0)


def test_a_map_whose_gaussians_vanish_in_float32_stays_empty():
    """Points so far outside the image that their Gaussian peaks inside it below float32's
    smallest value (a wild homography does that): an empty map, as the definition gives, and
    no overflow in the wider second pass."""
    size = (270, 480)
    sigma = render.sigma_at(size)
    far = sigma[1] * np.sqrt(2 * 320 * np.log(10))  # exp(-far^2 / 2 sigma^2) = 1e-320 (float64)
    points = [np.array([[-far, 100.0]]), np.array([[-far, 100.0], [240.0, 135.0]])]
    maps = render.render_maps(points, size, sigma=sigma)
    reference = render.render_maps_reference(points, size, sigma=sigma)
    np.testing.assert_allclose(maps, reference, atol=1e-6)
    assert not maps[0].any() and not reference[0].any() and maps[1].max() == 1.0


def test_maps_do_not_depend_on_threads_groups_or_normalisation_path(monkeypatch):
    """One thread or several, small or large groups: the same maps bit for bit; unnormalised
    maps are the max of the float32 products of the 1-D Gaussians, evaluated directly."""
    rng = np.random.default_rng(4)
    size = (270, 480)
    sigma = render.sigma_at(size)
    points = [rng.normal([240, 130], [60, 30], size=(rng.integers(0, 70), 2)) for _ in range(9)]
    points.append(np.array([[-25.0, 40.0]]))  # off the image only: rendered again, wider
    many = render.render_maps(points, size, sigma=sigma)
    monkeypatch.setattr(render, "MAX_THREADS", 1)
    one = render.render_maps(points, size, sigma=sigma)
    small_groups = render.render_maps(points, size, sigma=sigma, max_patch_elements=5_000)
    np.testing.assert_array_equal(one, many)
    np.testing.assert_array_equal(small_groups, many)
    assert many[-1].max() == pytest.approx(1.0) and (many[-1] > 0).sum() > 10
    raw = render.render_maps(points[:3], size, sigma=sigma, normalise=False)
    yy = np.arange(size[0])[:, None]
    xx = np.arange(size[1])[None, :]
    for frame, pts in zip(raw, points[:3], strict=True):
        expected = np.zeros(size, np.float32)
        reach = np.sqrt(2 * np.log(1 / data.MAP_CUTOFF)) + 0.05
        ry, rx = int(np.ceil(reach * sigma[0])), int(np.ceil(reach * sigma[1]))
        for x, y in pts:
            cx, cy = np.rint(x), np.rint(y)
            gy = np.exp(-0.5 * ((yy - y) / sigma[0]) ** 2).astype(np.float32)
            gx = np.exp(-0.5 * ((xx - x) / sigma[1]) ** 2).astype(np.float32)
            inside = (np.abs(yy - cy) <= ry) & (np.abs(xx - cx) <= rx)
            np.maximum(expected, np.where(inside, gy * gx, 0), out=expected)
        np.testing.assert_array_equal(frame, expected)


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
    # "direct" serves the (wrong) offset-3 estimate itself; NaN would fail here too
    np.testing.assert_allclose(direct[hw - 3, t], 5 * np.eye(3))
    assert pipeline.direct_offsets("binary", 12) == (1, 2, 4, 8)
    with pytest.raises(ValueError, match="roof_homographies"):
        pipeline.direct_offsets("sideways", 12)


# --------------------------------------------------------------------------------------------
# the library's own pipeline against the synthetic world's truth
#
# One tiny world per module: run 2 (a daytime highway, training split) and run 38 (a night
# downtown run, test split), 40 frames each, roof video 480x270, glasses 240x180. Every bound
# below is a little looser than what the pipeline measured there (stated beside it); a broken
# homography (transposed, features at the wrong scale), a disabled lower bound or a map
# rendered at the wrong scale fails them.

WORLD_RUNS = (2, 38)


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("world") / "synth"
    synth.generate(root, runs=list(WORLD_RUNS), frames_per_run=40, scale=0.25, seed=0,
                   workers=1, progress=False)
    return root


@pytest.fixture(scope="module")
def world_cache(tmp_path_factory):
    """A private cache for the module (also for any spawned worker, through the environment),
    so that nothing lands in the repository's ``data/``."""
    with private_data(tmp_path_factory.mktemp("world-data")) as folder:
        yield folder


@pytest.fixture(scope="module")
def world_ds(world, world_cache) -> data.Dataset:
    return data.open_dataset(world)


@pytest.fixture(scope="module")
def validation(world_ds) -> dict[str, pd.DataFrame]:
    # The roof-mode comparison needs every pair registered directly: done here in this process
    # (validate would spread it over spawned workers).
    pipeline.register_dataset(world_ds, list(WORLD_RUNS),
                              replace(pipeline.GazeParams(), roof_homographies="direct"),
                              workers=1, progress=False)
    return truth_checks.validate(world_ds, progress=False)


@pytest.mark.slow
def test_a_run_s_validation_is_read_back_until_its_truth_changes(world_ds, validation,
                                                                 monkeypatch):
    calls = []
    real = truth_checks.maps_vs_oracle
    monkeypatch.setattr(truth_checks, "maps_vs_oracle",
                        lambda *a, **k: calls.append(a[1]) or real(*a, **k))
    again = truth_checks.validate(world_ds, progress=False)
    assert calls == []  # every run read back, none computed (and no cluster started)
    for name in ("errors", "maps", "registration_error", "drift_detection"):
        pd.testing.assert_frame_equal(again[name], validation[name])
    number = WORLD_RUNS[0]
    gaze = next(p for p in truth.truth_dir(world_ds.root, number).iterdir() if p.is_file())
    stat = gaze.stat()
    os.utime(gaze, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))  # rewritten
    try:
        truth_checks.validate(world_ds, [number], progress=False)
        assert calls == [number]  # that run validated again, in this process (one task)
    finally:
        os.utime(gaze, ns=(stat.st_atime_ns, stat.st_mtime_ns))


@pytest.mark.slow
def test_the_equalisation_ablation_is_read_back(world_ds, monkeypatch):
    first = truth_checks.equalisation_ablation(world_ds, [WORLD_RUNS[1]], step=10)
    assert set(first.columns.get_level_values("equalise")) == {False, True}
    calls = []
    real = homography.register
    monkeypatch.setattr(homography, "register", lambda *a, **k: calls.append(1) or real(*a, **k))
    pd.testing.assert_frame_equal(
        truth_checks.equalisation_ablation(world_ds, [WORLD_RUNS[1]], step=10), first)
    assert calls == []
    truth_checks.equalisation_ablation(world_ds, [WORLD_RUNS[1]], step=20)  # other frames
    assert calls


def test_world_cache_is_private(world_ds, world_cache):
    pipeline.registration_for(world_ds.run(2))
    assert pipeline.registration_path(world_ds.run(2)).is_relative_to(world_cache)
    assert pipeline.registration_path(world_ds.run(2)).is_file()


#: Bounds on :func:`truth_checks.registration_error_table` rows: (median px, p95 px,
#: failed share at most, registered samples at least). Measured on this world (generator 1.4):
#: Highway (run 2) median 1.36, p95 10.14, 1 of 40 frames failed (0.025), 94 of 96 samples
#: registered; Night downtown (run 38) median 10.58, p95 22.51, 8 of 40 frames failed (0.2), 76
#: samples; overall median 6.68, p95 20.86, failed 0.1125, 170 samples. The bounds hold one
#: world, not the method: the tails move with the sensor noise's draw alone. Generator 1.3's
#: world gave Highway 1.23 / 7.61 px with no frame failed; the same scenes with two other noise
#: draws 1.69 / 8.41 and 1.57 / 8.98 px, and Downtown p95 40.2 and 17.2 px.
REGISTRATION_BOUNDS = {
    "landscape=Highway": (1.6, 12.0, 0.025, 94),
    "time_of_day=Morning": (1.6, 12.0, 0.025, 94),
    "landscape=Downtown": (12.0, 25.0, 0.225, 72),
    "time_of_day=Night": (12.0, 25.0, 0.225, 72),
    "overall": (7.5, 23.0, 0.125, 165),
}


def registration_violations(table: pd.DataFrame) -> list[str]:
    """Every bound of :data:`REGISTRATION_BOUNDS` the table breaks (NaN breaks every bound)."""
    out = []
    for group, (median, p95, failed, samples) in REGISTRATION_BOUNDS.items():
        row = table.loc[group]
        if not row["median_px"] < median:
            out.append(f"{group}: median {row['median_px']:.2f} px, bound {median}")
        if not row["p95_px"] < p95:
            out.append(f"{group}: p95 {row['p95_px']:.2f} px, bound {p95}")
        if not row["failed_share"] <= failed:
            out.append(f"{group}: failed share {row['failed_share']:.3f}, bound {failed}")
        if not row["samples"] >= samples:
            out.append(f"{group}: {row['samples']} registered samples, at least {samples}")
    return out


@pytest.mark.slow
def test_registration_error_against_the_truth(world_ds, validation):
    table = validation["registration_error"]
    assert set(REGISTRATION_BOUNDS) <= set(table.index)
    assert registration_violations(table) == []
    # the written (noisy) samples: measured median 2.19 / 11.23 px, p95 9.49 / 23.18 px
    assert table.loc["landscape=Highway", "median_measured_px"] < 2.8
    assert table.loc["landscape=Highway", "p95_measured_px"] < 11.0
    assert table.loc["landscape=Downtown", "median_measured_px"] < 12.5
    assert table.loc["landscape=Downtown", "p95_measured_px"] < 26.0
    # the table is the one the per-sample errors and the registrations give
    errors = pd.concat([truth_checks.projection_errors(world_ds, r) for r in WORLD_RUNS],
                       ignore_index=True)
    pd.testing.assert_frame_equal(errors, validation["errors"])
    failed = pd.concat([pd.DataFrame({"run": r, "failed": ~pipeline.registration_for(
        world_ds.run(r)).etg_ok}) for r in WORLD_RUNS], ignore_index=True)
    again = truth_checks.registration_error_table(errors, world_ds.design_table(), failed)
    pd.testing.assert_frame_equal(again, table)
    highway = errors[(errors["run"] == 2) & errors["registered"]]["error_px"]
    assert table.loc["landscape=Highway", "median_px"] == pytest.approx(highway.median())
    # a registered sample has a finite error, an unregistered one none
    assert np.isfinite(errors.loc[errors["registered"], "error_px"]).all()
    assert np.isnan(errors.loc[~errors["registered"], "error_px"]).all()


#: :data:`REGISTRATION_BOUNDS` at the profiles' settings (:data:`PROFILE_REGISTRATION`: the
#: roof video shrunk to 190 rows, CLAHE, 500 features). Measured on this world (generator 1.4):
#: Highway median 1.22, p95 9.04, no failed frame, 96 samples; Night downtown median 11.08, p95
#: 14.56, no failed frame (CLAHE registers the 8 night frames the original's settings lose), 96
#: samples; overall median 7.94, p95 14.14 (1.3's world: 1.52 / 21.3, 11.55 / 17.1, 9.26 / 20.5).
PROFILE_REGISTRATION_BOUNDS = {
    "landscape=Highway": (2.0, 24.0, 0.0, 96),
    "time_of_day=Morning": (2.0, 24.0, 0.0, 96),
    "landscape=Downtown": (13.0, 19.5, 0.0, 96),
    "time_of_day=Night": (13.0, 19.5, 0.0, 96),
    "overall": (10.5, 23.0, 0.0, 192),
}


def test_registration_error_against_the_truth_at_the_profiles_settings(world_ds):
    """The registration-vs-truth table at the settings every profile runs (the test above runs
    the original's 540 rows, where the 270-row roof video is used as it is and no point is
    mapped back from a shrunk frame): a point left in the shrunk frame's pixels, a wrong scale,
    or CLAHE switched off (8 night frames failing) breaks the bounds. A sub-pixel bias of the
    back-mapping hides in these errors (0.21 px moves the Highway median from 1.52 to 1.62):
    the blob and texture tests above pin that."""
    settings = pipeline.profile_gaze_params(True, 500, 190)
    assert settings.registration == PROFILE_REGISTRATION
    errors = pd.concat([truth_checks.projection_errors(world_ds, r, settings)
                        for r in WORLD_RUNS], ignore_index=True)
    failed = pd.concat([pd.DataFrame({"run": r, "failed": ~pipeline.registration_for(
        world_ds.run(r), settings).etg_ok}) for r in WORLD_RUNS], ignore_index=True)
    table = truth_checks.registration_error_table(errors, world_ds.design_table(), failed)
    broken = []
    for group, (median, p95, failed_share, samples) in PROFILE_REGISTRATION_BOUNDS.items():
        row = table.loc[group]
        if not (row["median_px"] < median and row["p95_px"] < p95
                and row["failed_share"] <= failed_share and row["samples"] >= samples):
            broken.append(f"{group}: {row.to_dict()}")
    assert broken == []


def test_roof_homography_modes_against_the_truth(validation):
    transfer = validation["transfer"]
    assert set(transfer["run"]) == set(WORLD_RUNS)  # one run of each landscape
    assert np.isfinite(transfer["error_px"]).all()
    table = truth_checks.transfer_comparison(transfer)
    assert list(table.index) == [1, 2, 4, 6, 8, 12]
    # "binary" uses the direct estimates at 1, 2, 4 and 8 frames: identical there
    for offset in (1, 2, 4, 8):
        assert table.loc[offset, "binary"] == table.loc[offset, "direct"]
    assert table.loc[1, "composed"] == table.loc[1, "binary"]  # the same consecutive link
    # Measured median errors (px), pooled over both runs: composed 0.18 .. 1.00,
    # binary 0.18 .. 1.05, direct 0.18 .. 1.09 (largest at 12 frames).
    assert table["binary"].max() < 1.25
    assert table["composed"].max() < 1.4
    assert table["direct"].max() < 2.0
    # binary (the default) beats the consecutive chain from 2 to 6 frames apart (measured 0.180
    # vs 0.241 at 2, 0.428 vs 0.631 at 6) and on average over the offsets (0.507 against 0.538
    # composed, 0.564 direct). Past 6 the chain was the better on this world (0.745 vs 0.872 at
    # 8); on generator 1.3's binary won at every offset (0.868 vs 1.278 at 12).
    assert (table.loc[2:6, "binary"] < table.loc[2:6, "composed"]).all()
    assert table["binary"].mean() < min(table["composed"].mean(), table["direct"].mean())


def test_pipeline_maps_against_the_oracle(world_ds, validation):
    maps = validation["maps"]
    assert maps.groupby("run")["frame"].apply(list).to_dict() == {
        r: list(range(0, 40, 5)) for r in WORLD_RUNS}
    assert np.isfinite(maps[["cc", "kld"]].to_numpy()).all()
    by_run = maps.groupby("run")[["cc", "kld"]].agg(["mean", "min"])
    # Measured (generator 1.4): run 2 CC mean 0.885 (min 0.828), KLD mean 0.252; run 38 CC
    # mean 0.667 (min 0.542), KLD mean 0.968. (1.3's world: 0.953 (0.881), 0.113; 0.709 (0.598),
    # 0.670: run 2's frame 8 now fails to register and frame 20 misses by 29 px, which the
    # maps of frames 10-30 share through the Eq. 3.1 window.)
    assert by_run.loc[2, ("cc", "mean")] > 0.86 and by_run.loc[2, ("cc", "min")] > 0.80
    assert by_run.loc[2, ("kld", "mean")] < 0.29
    assert by_run.loc[38, ("cc", "mean")] > 0.64 and by_run.loc[38, ("cc", "min")] > 0.51
    assert by_run.loc[38, ("kld", "mean")] < 1.05
    split = validation["pipeline_vs_oracle"]
    assert split.loc["train", "cc_mean"] == pytest.approx(by_run.loc[2, ("cc", "mean")])
    assert split.loc["test", "cc_mean"] == pytest.approx(by_run.loc[38, ("cc", "mean")])
    assert split.loc["all", "cc_mean"] == pytest.approx(maps["cc"].mean())
    # At a working size the maps are the same maps (points rescaled to it): CC against the
    # oracle resized there within 0.01 of the full-resolution CC (measured 0.954 / 0.710).
    size = (135, 240)
    for number in WORLD_RUNS:
        run = world_ds.run(number)
        frames = np.arange(0, 40, 5)
        ours = pipeline.fixation_maps(run, frames, size)
        assert ours.shape == (8, *size) and ours.dtype == np.float32
        assert np.isfinite(ours).all() and ours.min() >= 0
        np.testing.assert_allclose(ours.max(axis=(1, 2)), 1.0, atol=1e-4)
        oracle = np.stack([m for _, m in run.saliency_frames(0, None, 5, size)])
        cc = metrics.cc(oracle.astype(np.float32), ours).mean()
        assert cc == pytest.approx(maps.loc[maps["run"] == number, "cc"].mean(), abs=0.01)


def test_drifts_on_the_pipeline_maps_follow_the_oracle(world_ds, validation):
    """No frame of these 40-frame runs is annotated, and the oracle maps' CC with their run mean
    never drops below the drift threshold (measured minimum 0.61): no drift may be detected."""
    assert (validation["drift"][["detected_share", "annotated_share"]] == 0).all().all()
    for number in WORLD_RUNS:
        run = world_ds.run(number)
        result = truth_checks.drift_agreement(world_ds, number)
        maps = pipeline.fixation_maps(run)
        np.testing.assert_array_equal(result["cc"], drifts.cc_to_mean(maps))
        oracle = np.stack([m for _, m in run.saliency_frames()]).astype(np.float32)
        oracle_cc = drifts.cc_to_mean(oracle)
        assert np.isfinite(result["cc"]).all() and np.nanmin(oracle_cc) > 0.6
        # measured |pipeline - oracle| CC: median 0.021 / 0.041, max 0.059 / 0.136 (1.3's
        # world: 0.006 / 0.033, 0.031 / 0.131); the oracle's minimum 0.976 / 0.620
        diff = np.abs(result["cc"] - oracle_cc)
        assert np.median(diff) < 0.05 and diff.max() < 0.16
        assert not result["detected"].any() and not result["annotated"].any()
        assert result["detected_share"] == 0 and np.isnan(result["precision"])


def test_lower_bound_drops_gaze_below_the_road(world, world_ds, tmp_path):
    """Samples moved (in a copy of run 2's gaze file) to glasses points that the run's own
    homographies send to roof row 215, below the lower bound (0.70 x 270 = 189: run 2's gaze
    sits far above it, its median + 6 MADs is clipped there), are dropped, and only they."""
    run = world_ds.run(2)
    reg = pipeline.registration_for(run)
    clean = pipeline.project_samples(run, reg)
    assert clean.bound_y == pytest.approx(0.70 * 270) and clean.dropped_below_bound == 0
    gaze = run.gaze()
    assert gaze["x"].notna().all()  # no blink in run 2's 40 frames
    registered = reg.etg_ok[gaze["frame_gar"].to_numpy()]  # frame 8 fails to register
    assert len(clean.points) == registered.sum() == 94 and clean.points[:, 1].max() < 140  # measured 134.7

    root = tmp_path / "bonnet"
    shutil.copytree(world, root, ignore=shutil.ignore_patterns("_truth"))
    path = root / "02" / data.GAZE_FILE
    lines = path.read_text().splitlines()
    moved = []
    for k in range(1, len(lines), 7):  # every 7th sample
        fields = lines[k].split()
        frame = int(fields[1])
        if fields[2] == "NaN" or not reg.etg_ok[frame]:
            continue
        x, y = homography.apply(np.linalg.inv(reg.H_etg2roof[frame]), np.array([[240.0, 215.0]]))[0]
        if not (0 <= x < 240 and 0 <= y < 180):
            continue
        fields[2:4] = [f"{x:.2f}", f"{y:.2f}"]
        lines[k] = " ".join(fields)
        moved.append(k - 1)
    path.write_text("\n".join(lines) + "\n")
    assert len(moved) >= 8
    bonnet = data.open_dataset(root).run(2)
    projected = pipeline.project_samples(bonnet, reg)
    assert projected.dropped_below_bound == len(moved)
    assert projected.bound_y == pytest.approx(0.70 * 270)
    assert projected.points[:, 1].max() < 140
    kept = registered.copy()
    kept[moved] = False
    np.testing.assert_allclose(projected.points, clean.points[kept[registered]])


def test_registration_summary_and_lower_bounds(world_ds):
    summary = pipeline.registration_summary(world_ds)
    assert list(summary.index) == list(WORLD_RUNS)
    assert summary.loc[2, "etg_failed_share"] == pytest.approx(1 / 40)  # generator 1.3's world: 0
    assert summary.loc[38, "etg_failed_share"] == pytest.approx(8 / 40)  # 1.3's: 7 / 40
    assert (summary["roof_link_failed_share"] == 0).all()
    # run 2: median + 6 MADs is above the clip, run 38's (measured 209.7) below it
    assert summary.loc[2, "lower_bound_fraction"] == pytest.approx(0.70)
    assert 0.70 < summary.loc[38, "lower_bound_fraction"] < 0.80
    assert summary.loc[38, "samples_unregistered"] == 20  # 1.3's world: 17
    assert (summary["samples_below_bound"] == 0).all()


def test_mean_of_the_training_pipeline_maps(world_ds):
    """The mean of the training runs' pipeline maps (run 2 only here) as documented: the mean of
    the max-normalised maps of every step-th frame, normalised to sum 1; its peak is where the
    oracle's mean map peaks."""
    size = (135, 240)
    mean = pipeline.mean_of_training_pipeline_maps(world_ds, size, step=5)
    assert mean.shape == size and mean.dtype == np.float32
    assert np.isfinite(mean).all() and mean.min() >= 0
    assert mean.sum(dtype=np.float64) == pytest.approx(1.0, abs=1e-5)
    maps = pipeline.fixation_maps(world_ds.run(2), range(0, 40, 5), size).astype(np.float64)
    expected = maps.mean(axis=0)
    np.testing.assert_allclose(mean, expected / expected.sum(), rtol=1e-5, atol=1e-9)
    every = pipeline.fixation_maps(world_ds.run(2), None, size).astype(np.float64).mean(axis=0)
    np.testing.assert_allclose(pipeline.mean_of_training_pipeline_maps(world_ds, size, step=1),
                               every / every.sum(), rtol=1e-5, atol=1e-9)
    oracle = np.stack([m for _, m in world_ds.run(2).saliency_frames(0, None, 5, size)])
    oracle_peak = np.unravel_index(np.argmax(oracle.astype(np.float64).mean(axis=0)), size)
    peak = np.unravel_index(np.argmax(mean), size)
    # measured: (63, 103) against (62, 105), 2.2 px apart
    assert np.hypot(peak[0] - oracle_peak[0], peak[1] - oracle_peak[1]) <= 3


# --------------------------------------------------------------------------------------------
# the full release, projected (dreyeve.fixmaps.projection)


def test_release_projection_arithmetic():
    """74 runs of 7,500 frames, one run per task: N workers take ceil(74 / N) rounds."""
    from dreyeve.fixmaps import projection

    costs = pd.DataFrame({"seconds_per_frame": [0.1, np.nan], "frames_timed": [3, 0],
                          "product": ["a", "b"], "bytes_per_frame": [1024.0, 0.0],
                          "note": ["", ""]}, index=pd.Index(["one", "none"], name="stage"))
    table = projection.release_projection(costs, workers=(8, 74, 100), machine_cores=2)
    assert projection.RELEASE_FRAMES == 555_000 and projection.RELEASE_RUNS == 74
    row = table.loc["one"]
    assert row["ms_per_frame"] == pytest.approx(100.0)
    assert row["core_hours"] == pytest.approx(0.1 * 555_000 / 3600)
    assert row["hours_1_machine"] == pytest.approx(37 * 7500 * 0.1 / 3600)
    assert table.attrs["machine_cores"] == 2
    assert row["hours_8_workers"] == pytest.approx(10 * 7500 * 0.1 / 3600)  # ceil(74 / 8)
    assert row["hours_74_workers"] == row["hours_100_workers"] == pytest.approx(7500 * 0.1 / 3600)
    assert row["release_gib"] == pytest.approx(1024 * 555_000 / 2**30)
    assert np.isnan(table.loc["none", "hours_8_workers"])
    assert table.loc["total", "core_hours"] == pytest.approx(row["core_hours"])  # NaN left out
    lines = projection.readme_lines(table, "somewhere")
    assert lines[0].startswith("| stage |") and len(lines) == 2 + 3 + 1
    assert "1 machine (2 cores)" in lines[0]
    assert "| none | n/a |" in lines[3]


@pytest.mark.slow
def test_stage_costs_measured_at_the_release_resolution(world_ds):
    from dreyeve.fixmaps import projection

    # a profile's SIFT height suits its own small videos: the release's frames get the original's
    small_videos = pipeline.GazeParams(registration=homography.RegistrationParams(max_height=190))
    costs = projection.measure_stage_costs(world_ds, 2, frames=1, gaze_params=small_videos)
    assert costs.loc["registration", "note"].startswith("SIFT at most 540 rows")
    assert list(costs.index) == list(projection.STAGES)
    measured = costs.loc[["registration", "fixation maps", "optical flow", "clip caches"]]
    assert (measured["seconds_per_frame"] > 0).all() and (measured["frames_timed"] == 1).all()
    assert np.isnan(costs.loc["segmentation", "seconds_per_frame"])
    assert costs.loc["fixation maps", "bytes_per_frame"] == 2 * 1080 * 1920
    assert 100 < costs.loc["registration", "bytes_per_frame"] < 5000  # compressed homographies
    assert "480x270 frames resized to 1920x1080" in costs.attrs["source"]


@pytest.mark.slow
def test_attention_analysis_reads_the_pipeline_maps_of_the_settings_it_is_given(world_ds):
    """Notebook 04's ``map_source="pipeline"`` with notebook 02's settings analyses 02's maps."""
    from dreyeve.analysis import attention

    settings = pipeline.profile_gaze_params(True, 500, 190)
    assert settings.registration == homography.RegistrationParams(
        equalise=True, sift_features=500, max_height=190)
    size = (27, 48)
    att = attention.collect(world_ds, size=size, frame_step=5, map_source="pipeline", runs=[2],
                            gaze_params=settings)
    frames = att.frames["frame"].to_numpy()
    maps = pipeline.fixation_maps(world_ds.run(2), frames, size, settings)
    expected = np.mean([attention.normalise_sum(m.astype(np.float64)) for m in maps], axis=0)
    np.testing.assert_allclose(att.run_maps[2], expected, rtol=1e-6, atol=1e-12)
    default_maps = pipeline.fixation_maps(world_ds.run(2), frames, size)
    assert not np.array_equal(maps, default_maps)  # the settings matter, so the test can fail
