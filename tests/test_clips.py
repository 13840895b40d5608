"""The 16-frame clip loader (dreyeve.preprocess.clips) on a tiny synthetic world: the resize
chain and the shared crop, mirroring, the split rules, cache keys, crash safety, workers."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from dreyeve import data, paths
from dreyeve.data.protocol import Protocol
from dreyeve.preprocess import clips
from dreyeve.preprocess.flow import FlowParams, flow_to_colour, mirror_flow, run_flow

N_FRAMES = 60
#: Distinct sizes so that every step of the chain (native -> full -> pre-crop / stream) runs.
SPEC = clips.ClipSpec(full_size=40, precrop_size=32, stream_size=16, statistics_step=10,
                      segmentation_source="oracle")
RGB_FLOW = replace(SPEC, modalities=("rgb", "flow"))


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """Runs 2 (train) and 38 (test), 60 frames of 108x192."""
    root = tmp_path_factory.mktemp("clips") / "world"
    subprocess.run([sys.executable, "-m", "dreyeve.synth", "--root", str(root), "--runs", "2,38",
                    "--frames", str(N_FRAMES), "--scale", "0.1", "--seed", "0", "--workers", "1",
                    "--no-progress"], check=True, capture_output=True)
    return root


@pytest.fixture(scope="module")
def module_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        folder = tmp_path_factory.mktemp("clip-cache")
        patch.setattr(paths, "DATA_DIR", folder)
        yield folder


@pytest.fixture(scope="module")
def train(world, module_cache) -> clips.ClipDataset:
    """RGB and flow (the segmentation modality is tested on its own, last)."""
    return clips.ClipDataset(world, "train", RGB_FLOW, with_flow_vectors=True)


@pytest.fixture(scope="module")
def train_all(world, module_cache) -> clips.ClipDataset:
    """All three modalities, the segmentation from the synthetic world's truth ("oracle")."""
    return clips.ClipDataset(world, "train", SPEC)


def _chain(frames: list[np.ndarray], side: int) -> np.ndarray:
    """The reference chain: native -> full_size -> side."""
    full = [data.resize(f, (SPEC.full_size, SPEC.full_size)) for f in frames]
    return np.stack([data.resize(f, (side, side)) for f in full])


def _flip(tensor: torch.Tensor) -> torch.Tensor:
    return torch.flip(tensor, dims=(-1,))


def _vectors_last(tensor: torch.Tensor) -> np.ndarray:
    """(2, T, H, W) -> (T, H, W, 2)."""
    return tensor.numpy().transpose(1, 2, 3, 0)


@pytest.mark.slow
def test_streams_follow_the_resize_chain_and_share_one_crop(world, train):
    ds = data.open_dataset(world)
    run = ds.run(2)
    s, p = SPEC.stream_size, SPEC.precrop_size
    offsets = {train.draw(i)[0] for i in range(len(train))}
    assert len(offsets) > len(train) // 2  # random, per sample
    assert all(0 <= v < p - s for offset in offsets for v in offset)  # [0, 144) in the paper
    index = next(i for i in range(len(train)) if min(train.draw(i)[0]) > 0)
    (y, x), _ = train.draw(index)
    number, frame = train.samples[index]
    sample = train.clip(number, frame, crop=(y, x), mirror=False)
    window = range(frame - 15, frame + 1)
    frames = [run.garmin_frame(t) for t in window]
    means = train.statistics.mean_frames
    expected = {
        "rgb_resized": _chain(frames, s) - means[s],
        "rgb_cropped": (_chain(frames, p) - means[p])[:, y:y + s, x:x + s],
        "rgb_last": _chain(frames[-1:], SPEC.full_size) - means[SPEC.full_size],
    }
    for key, value in expected.items():
        assert sample[key].shape == (3, len(value), *value.shape[1:3])
        np.testing.assert_allclose(sample[key].numpy(), value.transpose(3, 0, 1, 2), atol=1e-4)
    # the target: the last frame's fixation map, cropped at the same offsets
    gaze_map = run.saliency_frame(frame)
    cropped = _chain([gaze_map], p)[0, y:y + s, x:x + s].astype(np.float64)
    np.testing.assert_allclose(sample["target_cropped"][0].numpy(),
                               cropped / cropped.sum() if cropped.sum() else cropped, atol=1e-6)
    full = _chain([gaze_map], SPEC.full_size)[0].astype(np.float64)
    np.testing.assert_allclose(sample["target_full"][0].numpy(), full / full.sum(), atol=1e-6)
    for key in ("target_resized", "target_full"):
        assert sample[key].sum().item() == pytest.approx(1.0, abs=1e-5)
    # flow and segmentation: the same window of the un-cropped caches at the same offsets
    flow = train.arrays(number, "flow")
    colour = flow[f"flow_colour{p}"][window.start:frame + 1, y:y + s, x:x + s]
    np.testing.assert_allclose(sample["flow_cropped"].numpy(),
                               (colour - train.statistics.flow_channel_means[p])
                               .transpose(3, 0, 1, 2), atol=1e-4)
    vectors = flow[f"flow_vectors{p}"][window.start:frame + 1, y:y + s, x:x + s]
    np.testing.assert_array_equal(_vectors_last(sample["flow_vectors_cropped"]), vectors)
    assert sample["crop"].tolist() == [y, x]


def test_quantised_probabilities_sum_to_255_within_one_step():
    rng = np.random.default_rng(0)
    probabilities = rng.dirichlet(np.full(19, 0.3), size=(50, 40))
    quantised = clips.quantise_probabilities(probabilities)
    assert quantised.dtype == np.uint8
    assert (quantised.sum(axis=-1, dtype=np.int64) == 255).all()
    assert np.abs(quantised / 255.0 - probabilities).max() < 1 / 255


def _largest_remainder(probabilities: np.ndarray) -> np.ndarray:
    """The quantisation as first written: each class's rank in the stable order of the
    remainders, largest first, against the units still missing."""
    scaled = np.clip(np.asarray(probabilities, np.float64), 0.0, None)
    total = scaled.sum(axis=-1, keepdims=True)
    scaled = scaled * (255.0 / np.where(total > 0, total, 1.0))
    floor = np.floor(scaled)
    short = (255 - floor.sum(axis=-1)).astype(np.int64)
    order = np.argsort(floor - scaled, axis=-1, kind="stable")
    rank = np.empty_like(order)
    np.put_along_axis(rank, order, np.arange(scaled.shape[-1]), axis=-1)
    return (floor + (rank < short[..., None])).astype(np.uint8)


def test_quantisation_is_the_largest_remainder_rounding_first_written():
    rng = np.random.default_rng(3)
    cases = [rng.dirichlet(np.full(19, 0.3), size=(6, 7)).astype(np.float32),
             np.full((2, 3, 19), 1 / 19, np.float32),  # every remainder tied
             np.eye(19, dtype=np.float32)[rng.integers(0, 19, (4, 5))],  # nothing to give
             rng.random((3, 4, 5))]  # unnormalised, float64
    ties = rng.dirichlet(np.ones(19), size=(4, 4)).astype(np.float32)
    ties[0, 0] = 0
    ties[0, 0, :3] = 1 / 3
    cases.append(ties)
    for probabilities in cases:
        np.testing.assert_array_equal(clips.quantise_probabilities(probabilities),
                                      _largest_remainder(probabilities))


@pytest.mark.slow
def test_mirroring_flips_every_stream_and_the_flow_vectors(train):
    moving = max(range(len(train)), key=lambda i: train.samples[i][1])
    number, frame = train.samples[moving]
    crop = (3, 11)
    plain = train.clip(number, frame, crop=crop, mirror=False)
    mirrored = train.clip(number, frame, crop=crop, mirror=True)
    for key in plain:
        if key.startswith(("rgb_", "seg_", "target_")):
            torch.testing.assert_close(mirrored[key], _flip(plain[key]), rtol=0, atol=0)
    radius = train.arrays(number, "flow")["flow_radius"]
    for stream in clips.INPUT_STREAMS:
        vectors = _vectors_last(plain[f"flow_vectors_{stream}"])
        np.testing.assert_array_equal(_vectors_last(mirrored[f"flow_vectors_{stream}"]),
                                      mirror_flow(vectors))
        frames = slice(frame, frame + 1) if stream == "last" else slice(frame - 15, frame + 1)
        side = {"resized": 16, "cropped": 32, "last": 40}[stream]
        expected = flow_to_colour(mirror_flow(vectors), max_radius=radius[frames]).astype(
            np.float32) - train.statistics.flow_channel_means[side]
        np.testing.assert_allclose(mirrored[f"flow_{stream}"].numpy(),
                                   expected.transpose(3, 0, 1, 2), atol=1e-4)
    # the coded flow of mirrored vectors is not the mirror image of the coded flow
    difference = (mirrored["flow_cropped"] - _flip(plain["flow_cropped"])).abs()
    assert difference.max().item() > 20
    assert np.abs(_vectors_last(plain["flow_vectors_cropped"])[..., 0]).max() > 0.1


def test_augmentation_only_in_training_and_deterministic(world, train, module_cache):
    draws = [train.draw(i) for i in range(len(train))]
    assert {mirror for _, mirror in draws} == {True, False}
    assert train[5]["mirrored"] == draws[5][1]
    for key, value in train[5].items():
        again = train[5][key]
        assert torch.equal(value, again) if torch.is_tensor(value) else value == again
    train.set_epoch(1)
    assert [train.draw(i) for i in range(len(train))] != draws
    train.set_epoch(0)
    assert [train.draw(i) for i in range(len(train))] == draws
    for split in ("val", "test"):
        held_out = clips.ClipDataset(world, split, RGB_FLOW)
        assert len(held_out) > 0
        assert all(held_out.draw(i) == (SPEC.centre_crop, False) for i in range(len(held_out)))
        assert not held_out[0]["mirrored"] and held_out[0]["crop"].tolist() == [8, 8]


def test_crop_offsets_cover_the_whole_range_uniformly(train):
    """The training crop's offsets are drawn from [0, crop_range) on each axis (the original's
    [0, 144) at the paper's sizes): over 200 epochs of every sample, both extremes 0 and
    crop_range - 1 occur on each axis and nothing outside, and every offset's share is within
    a few standard deviations of uniform. A range starting at 1 (never the top or left edge)
    or stopping one short fails it."""
    r = RGB_FLOW.crop_range
    assert r == RGB_FLOW.precrop_size - RGB_FLOW.stream_size == 16
    offsets = []
    try:
        for epoch in range(200):
            train.set_epoch(epoch)
            offsets += [train.draw(i)[0] for i in range(len(train))]
    finally:
        train.set_epoch(0)
    offsets = np.array(offsets)  # (N, 2): y, x
    n = len(offsets)
    assert n >= 2000
    for axis in (0, 1):
        counts = np.bincount(offsets[:, axis], minlength=r)
        assert offsets[:, axis].min() == 0 and offsets[:, axis].max() == r - 1
        assert len(counts) == r  # nothing at r or beyond
        expected, sd = n / r, np.sqrt(n * (1 / r) * (1 - 1 / r))
        assert np.abs(counts - expected).max() < 5 * sd


def test_split_rules(world):
    dataset = data.open_dataset(world)
    assert clips.validation_frames(7500) == range(3500, 4000)
    assert clips.validation_frames(300) == range(140, 160)  # the central 500/7500 share
    assert clips.validation_frames(N_FRAMES) == range(28, 32)
    test = clips.split_samples(dataset, "test", SPEC)
    assert test == [(38, f) for f in Protocol().frames(N_FRAMES)]
    assert [f for _, f in test] == [15, 20, 25, 30, 35, 40, 45, 50, 55]
    val = clips.split_samples(dataset, "val", SPEC)
    assert val == [(2, f) for f in range(28, 32)]
    train = clips.split_samples(dataset, "train", SPEC)
    # windows start at frame 0 or later and never hold a validation frame
    assert train == [(2, f) for f in [*range(15, 28), *range(47, 60)]]
    for samples in (train, val, test):
        assert all(f - 15 >= 0 and f < N_FRAMES for _, f in samples)


def test_missing_ground_truth_is_never_sampled(world, tmp_path):
    root = tmp_path / "world"
    shutil.copytree(world, root)
    (root / data.MISSING_GT_FILE).write_text("2 20\n2 29\n38 25\n")
    dataset = data.open_dataset(root)
    train = clips.split_samples(dataset, "train", SPEC)
    val = clips.split_samples(dataset, "val", SPEC)
    test = clips.split_samples(dataset, "test", SPEC)
    assert (2, 20) not in train and (2, 19) in train and len(train) == 25
    assert val == [(2, 28), (2, 30), (2, 31)]
    assert [f for _, f in test] == [15, 20, 30, 35, 40, 45, 50, 55]


@pytest.mark.slow
def test_a_changed_size_flow_setting_or_input_gives_new_caches(world, tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    root = tmp_path / "world"
    shutil.copytree(world, root)
    dataset = data.open_dataset(root)
    built = {"rgb": "built", "flow": "built", "target": "built"}
    assert clips.build_caches(dataset, RGB_FLOW, [2]) == {2: built}
    assert clips.build_caches(dataset, RGB_FLOW, [2]) == {
        2: {"rgb": "reused", "flow": "reused", "target": "reused"}}
    base = clips.run_cache(dataset, 2, RGB_FLOW).entries
    # another stream size: the full-size and pre-crop arrays stay, the new size is built
    smaller = replace(RGB_FLOW, stream_size=8)
    entries = clips.run_cache(dataset, 2, smaller).entries
    assert entries["rgb"]["rgb40"].path == base["rgb"]["rgb40"].path
    assert "rgb8" in entries["rgb"] and "rgb16" not in entries["rgb"]
    assert clips.build_caches(dataset, smaller, [2]) == {2: built}
    # other flow parameters: new flow arrays, the rest reused
    farneback = replace(RGB_FLOW, flow=FlowParams(method="farneback"))
    entries = clips.run_cache(dataset, 2, farneback).entries
    assert entries["rgb"]["rgb16"].path == base["rgb"]["rgb16"].path
    assert entries["flow"]["flow_vectors16"].path != base["flow"]["flow_vectors16"].path
    assert clips.build_caches(dataset, farneback, [2]) == {
        2: {"rgb": "reused", "flow": "built", "target": "reused"}}
    a = np.load(base["flow"]["flow_vectors40"].path)
    b = np.load(entries["flow"]["flow_vectors40"].path)
    assert a.shape == b.shape and not np.array_equal(a, b)
    # the flow is estimated at the working resolution; another working scale: new flow arrays
    run = dataset.run(2)
    video = run.video(data.GARMIN_VIDEO)
    working = RGB_FLOW.working_size((video.height, video.width))
    assert working == (80, 142)  # 2 x 40 px on the tighter axis of the 108x192 roof
    expected = run_flow(run, (40, 40), frames=range(run.n_frames), working=working)
    expected[..., 0] *= video.width / 40
    expected[..., 1] *= video.height / 40
    np.testing.assert_array_equal(a, expected.astype(np.float16))
    roof = replace(RGB_FLOW, working_scale=0)
    assert roof.working_size((video.height, video.width)) == (video.height, video.width)
    entries = clips.run_cache(dataset, 2, roof).entries
    assert entries["rgb"]["rgb16"].path == base["rgb"]["rgb16"].path
    assert entries["flow"]["flow_vectors40"].path != base["flow"]["flow_vectors40"].path
    assert clips.build_caches(dataset, roof, [2]) == {
        2: {"rgb": "reused", "flow": "built", "target": "reused"}}
    c = np.load(entries["flow"]["flow_vectors40"].path)
    assert c.shape == a.shape and not np.array_equal(a, c)
    # the degraded segmentation of the caches follows the spec's working scale
    degraded = clips.default_segmentation(dataset, replace(SPEC, segmentation_source="degraded"))
    assert degraded.working_scale == RGB_FLOW.working_scale == 2
    with pytest.raises(ValueError, match="working_scale"):
        replace(RGB_FLOW, working_scale=-1)
    # another roof video (here: a new modification time): RGB and flow rebuilt, maps kept
    garmin = root / "02" / data.GARMIN_VIDEO
    os.utime(garmin, ns=(garmin.stat().st_atime_ns, garmin.stat().st_mtime_ns + 10**9))
    assert clips.build_caches(data.open_dataset(root), RGB_FLOW, [2]) == {
        2: {"rgb": "built", "flow": "built", "target": "reused"}}


_CRASH = """
import os, signal, sys
from dreyeve.preprocess import clips
from dreyeve.preprocess.clips import build
real, calls = build.run_flow, []
def dying(*args, **kwargs):
    calls.append(1)
    if len(calls) == 3:  # the third chunk of the flow: some of it is already on disk
        os.kill(os.getpid(), signal.SIGKILL)
    return real(*args, **kwargs)
build.run_flow = dying  # the flow of the cache builder
spec = clips.ClipSpec(full_size=40, precrop_size=32, stream_size=16, statistics_step=10,
                      modalities=("rgb", "flow"))
clips.build_caches(sys.argv[1], spec, [2], chunk_frames=8)
"""


@pytest.mark.slow
def test_an_interrupted_build_resumes_and_never_serves_a_partial_array(world, tmp_path,
                                                                       monkeypatch):
    crashed = tmp_path / "crashed"
    env = {**os.environ, "DREYEVE_DATA_DIR": str(crashed)}
    process = subprocess.run([sys.executable, "-c", textwrap.dedent(_CRASH), str(world)],
                             env=env, capture_output=True)
    assert process.returncode == -signal.SIGKILL, process.stderr.decode()
    monkeypatch.setattr(paths, "DATA_DIR", crashed)
    dataset = data.open_dataset(world)
    entries = clips.run_cache(dataset, 2, RGB_FLOW)
    assert entries.complete("rgb")  # finished before the crash
    assert not any(e.path.exists() for e in entries.entries["flow"].values())
    folder = entries.entries["flow"]["flow_radius"].path.parent
    leftovers = list(folder.glob(".*.tmp"))
    assert leftovers  # the crash left its temporary files, under names never read
    with pytest.raises(data.DatasetMissingError, match="not built"):
        clips.ClipDataset(world, "train", RGB_FLOW, build=False)
    assert clips.build_caches(dataset, RGB_FLOW, [2]) == {
        2: {"rgb": "reused", "flow": "built", "target": "built"}}
    assert not list(folder.glob(".*.tmp"))
    # a final file cut short (a copy interrupted, a full disk) is rebuilt, with a warning
    vectors = entries.entries["flow"]["flow_vectors32"].path
    size = vectors.stat().st_size
    with open(vectors, "r+b") as fh:
        fh.truncate(size // 2)
    with pytest.warns(UserWarning, match="cannot be read"):
        assert clips.build_caches(dataset, RGB_FLOW, [2])[2]["flow"] == "built"
    # what was resumed equals a build from scratch
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "fresh")
    clips.build_caches(dataset, RGB_FLOW, [2])
    fresh = clips.run_cache(dataset, 2, RGB_FLOW)
    monkeypatch.setattr(paths, "DATA_DIR", crashed)
    for modality in ("rgb", "flow", "target"):
        for name, entry in entries.entries[modality].items():
            np.testing.assert_array_equal(np.load(entry.path),
                                          np.load(fresh.entries[modality][name].path), name)


def test_two_workers_give_the_same_batches_as_none(train):
    def batches(workers: int) -> list[dict]:
        return list(DataLoader(train, batch_size=4, num_workers=workers))

    serial, parallel = batches(0), batches(2)
    assert len(serial) == len(parallel) == -(-len(train) // 4)
    for a, b in zip(serial, parallel, strict=True):
        assert a.keys() == b.keys()
        for key in a:
            assert torch.equal(a[key], b[key]), key
    assert serial[0]["rgb_cropped"].shape == (4, 3, 16, 16, 16)
    assert serial[0]["target_full"].shape == (4, 1, 40, 40)


# the segmentation modality last: it needs dreyeve.preprocess.segmentation's sources


def test_segmentation_shares_the_crop_and_mirror_of_the_other_modalities(train_all):
    s, p = SPEC.stream_size, SPEC.precrop_size
    index = next(i for i in range(len(train_all)) if train_all.draw(i)[1])  # a mirrored one
    (y, x), _ = train_all.draw(index)
    number, frame = train_all.samples[index]
    sample = train_all[index]
    assert sample["mirrored"] and sample["crop"].tolist() == [y, x]
    window = slice(frame - 15, frame + 1)
    seg = train_all.arrays(number, "seg")[f"seg{p}"][window, y:y + s, x:x + s, :]
    np.testing.assert_allclose(_flip(sample["seg_cropped"]).numpy(),
                               seg.transpose(3, 0, 1, 2) / 255.0, atol=1e-7)
    rgb = train_all.arrays(number, "rgb")[f"rgb{p}"][window, y:y + s, x:x + s, :]
    mean = train_all.statistics.mean_frames[p][y:y + s, x:x + s]
    np.testing.assert_allclose(_flip(sample["rgb_cropped"]).numpy(),
                               (rgb - mean).transpose(3, 0, 1, 2), atol=1e-4)
    plain = train_all.clip(number, frame, crop=(y, x), mirror=False)
    for key in ("seg_resized", "seg_cropped", "seg_last"):
        torch.testing.assert_close(sample[key], _flip(plain[key]), rtol=0, atol=0)


def test_segmentation_streams_are_the_source_probabilities(world, train_all):
    number, frame = train_all.samples[-1]
    sample = train_all.clip(number, frame, crop=SPEC.centre_crop, mirror=False)
    source = clips.default_segmentation(data.open_dataset(world), SPEC)
    truth = source.probabilities(number, range(frame - 15, frame + 1),
                                 (SPEC.full_size, SPEC.full_size))
    resized = np.stack([clips.resize_image(np.ascontiguousarray(t.transpose(1, 2, 0)), 16)
                        for t in truth])
    got = sample["seg_resized"].numpy().transpose(1, 2, 3, 0)
    assert np.abs(got - resized).max() <= 1 / 255 + 1e-6
    np.testing.assert_allclose(sample["seg_resized"].sum(0).numpy(), 1.0, atol=1e-5)
    assert sample["seg_last"].shape == (19, 1, SPEC.full_size, SPEC.full_size)
