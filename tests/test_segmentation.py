"""Segmentation sources of the model inputs (dreyeve.preprocess.segmentation)."""

from __future__ import annotations

import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
from scipy import special

from dreyeve import data
from dreyeve.data import CITYSCAPES_CLASSES, TRUTH_DIR
from dreyeve.preprocess import segmentation as seg

sys.path.insert(0, os.path.dirname(__file__))
import segmentation_reference as reference  # noqa: E402 - beside this file

ID = {name: i for i, name in enumerate(CITYSCAPES_CLASSES)}
N_TRUTH_FRAMES = 8


def street_scene(rng: np.random.Generator, size: tuple[int, int] = (270, 480)) -> np.ndarray:
    """A driving-like (H, W) label map: sky, buildings and trees, a road to the vanishing point
    between sidewalks and terrain, a fence, a wall, vehicles, people, a rider, poles with signs
    and a traffic light, object sizes growing below the horizon."""
    h, w = size
    k = w / 480
    labels = np.full(size, ID["sky"], np.uint8)
    horizon = int(h * rng.uniform(0.38, 0.45))
    vx = int(w * rng.uniform(0.4, 0.6))
    x = 0
    while x < w:
        width = int(rng.integers(w // 12, w // 5))
        top = int(rng.integers(h // 12, horizon - 5))
        cls = ID["building"] if rng.random() < 0.6 else ID["vegetation"]
        cv2.rectangle(labels, (x, top), (x + width, horizon + 5), cls, -1)
        x += width
    labels[horizon:] = ID["terrain"]
    cv2.fillPoly(labels, [np.array([[vx - 4, horizon], [vx + 4, horizon], [w, int(h * 0.75)],
                                    [w, h], [0, h], [0, int(h * 0.75)]])], ID["sidewalk"])
    cv2.fillPoly(labels, [np.array([[vx - 2, horizon], [vx + 2, horizon], [int(w * 0.92), h],
                                    [int(w * 0.08), h]])], ID["road"])
    cv2.fillPoly(labels, [np.array([[0, int(h * 0.55)], [vx - 30, horizon - 3],
                                    [vx - 30, horizon + 2], [0, int(h * 0.7)]])], ID["fence"])
    cv2.rectangle(labels, (int(w * 0.85), horizon - 20), (w, horizon + 10), ID["wall"], -1)
    vehicles = {"car": (5, 90, 0.7), "truck": (1, 110, 0.9), "bus": (1, 130, 0.8),
                "motorcycle": (1, 25, 1.2), "bicycle": (1, 22, 1.1)}
    for cls, (count, width, aspect) in vehicles.items():
        for _ in range(count):
            y = int(rng.uniform(horizon + 8, h - 10))
            s = (y - horizon) / (h - horizon)
            cw = int(s * width * k) + 3
            ch = int(cw * aspect) + 2
            cx = int(vx + rng.uniform(-0.8, 0.8) * s * w * 0.4)
            cv2.rectangle(labels, (cx - cw // 2, y - ch), (cx + cw // 2, y), ID[cls], -1)
    for cls, count in (("person", 4), ("rider", 1)):
        for _ in range(count):
            y = int(rng.uniform(horizon + 5, h - 5))
            s = (y - horizon) / (h - horizon)
            pw, ph = int(s * 14 * k) + 2, int(s * 45 * k) + 4
            cx = int(np.clip(vx + rng.choice([-1, 1]) * (0.2 + s * 0.55) * w, 0, w - 1))
            cv2.rectangle(labels, (cx - pw // 2, y - ph), (cx + pw // 2, y), ID[cls], -1)
    for i in range(4):
        y = int(rng.uniform(horizon + 10, h - 20))
        s = (y - horizon) / (h - horizon)
        cx = int(np.clip(vx + (1 if i % 2 else -1) * (0.15 + s * 0.5) * w, 2, w - 3))
        pw, ph = max(2, int(s * 6 * k)), int((s * 140 + 20) * k)
        cv2.rectangle(labels, (cx - pw // 2, y - ph), (cx + pw // 2, y), ID["pole"], -1)
        sw = int((s * 20 + 4) * k)
        cls = "traffic light" if i == 0 else "traffic sign"
        cv2.rectangle(labels, (cx - sw // 2, y - ph - sw), (cx + sw // 2, y - ph), ID[cls], -1)
    return labels


@pytest.fixture
def world(release):
    """The fixture release with a hand-written truth folder: run 01 holds 8 frames of street
    scene labels at 90x160. Returns (root, truth labels)."""
    rng = np.random.default_rng(7)
    labels = np.stack([street_scene(rng, (90, 160)) for _ in range(N_TRUTH_FRAMES)])
    folder = release / TRUTH_DIR / "01"
    folder.mkdir(parents=True)
    np.savez_compressed(folder / "labels.npz", labels=labels)
    return release, labels


def _only(**settings) -> seg.Degradation:
    """Settings with every degradation off except those given (boundaries hard and fixed)."""
    off = dict(boundary_shift_px=0.0, boundary_softness_px=1e-3, min_object_px=0.0,
               confusion_rate=0.0, smoothing=0.0)
    return seg.Degradation(**{**off, **settings})


def _write_npz(path, array):
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, array)


# ------------------------------------------------------------------------------------------
# every source


def _sources(root, tmp_path):
    """One source of each kind on the world fixture (files and model with content of their
    own)."""
    rng = np.random.default_rng(3)
    folder = tmp_path / "maps"
    for frame in (0, 2):
        logits = rng.normal(size=(19, 30, 40)).astype(np.float32)
        _write_npz(seg.probability_file_path(folder, 1, frame), logits)
    yield seg.segmentation_source("oracle", root)
    yield seg.segmentation_source("degraded", root, seed=1)
    yield seg.segmentation_source("files", root, directory=folder)
    yield seg.segmentation_source(
        "model", segmenter=lambda rgb: np.repeat(rgb[None, ..., 0], 19, axis=0) / 64.0)


def test_every_source_gives_normalised_probabilities_at_the_asked_size(world, tmp_path):
    root, _ = world
    run = data.open_dataset(root).run(1)
    kinds = []
    for source in _sources(root, tmp_path):
        assert isinstance(source, seg.ProbabilitySource)
        for size in ((45, 80), (112, 112)):
            prob = source.probabilities(run, [0, 2], size)
            assert prob.shape == (2, 19, *size) and prob.dtype == np.float32, source.name
            assert (prob >= 0).all()
            np.testing.assert_allclose(prob.sum(axis=1), 1.0, atol=1e-5)
            labels = source.labels(run, [0, 2], size)
            assert labels.shape == (2, *size) and labels.dtype == np.uint8
        assert isinstance(source.version, str) and source.version.startswith(source.name)
        kinds.append(source.name)
    assert kinds == list(seg.SOURCE_KINDS)


def test_oracle_is_the_truth(world):
    root, truth_labels = world
    oracle = seg.segmentation_source("oracle", root)
    prob = oracle.probabilities(1, range(N_TRUTH_FRAMES), truth_labels.shape[1:])
    np.testing.assert_array_equal(prob.argmax(axis=1), truth_labels)
    assert set(np.unique(prob)) == {0.0, 1.0}  # one-hot at the truth's own size
    small = oracle.labels(1, [3, 5], (45, 80))
    for got, frame in zip(small, (3, 5), strict=True):
        expected = cv2.resize(truth_labels[frame], (80, 45), interpolation=cv2.INTER_NEAREST)
        np.testing.assert_array_equal(got, expected)
    assert oracle.version == seg.segmentation_source("oracle", root).version
    with pytest.raises(data.DatasetFormatError, match="frames \\[8\\].*holds 8 frames"):
        oracle.labels(1, [8], (45, 80))
    with pytest.raises(data.DatasetMissingError, match="02.*labels.npz"):
        oracle.labels(2, [0], (45, 80))


def test_probabilities_are_resized_per_class_and_renormalised():
    labels = np.zeros((4, 4), np.uint8)
    labels[:, 2:] = ID["car"]
    big = seg.resize_probabilities(seg.one_hot(labels), (8, 8))
    np.testing.assert_allclose(big.sum(axis=0), 1.0, atol=1e-6)
    assert 0 < big[ID["car"], 0, 3] < 1  # bilinear: soft across the boundary when enlarging
    small = seg.resize_probabilities(seg.one_hot(labels), (2, 2))
    np.testing.assert_allclose(small[ID["car"]], [[0, 1], [0, 1]])  # area averaging
    assert seg.resize_probabilities(seg.one_hot(labels), (4, 4)).tolist() == \
        seg.one_hot(labels).tolist()


# ------------------------------------------------------------------------------------------
# the degradation


def test_degraded_is_deterministic_per_seed_and_per_frame(world):
    root, _ = world
    first = seg.segmentation_source("degraded", root, seed=5)
    again = seg.segmentation_source("degraded", root, seed=5)
    other = seg.segmentation_source("degraded", root, seed=6)
    a = first.probabilities(1, [1, 4], (90, 160))
    np.testing.assert_array_equal(a, again.probabilities(1, [1, 4], (90, 160)))
    np.testing.assert_array_equal(a[1], first.probabilities(1, [4], (90, 160))[0])
    assert not np.array_equal(a, other.probabilities(1, [1, 4], (90, 160)))
    assert first.version == again.version != other.version
    by_settings = seg.segmentation_source("degraded", root, settings=seg.Degradation(seed=5))
    assert by_settings.version == first.version


@pytest.mark.slow
def test_degraded_miou_is_that_of_a_real_network():
    rng = np.random.default_rng(0)
    truth_labels = np.stack([street_scene(rng) for _ in range(6)])

    def miou_at(settings):
        pred = np.stack([seg.degrade(t, settings, run=1, frame=7 * f).argmax(axis=0)
                         for f, t in enumerate(truth_labels)])
        return seg.miou(pred, truth_labels)

    value, per_class = miou_at(seg.Degradation())
    print(f"degraded mIoU on street scenes: {value:.3f}")
    assert 0.5 <= value <= 0.7
    assert per_class["road"] > 0.8 and per_class["sky"] > 0.9  # big classes suffer little
    assert per_class["pole"] < per_class["road"] and per_class["rider"] < per_class["car"]
    assert miou_at(seg.Degradation(strength=0.0))[0] == 1.0
    assert miou_at(seg.Degradation(strength=2.0))[0] < value


@pytest.mark.parametrize("size, settings", [
    ((270, 480), seg.Degradation()),
    ((90, 160), seg.Degradation(seed=3, strength=2.0)),
    ((135, 240), seg.Degradation(seed=1, strength=0.5, smoothing=0.0)),
])
def test_degraded_matches_the_reference_to_float32_rounding(size, settings):
    """The fast degradation (components reused, thresholds per component, only the three
    named classes of each pixel computed) against the one dense pass per step it replaced."""
    rng = np.random.default_rng(11)
    for frame in (0, 13, 26):
        labels = street_scene(rng, size)
        fast = seg.degrade(labels, settings, run=4, frame=frame)
        slow = reference.degrade(labels, settings, run=4, frame=frame)
        assert fast.shape == slow.shape and fast.dtype == slow.dtype == np.float32
        np.testing.assert_allclose(fast, slow, rtol=0, atol=2e-6)
        margin = np.diff(np.sort(slow, axis=0)[-2:], axis=0)[0]
        clear = margin > 1e-5
        np.testing.assert_array_equal(fast.argmax(axis=0)[clear], slow.argmax(axis=0)[clear])
        for out_size in ((64, 64), (32, 32), (size[0] // 3, size[1] // 2)):
            np.testing.assert_allclose(seg.resize_probabilities(fast, out_size),
                                       reference.resize_probabilities(slow, out_size),
                                       rtol=0, atol=2e-6)


def test_the_sources_resize_as_the_reference(world):
    """The degraded source (its maps resized by rows, then columns) and the oracle (its shares
    counted from the labels, no one-hot maps made): the reference's dense maps resized, to
    float32 rounding, at every size."""
    root, labels = world
    degraded = seg.segmentation_source("degraded", root, seed=2)
    oracle = seg.segmentation_source("oracle", root)
    frames = [0, 3, 7]
    for size in ((32, 32), (90, 160), (45, 100), (120, 200), (90, 40)):
        dense = [reference.resize_probabilities(reference.degrade(
            labels[f], degraded.settings, run=1, frame=f), size) for f in frames]
        np.testing.assert_allclose(degraded.probabilities(1, frames, size), np.stack(dense),
                                   rtol=0, atol=2e-6)
        dense = [reference.resize_probabilities(reference.one_hot(labels[f]), size)
                 for f in frames]
        np.testing.assert_allclose(oracle.probabilities(1, frames, size), np.stack(dense),
                                   rtol=0, atol=2e-6)


def test_area_weights_are_opencvs():
    for n_in, n_out in ((270, 64), (480, 64), (10, 3), (7, 7), (100, 1)):
        targets, weights = seg.area_weights(n_in, n_out)
        matrix = np.zeros((n_out, n_in))
        for slot in (0, 1):
            np.add.at(matrix, (targets[:, slot], np.arange(n_in)), weights[:, slot])
        np.testing.assert_allclose(matrix.sum(axis=1), 1.0)
        image = np.random.default_rng(n_in).random((n_in, 3)).astype(np.float32)
        np.testing.assert_allclose(matrix @ image, cv2.resize(image, (3, n_out),
                                                               interpolation=cv2.INTER_AREA),
                                   rtol=0, atol=1e-6)


def test_the_pieces_match_the_reference():
    rng = np.random.default_rng(5)
    labels = street_scene(rng)
    np.testing.assert_array_equal(seg.component_areas(labels),
                                  reference.component_areas(labels))
    for area in (0.0, 40.0, 400.0):
        np.testing.assert_array_equal(seg.absorb_small_objects(labels, area),
                                      reference.absorb_small_objects(labels, area))
    distance, neighbour = seg.boundary_neighbours(labels)
    distance_ref, neighbour_ref = reference.boundary_neighbours(labels)
    np.testing.assert_array_equal(distance, distance_ref)
    np.testing.assert_array_equal(neighbour, neighbour_ref)
    assert neighbour.dtype == neighbour_ref.dtype == np.int64
    fields = [seg.smooth_field(labels.shape, 35.0, (0, 1, k, 0)) for k in (1, 2)]
    rate = rng.uniform(0, 0.3, labels.shape)
    for ours, theirs in zip(seg.confused_partner(labels, *fields, rate),
                            reference.confused_partner(labels, *fields, rate), strict=True):
        np.testing.assert_array_equal(ours, theirs)


def test_oracle_probabilities_are_the_one_hot_truth_resized():
    rng = np.random.default_rng(2)
    labels = street_scene(rng)
    for size in ((64, 64), (270, 480), (300, 500), (45, 480)):
        np.testing.assert_allclose(seg.one_hot_resized(labels, size),
                                   reference.resize_probabilities(reference.one_hot(labels),
                                                                  size), rtol=0, atol=2e-6)
    np.testing.assert_array_equal(seg.one_hot_resized(labels, labels.shape),
                                  reference.one_hot(labels))


def test_small_objects_are_absorbed_by_their_surroundings():
    labels = np.full((270, 480), ID["road"], np.uint8)
    labels[:60] = ID["sky"]
    labels[100:105, 200:205] = ID["car"]  # 25 px: missed
    labels[150:200, 300:360] = ID["car"]  # 3000 px: kept
    labels[58:62, 50:54] = ID["person"]  # 16 px on the sky / road border: the majority wins
    prob = seg.degrade(labels, _only(min_object_px=40.0))
    out = prob.argmax(axis=0)
    assert (out[100:105, 200:205] == ID["road"]).all()
    assert (out[150:200, 300:360] == ID["car"]).all()
    assert not (out == ID["person"]).any()
    changed = out != labels
    assert changed.sum() == 25 + 16
    assert set(np.unique(prob)) == {0.0, 1.0}
    # the same objects at twice the resolution are four times larger: the threshold scales
    doubled = cv2.resize(labels, (960, 540), interpolation=cv2.INTER_NEAREST)
    out2 = seg.degrade(doubled, _only(min_object_px=40.0)).argmax(axis=0)
    assert (out2[200:210, 400:410] == ID["road"]).all()


def test_boundaries_move_and_are_soft():
    labels = np.full((270, 480), ID["building"], np.uint8)
    labels[:, 240:] = ID["sky"]
    settings = _only(boundary_shift_px=3.0, boundary_softness_px=1.5)
    prob = seg.degrade(labels, settings, run=2, frame=10)
    out = prob.argmax(axis=0)
    changed = out != labels
    columns = np.flatnonzero(changed.any(axis=0))
    assert changed.sum() > 200
    assert columns.min() >= 240 - 15 and columns.max() < 240 + 15  # only near the boundary
    assert changed[:, :240].any() and changed[:, 240:].any()  # into both classes
    assert (prob[:, :, 239:241].max(axis=0) < 0.99).mean() > 0.9  # soft across the boundary
    np.testing.assert_array_equal(prob[:, :, :200].max(axis=0), 1.0)  # one-hot away from it
    assert set(np.unique(out)) == {ID["building"], ID["sky"]}
    still = seg.degrade(labels, _only(boundary_softness_px=1.5))  # soft but not moved
    np.testing.assert_array_equal(still.argmax(axis=0), labels)
    assert still[:, :, 239:241].max(axis=0).max() < 0.9


def test_confusions_swap_plausible_pairs_only():
    labels = np.full((270, 480), ID["road"], np.uint8)
    labels[:100] = ID["sky"]
    for x in range(20, 460, 40):  # a row of cars, each 25x30 px
        labels[150:175, x:x + 30] = ID["car"]
    settings = _only(confusion_rate=0.5, confusion_area_px=1e6)
    out = seg.degrade(labels, settings, run=1, frame=0).argmax(axis=0)
    car, road, sky = (labels == ID[c] for c in ("car", "road", "sky"))
    assert (out[car] == ID["truck"]).any() and (out[car] == ID["car"]).any()
    assert (out[road] == ID["sidewalk"]).any()
    assert set(np.unique(out[car])) <= {ID["car"], ID["truck"]}
    assert set(np.unique(out[road])) <= {ID["road"], ID["sidewalk"]}
    assert (out[sky] == ID["sky"]).all()  # sky has no partner
    share = (out[road | car] != labels[road | car]).mean()
    assert 0.2 < share < 0.8
    pairs = {frozenset((ID[a], ID[b])) for a, b in seg.CONFUSION_PAIRS}
    assert frozenset((ID["car"], ID["truck"])) in pairs
    # large regions lose proportionally fewer pixels than small ones
    out = seg.degrade(labels, _only(confusion_rate=0.5), run=1, frame=0).argmax(axis=0)
    assert (out[road] != ID["road"]).mean() < 0.05


def test_degradation_changes_smoothly_over_time():
    labels = street_scene(np.random.default_rng(1))

    def agreement(f1, f2):
        a = seg.degrade(labels, run=3, frame=f1).argmax(axis=0)
        b = seg.degrade(labels, run=3, frame=f2).argmax(axis=0)
        return (a == b).mean()

    assert agreement(30, 31) > agreement(30, 80) + 0.01


def test_miou_and_confusion_on_hand_computed_labels():
    truth_labels = np.array([[0, 0, 1, 1], [0, 0, 1, 255]], np.uint8)
    pred = np.array([[0, 1, 1, 1], [0, 0, 2, 0]], np.uint8)
    confusion = seg.confusion_matrix(pred, truth_labels)
    assert confusion.shape == (19, 19) and confusion.to_numpy().sum() == 7  # 255 is ignored
    assert list(confusion.index) == list(confusion.columns) == list(CITYSCAPES_CLASSES)
    assert confusion.loc["road", "road"] == 3 and confusion.loc["road", "sidewalk"] == 1
    assert confusion.loc["sidewalk", "sidewalk"] == 2
    assert confusion.loc["sidewalk", "building"] == 1
    value, per_class = seg.miou(pred, truth_labels)
    assert per_class["road"] == pytest.approx(3 / 4)
    assert per_class["sidewalk"] == pytest.approx(2 / 4)
    assert per_class["building"] == 0.0 and np.isnan(per_class["sky"])
    assert value == pytest.approx((3 / 4 + 2 / 4 + 0) / 3)
    with pytest.raises(ValueError, match="shape"):
        seg.miou(pred[:, :3], truth_labels)


# ------------------------------------------------------------------------------------------
# files


def test_files_read_both_layouts_and_reject_a_wrong_shape(release, tmp_path):
    rng = np.random.default_rng(0)
    probs = special.softmax(rng.normal(size=(19, 27, 48)), axis=0)
    folder = release / seg.SEGMENTATION_DIR
    _write_npz(seg.probability_file_path(folder, 1, 0), probs.astype(np.float16))
    _write_npz(seg.probability_file_path(folder, 1, 1), probs[None].astype(np.float32))
    source = seg.segmentation_source("files", release)  # default folder ROOT/segmentation
    got = source.probabilities(1, [0, 1], (27, 48))
    np.testing.assert_allclose(got[0], probs, atol=2e-3)  # float16 storage
    np.testing.assert_allclose(got[1], probs, atol=1e-6)
    np.testing.assert_array_equal(source.labels(1, [1], (27, 48))[0], probs.argmax(axis=0))

    logits = rng.normal(size=(19, 27, 48)).astype(np.float32)
    _write_npz(seg.probability_file_path(folder, 1, 2), logits)
    np.testing.assert_allclose(source.probabilities(1, [2], (27, 48))[0],
                               special.softmax(logits, axis=0), atol=1e-6)

    bad = seg.probability_file_path(folder, 1, 3)
    _write_npz(bad, np.zeros((18, 27, 48), np.float32))
    with pytest.raises(data.DatasetFormatError, match=f"{bad}.*found \\(18, 27, 48\\)"):
        source.probabilities(1, [3], (27, 48))
    missing = seg.probability_file_path(folder, 1, 4)
    with pytest.raises(data.DatasetMissingError, match=str(missing)):
        source.probabilities(1, [4], (27, 48))
    nan = seg.probability_file_path(folder, 1, 5)
    _write_npz(nan, np.full((19, 2, 2), np.nan, np.float32))
    with pytest.raises(data.DatasetFormatError, match=f"{nan}.*NaN"):
        source.probabilities(1, [5], (2, 2))
    truncated = seg.probability_file_path(folder, 1, 7)
    truncated.write_bytes(seg.probability_file_path(folder, 1, 2).read_bytes()[:500])
    with pytest.raises(data.DatasetFormatError, match=f"{truncated}: not a numpy .npz"):
        source.probabilities(1, [7], (27, 48))
    negative = seg.probability_file_path(folder, 1, 6)
    _write_npz(negative, logits)
    forced = seg.segmentation_source("files", release, scores="probabilities")
    with pytest.raises(data.DatasetFormatError, match=f"{negative}.*negative"):
        forced.probabilities(1, [6], (27, 48))


def test_saved_probabilities_read_back_and_change_the_version(tmp_path):
    probs = seg.one_hot(np.arange(12, dtype=np.uint8).reshape(3, 4) % 19)
    path = seg.save_probabilities(tmp_path, 3, 17, probs)
    assert path == tmp_path / "03" / "000017.npz"
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]
    source = seg.FileSource(tmp_path)
    np.testing.assert_array_equal(source.probabilities(3, [17], (3, 4))[0], probs)
    before = source.version
    assert seg.FileSource(tmp_path).version == before
    seg.save_probabilities(tmp_path, 3, 17, probs[::-1].copy())
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert seg.FileSource(tmp_path).version != before


def test_the_analysis_reads_the_same_files(tmp_path):
    from dreyeve.analysis import segmentation as analysis_segmentation

    probs = special.softmax(np.random.default_rng(2).normal(size=(1, 19, 6, 8)), axis=1)
    path = seg.probability_file_path(tmp_path, 9, 5)
    _write_npz(path, probs.astype(np.float16))
    assert analysis_segmentation.probability_map_path(tmp_path, 9, 5) == path
    np.testing.assert_array_equal(analysis_segmentation.load_probability_map(path),
                                  seg.read_probability_file(path).argmax(axis=0))


# ------------------------------------------------------------------------------------------
# model


def test_model_callable_runs_on_the_roof_frames(release):
    run = data.open_dataset(release).run(1)
    seen = []

    def segmenter(rgb):
        seen.append(rgb.copy())
        scores = np.zeros((19, rgb.shape[0] // 2, rgb.shape[1] // 2), np.float32)
        scores[ID["road"]] = rgb[::2, ::2, 0] / 32.0
        scores[ID["sky"]] = rgb[::2, ::2, 2] / 32.0
        return scores

    source = seg.segmentation_source("model", segmenter=segmenter)
    prob = source.probabilities(run, [4, 9], (45, 80))
    for got, rgb, frame in zip(prob, list(seen), (4, 9), strict=True):
        np.testing.assert_array_equal(rgb, run.garmin_frame(frame))
        np.testing.assert_allclose(got, special.softmax(segmenter(rgb), axis=0), atol=1e-5)

    def already_probabilities(rgb):
        return seg.one_hot(np.where(rgb[..., 0] > 128, ID["car"], ID["road"]).astype(np.uint8))

    source = seg.segmentation_source("model", segmenter=already_probabilities, input_size=(45, 80))
    prob = source.probabilities(run, [4], (45, 80))[0]
    np.testing.assert_array_equal(prob, already_probabilities(run.garmin_frame(4, (45, 80))))
    assert "already_probabilities" in source.version

    wrong = seg.segmentation_source("model", segmenter=lambda rgb: np.zeros((3, 4, 4)))
    with pytest.raises(ValueError, match="frame 2 of run 01.*\\(3, 4, 4\\)"):
        wrong.probabilities(run, [2], (4, 4))
    with pytest.raises(TypeError, match="dreyeve.data.Run"):
        source.probabilities(1, [0], (45, 80))


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # torch.jit is deprecated in torch 2.x
def test_model_torch_modules(release, tmp_path):
    torch = pytest.importorskip("torch")
    torch.manual_seed(0)
    network = torch.nn.Sequential(torch.nn.Conv2d(3, 19, 1), torch.nn.AvgPool2d(2)).eval()
    scripted = tmp_path / "segmenter.pt"
    torch.jit.save(torch.jit.script(network), str(scripted))
    exported = tmp_path / "segmenter.pt2"
    torch.export.save(torch.export.export(network, (torch.zeros(1, 3, 90, 160),)), str(exported))
    run = data.open_dataset(release).run(38)
    expected = []
    for frame in (0, 3):
        x = torch.from_numpy(run.garmin_frame(frame)).permute(2, 0, 1)[None].float() / 255
        with torch.no_grad():
            expected.append(torch.softmax(network(x), dim=1)[0].numpy())
    versions = []
    for segmenter in (scripted, exported, network):
        source = seg.segmentation_source("model", segmenter=segmenter, device="cpu")
        prob = source.probabilities(run, [0, 3], (45, 80))
        np.testing.assert_allclose(prob, np.stack(expected), atol=1e-5)
        versions.append(source.version)
    assert len(set(versions)) == 3
    assert seg.segmentation_source("model", segmenter=scripted).version == versions[0]
    with torch.no_grad():
        network[0].bias += 1.0
    assert seg.segmentation_source("model", segmenter=network).version != versions[2]


# ------------------------------------------------------------------------------------------
# missing sources and light imports


def test_missing_sources_say_what_to_provide(release, tmp_path):
    with pytest.raises(data.DatasetMissingError) as oracle:
        seg.segmentation_source("oracle", release)  # the fixture release has no truth
    message = str(oracle.value)
    assert str(release / TRUTH_DIR) in message and "'files'" in message and "'model'" in message
    with pytest.raises(data.DatasetMissingError, match="_truth"):
        seg.segmentation_source("degraded", release)
    with pytest.raises(data.DatasetMissingError,
                       match=f"{release / 'segmentation'}: segmentation folder not found"):
        seg.segmentation_source("files", release)
    with pytest.raises(data.DatasetMissingError, match=str(tmp_path / "nowhere")):
        seg.segmentation_source("files", directory=tmp_path / "nowhere")
    with pytest.raises(TypeError, match="segmenter="):
        seg.segmentation_source("model")
    with pytest.raises(FileNotFoundError, match="missing.pt"):
        seg.segmentation_source("model", segmenter=tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="oracle, degraded, files, model"):
        seg.segmentation_source("dilation10", release)
    with pytest.raises(ValueError, match="needs dataset_root"):
        seg.segmentation_source("oracle")


def test_scores_are_read_as_probabilities_or_logits():
    probs = special.softmax(np.random.default_rng(4).normal(size=(19, 3, 3)), axis=0)
    np.testing.assert_allclose(seg.scores_to_probabilities(probs), probs, atol=1e-6)
    np.testing.assert_allclose(seg.scores_to_probabilities(probs, "logits"),
                               special.softmax(probs, axis=0), atol=1e-6)
    halved = probs * 0.5  # in [0, 1] but summing to 0.5: read as logits
    np.testing.assert_allclose(seg.scores_to_probabilities(halved),
                               special.softmax(halved, axis=0), atol=1e-6)
    np.testing.assert_allclose(seg.scores_to_probabilities(halved, "probabilities"), probs,
                               atol=1e-6)
    with pytest.raises(ValueError, match="scores mode"):
        seg.scores_to_probabilities(probs, "softmax")


@pytest.mark.slow
@pytest.mark.parametrize("module", ["dreyeve.preprocess.segmentation",
                                    "dreyeve.analysis.segmentation"])
def test_importing_the_sources_does_not_load_torch(module):
    code = f"import {module}, sys; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_degraded_works_at_the_clip_sizes_working_resolution(world):
    """``working_scale``: the truth shrunk by nearest neighbour (at the output pixels' centres)
    to the working resolution of the asked size, degraded there, then resized; the roof's resolution when the asked size
    needs it; its own version; alike the roof-resolution path's maps, not equal."""
    from dreyeve.preprocess.working import working_size

    root, truth_labels = world  # 90x160 truth
    roof = seg.segmentation_source("degraded", root, seed=2)
    small = seg.segmentation_source("degraded", root, seed=2, working_scale=2)
    assert roof.working_scale == 0 and small.working_scale == 2
    assert len({roof.version, small.version}) == 2
    size = (16, 16)
    working = working_size(truth_labels.shape[1:], size, 2)
    assert working == (32, 57)
    got = small.probabilities(1, [3, 5], size)
    for i, frame in enumerate((3, 5)):
        shrunk = seg.sample_labels(truth_labels[frame], working)
        expected = seg.resize_probabilities(
            seg.degrade(shrunk, seg.Degradation(seed=2), run=1, frame=frame), size)
        np.testing.assert_array_equal(got[i], expected)
    before = roof.probabilities(1, list(range(N_TRUTH_FRAMES)), size)
    after = small.probabilities(1, list(range(N_TRUTH_FRAMES)), size)
    assert not np.array_equal(before, after)
    assert (before.argmax(axis=1) == after.argmax(axis=1)).mean() > 0.85
    # a size the working resolution would exceed the truth for: the roof's path exactly
    np.testing.assert_array_equal(small.probabilities(1, [2], (60, 100)),
                                  roof.probabilities(1, [2], (60, 100)))
    with pytest.raises(ValueError, match="working_scale"):
        seg.segmentation_source("degraded", root, working_scale=-1)


def test_labels_are_sampled_at_the_output_pixels_centres():
    labels = np.arange(6 * 9, dtype=np.uint8).reshape(6, 9)
    # 6 -> 2 rows: centres at source rows 1.5 and 4.5 -> 1 and 4; 9 -> 3 columns: 1, 4, 7
    np.testing.assert_array_equal(seg.sample_labels(labels, (2, 3)), labels[np.ix_([1, 4],
                                                                                   [1, 4, 7])])
    assert seg.sample_labels(labels, (6, 9)) is labels


@pytest.mark.slow
def test_quality_against_truth_is_cached_by_the_source_s_version(_pristine_tiny_world,
                                                                 tmp_path, monkeypatch):
    from conftest import tiny_world_with_private_data

    with tiny_world_with_private_data(_pristine_tiny_world, tmp_path) as world:
        ds = world["dataset"]
        degraded = seg.segmentation_source("degraded", ds.root, seed=1)
        value, per_class, confusion, frames = seg.quality_against_truth(ds, degraded, step=10)
        assert frames == 8 and confusion.to_numpy().sum() > 0  # 2 runs x 4 frames
        predicted = np.concatenate([degraded.labels(n, range(0, 40, 10), (h, w)) for n in ds.runs
                                    for h, w in [(ds.run(n).video(data.GARMIN_VIDEO).height,
                                                  ds.run(n).video(data.GARMIN_VIDEO).width)]])
        oracle = seg.segmentation_source("oracle", ds.root)
        true = np.concatenate([oracle.labels(n, range(0, 40, 10), predicted.shape[1:])
                               for n in ds.runs])
        direct, _ = seg.miou(predicted, true)
        assert value == pytest.approx(direct)
        calls = []
        real = type(degraded).labels
        monkeypatch.setattr(type(degraded), "labels",
                            lambda self, *a, **k: calls.append(1) or real(self, *a, **k))
        again = seg.quality_against_truth(ds, degraded, step=10)
        assert calls == [] and again[0] == value and again[3] == frames
        assert again[2].equals(confusion) and confusion.columns.name == "predicted"
        other = seg.segmentation_source("degraded", ds.root, seed=2)  # another version
        seg.quality_against_truth(ds, other, step=10)
        assert calls  # measured, not served
