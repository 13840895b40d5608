"""Optical flow: colour coding, mirroring, resizing, the generator's true motion field, and the
estimate measured against it."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from dreyeve import data
from dreyeve.data import truth
from dreyeve.preprocess import flow as F
from dreyeve.synth import rig, writer
from dreyeve.synth.render import Camera, car_rotation, intrinsics

from conftest import private_data

WORLD = dict(runs=[2, 38], frames_per_run=30, scale=0.25, seed=0)  # 2: day highway, 38: night


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("flowworld") / "root"
    writer.generate(root, workers=1, progress=False, **WORLD)
    return data.open_dataset(root)


def test_colour_coding_round_trips():
    rng = np.random.default_rng(0)
    flow = rng.normal(0, 4, (40, 50, 2)).astype(np.float32)
    colour = F.flow_to_colour(flow)
    assert colour.dtype == np.uint8 and colour.shape == (40, 50, 3)
    max_radius = float(np.hypot(flow[..., 0], flow[..., 1]).max())
    back = F.colour_to_flow(colour, max_radius)
    error = np.linalg.norm(back - flow, axis=-1)
    assert error.max() < 0.02 * max_radius  # 8-bit quantisation of radius and hue
    # zero flow is white; the largest vector is fully saturated (one channel at 0)
    assert (F.flow_to_colour(np.zeros((2, 2, 2)))[0, 0] == 255).all()
    assert colour.reshape(-1, 3)[np.argmax(np.hypot(flow[..., 0], flow[..., 1]))].min() == 0
    # opposite directions get different hues
    right = F.flow_to_colour(np.array([[[1.0, 0.0]]]))[0, 0]
    left = F.flow_to_colour(np.array([[[-1.0, 0.0]]]))[0, 0]
    assert np.abs(right.astype(int) - left.astype(int)).max() > 100


def test_colour_coding_normalises_each_frame_by_its_max_radius():
    small = np.zeros((2, 4, 4, 2), np.float32)
    small[0, ..., 0] = 1.0
    small[1, ..., 0] = 10.0
    colour = F.flow_to_colour(small)
    assert np.array_equal(colour[0], colour[1])  # same direction, each at its own maximum
    fixed = F.flow_to_colour(small, max_radius=np.array([10.0, 10.0]))
    assert fixed[0].min() > fixed[1].min()  # with one radius the weaker flow is paler


def test_mirroring_flips_x():
    flow = np.zeros((3, 4, 2), np.float32)
    flow[1, 0] = (2.0, -1.0)  # at x = 0, pointing right and up
    mirrored = F.mirror_flow(flow)
    assert tuple(mirrored[1, 3]) == (-2.0, -1.0) and not mirrored[1, 0].any()
    assert np.array_equal(F.mirror_flow(mirrored), flow)


def test_resize_scales_vectors_with_the_axes():
    flow = np.zeros((40, 80, 2), np.float32)
    flow[..., 0], flow[..., 1] = 4.0, 2.0
    small = F.resize_flow(flow, (20, 20))
    assert small.shape == (20, 20, 2)
    assert small[..., 0] == pytest.approx(1.0) and small[..., 1] == pytest.approx(1.0)


def test_true_flow_of_a_camera_moving_over_the_ground():
    """Forward motion over a flat ground: the truth sends each ground pixel to where its 3-D point
    projects in the next camera; the sky (at infinity) does not move; a box face is invalid."""
    size = (60, 80)
    K = intrinsics(size, rig.ROOF_HFOV)
    R = car_rotation(0.0)
    cam0 = Camera(K, R, np.array([0.0, 0.0, 1.65]), size)
    cam1 = Camera(K, R, np.array([0.0, 1.0, 1.65]), size)  # 1 m north, looking north
    u, v = np.meshgrid(np.arange(size[1], dtype=float), np.arange(size[0], dtype=float))
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    up = (rays.reshape(-1, 3) @ R)[:, 2].reshape(size)
    depth = np.where(up < 0, -1.65 / np.where(up < 0, up, -1), 1e4).astype(np.float32)
    depth[5:10, 5:10] = 30.0  # a face drawn at one depth: not exact, must be invalid
    field, valid = writer.true_forward_flow(cam0, cam1, depth)
    assert not valid[5:10, 5:10].any() and valid[up < 0].mean() > 0.95
    row, col = 50, 40  # a ground pixel in front of the car
    point = rays[row, col] * depth[row, col] @ R + cam0.C
    expected, _ = cam1.project(point[None])
    assert field[row, col] == pytest.approx(expected[0] - (col, row), abs=1e-4)
    assert field[row, col, 1] > 0  # the ground below the horizon flows down towards the car
    sky = valid & (up >= 0)
    assert sky.any() and np.abs(field[sky]).max() < 0.05


@pytest.mark.slow
def test_the_world_stores_its_true_flow(world):
    fields = truth.load_true_flow(world.root, 2)
    h, w = (world.run(2).video(data.GARMIN_VIDEO).height, world.run(2).video(data.GARMIN_VIDEO).width)
    assert list(fields["frames"]) == [25]  # f % 50 == 25 within 30 frames
    assert fields["flow"].shape == (1, h, w, 2) and fields["valid"].shape == (1, h, w)
    assert 0.3 < fields["valid"].mean() < 1.0


def test_estimated_flow_against_the_truth(world, tmp_path):
    """DIS on a daytime highway frame: median end-point error under 1 px at the working size."""
    with private_data(tmp_path / "data"):
        errors = F.flow_errors(world)
    assert set(errors["run"]) == {2, 38}
    day = errors[errors["time_of_day"] != "Night"]
    assert (day["epe_median_px"] < 1.0).all(), day
    table = F.flow_error_table(errors)
    assert list(table.columns) == ["epe_median_px", "epe_p95_px", "frames"]
    assert table.loc["overall", "frames"] == 2 and "time_of_day=Night" in table.index
    # a deliberately poor estimate (zero flow) is far worse: the measure can fail
    run = world.run(2)
    fields = truth.load_true_flow(world.root, 2)
    zero = F.endpoint_error(np.zeros_like(fields["flow"][0], np.float32),
                            fields["flow"][0].astype(np.float32))[fields["valid"][0]]
    assert np.median(zero) > 2 * day["epe_median_px"].max()
    assert run.n_frames == 30


def test_flow_measurements_are_cached_until_the_true_flow_changes(world, tmp_path,
                                                                    monkeypatch):
    calls = []
    real = F.estimate_flow
    with private_data(tmp_path / "data"):
        first = F.flow_errors(world, [2])
        rows = F.error_by_row(world, [2], bands=3)
        methods = F.compare_methods(world, [F.FlowParams(dis_preset="ultrafast")], [2])
        monkeypatch.setattr(F, "estimate_flow",
                            lambda *args, **kwargs: calls.append(1) or real(*args, **kwargs))
        pd.testing.assert_frame_equal(F.flow_errors(world, [2]), first)
        pd.testing.assert_frame_equal(F.error_by_row(world, [2], bands=3), rows)
        # the timings of the first run, and when they were measured
        pd.testing.assert_frame_equal(
            F.compare_methods(world, [F.FlowParams(dis_preset="ultrafast")], [2]), methods)
        assert calls == [] and methods["measured_utc"].str.match(r"\d{4}-\d\d-\d\d").all()
        F.flow_errors(world, [2], params=F.FlowParams(dis_preset="fast"))  # other settings
        assert calls
        calls.clear()
        path = truth.truth_dir(world.root, 2) / "flow.npz"
        stat = path.stat()
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))  # rewritten
        pd.testing.assert_frame_equal(F.flow_errors(world, [2]), first)
        assert calls  # measured again, not served


def test_run_flow_follows_the_convention(world):
    run = world.run(2)
    flows = run_flows = F.run_flow(run, (40, 60), frames=[0, 25])
    assert flows.shape == (2, 40, 60, 2) and not flows[0].any()
    direct = F.resize_flow(F.estimate_flow(run.garmin_frame(24), run.garmin_frame(25)), (40, 60))
    assert np.allclose(run_flows[1], direct)
    with pytest.raises(ValueError, match="flow method"):
        F.FlowParams(method="lucas-kanade")


def test_run_flow_at_a_working_resolution(world):
    """``working=``: the frames shrunk (grey, area averaging) before the estimate, the flow
    then resized to the asked size; the video's own size gives the default path exactly."""
    import cv2

    from dreyeve.preprocess.working import working_size

    run = world.run(2)
    video = run.video(data.GARMIN_VIDEO)
    native = (video.height, video.width)
    np.testing.assert_array_equal(F.run_flow(run, (40, 60), frames=[25], working=native),
                                  F.run_flow(run, (40, 60), frames=[25]))
    working = working_size(native, (16, 16), 2)
    assert working[0] < native[0] and working[1] < native[1]

    def shrunk(frame):
        grey = cv2.cvtColor(run.garmin_frame(frame), cv2.COLOR_RGB2GRAY)
        return cv2.resize(grey, (working[1], working[0]), interpolation=cv2.INTER_AREA)

    got = F.run_flow(run, (16, 16), frames=[0, 25], working=working)
    assert not got[0].any()
    np.testing.assert_allclose(got[1], F.resize_flow(F.estimate_flow(shrunk(24), shrunk(25)),
                                                     (16, 16)))
    assert not np.allclose(got[1], F.run_flow(run, (16, 16), frames=[25])[0])
    with pytest.raises(ValueError, match="working size"):
        F.run_flow(run, (16, 16), frames=[25], working=(native[0] + 1, native[1]))


def test_working_size_is_tied_to_the_output_size():
    from dreyeve.preprocess.working import WORKING_SCALE, working_size

    roof = (270, 480)
    assert WORKING_SCALE == 2
    assert working_size(roof, (32, 32)) == (64, 114)  # ci clips: the width holds 2 x 32 px
    assert working_size(roof, (64, 64)) == (128, 228)  # default clips
    assert working_size(roof, (448, 448)) == roof  # the paper's clips: the roof's resolution
    assert working_size(roof, (64, 64), 0) == roof
    assert working_size(roof, (100, 10), 2) == (200, 356)  # the tighter axis decides
    with pytest.raises(ValueError, match="non-negative"):
        working_size(roof, (32, 32), -1)
