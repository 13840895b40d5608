"""The synthetic world's models without rendering: design table, trajectory rule and Table 3.5
shares, the driver's attention statistics, the annotated share, the oracle map settings."""

from __future__ import annotations

import collections

import numpy as np
import pytest

from dreyeve import synth
from dreyeve.analysis import trajectory
from dreyeve.data import GARMIN_FPS, RunDesign
from dreyeve.synth.driver import LANDSCAPE_EPISODES, driver_params, schedule_episodes
from dreyeve.synth.writer import simulate_truth

FRAMES = 300  # the default profile's run length


def test_design_is_the_thesis_table():
    d = synth.DESIGN
    assert len(d) == 74 and [r.run for r in d] == list(range(1, 75))
    assert d[0] == RunDesign(1, "Evening", "Sunny", "Countryside", "D8", "train")
    assert d[37] == RunDesign(38, "Night", "Sunny", "Downtown", "D8", "test")
    assert d[73] == RunDesign(74, "Morning", "Rainy", "Downtown", "D4", "test")
    assert sum(r.split == "train" for r in d) == 37
    counts = collections.Counter(r.landscape for r in d)
    assert counts == {"Downtown": 27, "Countryside": 25, "Highway": 22}
    lines = synth.design_text().splitlines()
    assert lines[1] == "02\tMorning\tCloudy\tHighway\tD2\ttraining_set"


def test_trajectory_rule():
    n = 100
    still = trajectory.trajectory_labels(np.zeros(n), np.full(n, 10.0))
    assert (still == "still").all()
    straight = trajectory.trajectory_labels(np.full(n, 50.0), np.full(n, 359.0))
    assert (straight == "straight").all()
    # Crossing North (359 -> 1 deg) slowly is not a curve.
    wrap = trajectory.trajectory_labels(np.full(n, 50.0), np.mod(358.0 + 0.04 * np.arange(n), 360))
    assert (wrap == "straight").all()
    # 10 deg/s at 25 fps is curving; 3 deg/s is not.
    fast = trajectory.trajectory_labels(np.full(n, 30.0), np.mod(10.0 * np.arange(n) / 25, 360))
    slow = trajectory.trajectory_labels(np.full(n, 30.0), np.mod(3.0 * np.arange(n) / 25, 360))
    assert (fast[5:-5] == "curving").all() and (slow == "straight").all()
    # Speed below 5 km/h wins over the course.
    mixed = trajectory.trajectory_labels(np.r_[np.full(50, 3.0), np.full(50, 40.0)], np.zeros(n))
    assert (mixed[:50] == "still").all() and (mixed[50:] == "straight").all()


@pytest.mark.parametrize("seed", [0, 1])
def test_table_3_5_shares_within_5_points(seed):
    labels = collections.defaultdict(list)
    for d in synth.DESIGN:
        labels[d.landscape].append(synth.simulate_motion(d.run, FRAMES, seed).labels())
    lands = list(labels)
    shares = trajectory.trajectory_shares(
        np.concatenate([np.concatenate(labels[g]) for g in lands]),
        np.concatenate([np.full(sum(len(a) for a in labels[g]), g) for g in lands])) / 100
    for land, target in synth.THESIS_TABLE_3_5.items():
        got = tuple(shares.loc[land, list(trajectory.TRAJECTORIES)])
        assert np.all(np.abs(np.array(got) - target) <= 0.05), (land, got, target)
    # Highway is nearly always straight, downtown stops often: the landscapes differ as in the thesis.
    assert shares.loc["Highway", "straight"] > 0.95 and shares.loc["Downtown", "still"] > 0.15


def test_motion_is_consistent_and_independent_of_other_runs():
    m = synth.simulate_motion(4, 200, 0)
    again = synth.simulate_motion(4, 200, 0)
    assert np.array_equal(m.speed, again.speed) and np.array_equal(m.course, again.course)
    other = synth.simulate_motion(4, 200, 1).speed
    assert np.isfinite(m.speed).all() and np.isfinite(other).all()  # NaN differs from all
    assert np.abs(m.speed - other).max() > 0.1
    # Positions integrate the speed: step lengths equal speed * dt.
    step = np.hypot(np.diff(m.x), np.diff(m.y))
    mid = 0.5 * (m.speed[1:] + m.speed[:-1]) / 25
    assert np.allclose(step, mid, atol=0.05)
    # GPS follows the positions (north = +y).
    assert np.allclose((m.lat - m.lat[0]) * 111_320, m.y - m.y[0], atol=0.5)


@pytest.fixture(scope="module")
def truth_sample():
    """Gaze truth of every run (no rendering), pooled: roof gaze, VP offset, speed, labels."""
    xy, off, speed, lab, land, ep = [], [], [], [], [], []
    for d in synth.DESIGN:
        r = simulate_truth(d.run, FRAMES, 0)
        g = r["gaze"]
        xy.append(r["roof_xy"])
        off.append(r["roof_xy"] - r["vp"][g.frame_gar])
        speed.append(r["motion"].speed_kmh[g.frame_gar])
        lab.append(r["labels"][g.frame_gar])
        land += [d.landscape] * g.t.size
        ep.append(g.episode)
    return dict(xy=np.concatenate(xy), off=np.concatenate(off), speed=np.concatenate(speed),
                lab=np.concatenate(lab), land=np.array(land), episode=np.concatenate(ep), size=r["roof_size"])


@pytest.mark.slow
def test_true_gaze_near_vanishing_point_on_straight_roads(truth_sample):
    t = truth_sample
    h, w = t["size"]
    ok = np.isfinite(t["off"]).all(1) & (t["lab"] == "straight")
    for land in ("Countryside", "Downtown", "Highway"):
        sel = ok & (t["land"] == land)
        mean = t["off"][sel].mean(0)
        assert abs(mean[0]) < 0.08 * w and abs(mean[1]) < 0.08 * h, (land, mean)
        med = np.median(t["off"][sel], 0)
        # The driver follows the road surface at a look-ahead of 20-110 m, which sits below the
        # vanishing point by atan(camera height / distance): a few pixels on the highway, about
        # 9 px (3.3% of the height) at downtown speeds; never above it.
        assert abs(med[0]) < 0.03 * w and 0 <= med[1] < 0.045 * h, (land, med)


def test_gaze_spread_shrinks_with_speed(truth_sample):
    t = truth_sample
    ok = np.isfinite(t["xy"]).all(1)
    edges = [0, 10, 30, 50, 70, 90, 300]
    dets = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = ok & (t["speed"] >= lo) & (t["speed"] < hi)
        assert sel.sum() > 1000
        dets.append(np.linalg.det(np.cov(t["xy"][sel].T)))
    steps = np.diff(dets) < 0
    # Longest run of consecutive decreasing bins: at least four bins (three steps), here all.
    assert steps.all(), dets


def test_about_20_percent_annotated(truth_sample):
    ep = truth_sample["episode"]
    share = np.mean(ep != "")
    assert 0.15 <= share <= 0.25, share
    for kind in "kiue":
        assert np.mean(ep == kind) > 0.01, kind


#: Runs with manoeuvres of every kind (highway lane changes, countryside curves, downtown
#: stops) and the frame length at which their anticipation fits the annotated budget: at the
#: default 300 frames half the budget is 22-38 frames, shorter than nearly every anticipation
#: (46-94 frames), so a manoeuvre is hardly ever anticipated there (measured: 1 of 94 over all
#: runs, seeds 0 and 1). At 1500 frames it is 110-160 frames.
EPISODE_RUNS = (2, 3, 7, 10, 15, 23, 25, 41, 62)
EPISODE_FRAMES = 1500


def anticipation_window(event, landscape: str, n: int) -> tuple[int, int] | None:
    """The frames (inclusive) the ``k`` anticipation of a manoeuvre covers, as documented in
    :mod:`dreyeve.synth.driver`; None for an event that has none."""
    fps = int(GARMIN_FPS)
    if event.kind == "curve":  # from 2 s before the curve to its first third
        a, b = event.start - 2 * fps, event.start + (event.end - event.start) // 3
    elif event.kind == "lane_change":  # from 1.5 s before to the manoeuvre's middle
        a, b = event.start - int(1.5 * fps), (event.start + event.end) // 2
    elif event.kind == "stop" and landscape == "Downtown":  # traffic lights, pedestrians
        a, b = event.start - fps // 2, min(event.end, event.start + 3 * fps)
    else:
        return None
    return max(a, 0), min(b, n - 1)


def test_drivers_differ_and_episodes_follow_events():
    params = [driver_params(f"D{i}", 0) for i in range(1, 9)]
    assert len({round(p.bias_yaw, 6) for p in params}) == 8
    checked, anticipated, kinds = 0, 0, set()
    for seed in (0, 1):
        for run in EPISODE_RUNS:
            design = synth.DESIGN[run - 1]
            motion = synth.simulate_motion(run, EPISODE_FRAMES, seed)
            driver = driver_params(design.driver, seed)
            ep = schedule_episodes(motion, driver, seed)
            budget = 0.5 * driver.episode_share * LANDSCAPE_EPISODES[design.landscape] \
                * EPISODE_FRAMES
            spent, earlier = 0, []
            for event in motion.events:
                window = anticipation_window(event, design.landscape, EPISODE_FRAMES)
                if window is None:
                    continue
                a, b = window
                checked += 1
                free = all(b + 8 < a0 or a - 8 > b0 for a0, b0 in earlier)
                if b - a >= 8 and free and spent + (b - a + 1) <= budget:
                    # annotated: 'k' from the anticipation's start to (at the latest) the
                    # manoeuvre's middle, and not beyond
                    assert (ep[a:b + 1] == "k").all(), (seed, run, event, ep[a:b + 1])
                    assert b + 1 == EPISODE_FRAMES or ep[b + 1] == "", (seed, run, event)
                    assert a == 0 or ep[a - 1] == "", (seed, run, event)
                    spent += b - a + 1
                    earlier.append((a, b))
                    anticipated += 1
                    kinds.add(event.kind)
                # else: too short, the budget was spent, or an earlier anticipation is too
                # close
            assert spent <= budget
    # measured: 56 manoeuvres checked, 22 anticipated, of every kind
    assert checked >= 50 and anticipated >= 20, (checked, anticipated)
    assert kinds == {"curve", "lane_change", "stop"}


def test_fixation_map_settings():
    assert synth.sigma_px(1.0) == pytest.approx(31.62, abs=0.01)
    assert synth.sigma_px(0.25) == pytest.approx(31.62 * 270 / 1080, abs=0.01)
    sig = 8.0
    m = synth.fixation_map(np.array([[40.0, 30.0], [70.0, 30.0]]), (60, 100), sig)
    assert m.max() == 1.0 and m[30, 40] == pytest.approx(1.0, abs=1e-6)
    assert m[30, 48] == pytest.approx(np.exp(-0.5), abs=1e-3)  # one sigma away
    assert m[30, 55] == pytest.approx(np.exp(-15**2 / (2 * sig**2)), abs=1e-3)  # max, not sum
    assert (m[m > 0] >= 1e-4).all() and m[0, 99] == 0.0
    assert synth.fixation_map(np.zeros((0, 2)), (100, 60), sig) is None
