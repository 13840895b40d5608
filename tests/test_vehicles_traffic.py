"""Sec. 4.1's traffic cameras: the MOT truth round-trips, bad lines are named, the fleet is seen
at every location and distractors at one, and truth boxes agree with the projected meshes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from vehicles.meshes import FAMILIES, ModelSettings
from vehicles.meshes.world import make_model
from vehicles.scenes.camera import Intrinsics, project
from vehicles.scenes.formats import FormatError
from vehicles.scenes.traffic import (
    TrafficSettings,
    build_traffic,
    camera_poses,
    identities,
    read_mot,
    schedule,
    write_mot,
)

SETTINGS = TrafficSettings(models=ModelSettings(per_family=2, seed=1), locations=2,
                           cameras_per_location=1, fleet=2, distractors_per_location=1,
                           frames=3, width=128, height=72, focal_px=104.0)


def test_mot_round_trip_and_bad_lines(tmp_path):
    rows = [(1, 3, 10, 20, 30, 15, 1, 1, 1.0), (1, 4, 50, 22, 12, 8, 1, 1, 0.5),
            (2, 3, 12, 20, 30, 15, 1, 1, 0.9)]
    path = write_mot(tmp_path / "gt.txt", rows)
    table = read_mot(path)
    assert table[["frame", "id", "left", "width"]].values.tolist() == [[1, 3, 10, 30],
                                                                       [1, 4, 50, 12],
                                                                       [2, 3, 12, 30]]
    assert table["visibility"].tolist() == pytest.approx([1.0, 0.5, 0.9])
    text = path.read_text().splitlines()
    for bad, message in (("2,3,12,20,30", "2: 5 fields"), ("2,3,12,20,-1,15,1,1,1", "2: box"),
                         ("0,3,12,20,30,15,1,1,1", "2: frame must be"),
                         ("1,3,12,20,30,15,1,1,1", "2: frame 1, id 3 already on line 1"),
                         ("2,x,12,20,30,15", "2: not a number")):
        path.write_text("\n".join([text[0], bad, text[2]]) + "\n")
        with pytest.raises(FormatError, match=rf"gt\.txt:{message}"):
            read_mot(path)
    path.write_text("3,7,1,2,3,4\n")  # six fields: conf, class, visibility default
    assert read_mot(path).iloc[0]["visibility"] == 1.0


def test_schedule_sends_the_fleet_everywhere_and_distractors_once():
    ids = identities(SETTINGS)
    crossings = schedule(SETTINGS, ids)
    fleet = set(ids.loc[ids["fleet"], "id"])
    for ident in ids["id"]:
        where = {c.location for c in crossings if c.identity == ident}
        assert where == (set(range(SETTINGS.locations)) if ident in fleet else where)
        assert len(where) == (SETTINGS.locations if ident in fleet else 1)


@pytest.fixture(scope="module")
def traffic(tmp_path_factory):
    root = tmp_path_factory.mktemp("traffic")
    return root, build_traffic(SETTINGS, root)


@pytest.mark.slow
def test_sequences_in_the_mot_layout_with_the_truth_apart(traffic):
    root, table = traffic
    fleet = table[table["fleet"]]
    assert (fleet["locations_seen"] == "1 2").all()
    assert set(table.loc[~table["fleet"], "locations_seen"]) <= {"1", "2"}
    for seq in ("L1_C1", "L2_C1"):
        info = (root / "traffic" / seq / "seqinfo.ini").read_text()
        assert "frameRate=10" in info and "imWidth=128" in info
        assert len(list((root / "traffic" / seq / "img1").glob("*.jpg"))) == SETTINGS.frames
        roi = cv2.imread(str(root / "traffic" / seq / "roi.png"), cv2.IMREAD_GRAYSCALE)
        assert 0.05 < (roi > 0).mean() < 0.95
        assert not (root / "traffic" / seq / "gt").exists()  # the truth lives in _truth/
        assert len(read_mot(root / "_truth" / "traffic" / seq / "gt" / "gt.txt")) > 0


def test_truth_boxes_lie_within_the_projected_meshes(traffic):
    root, table = traffic
    gt = read_mot(root / "_truth" / "traffic" / "L1_C1" / "gt" / "gt.txt")
    ids = identities(SETTINGS).set_index("id")
    crossings = {c.identity: c for c in schedule(SETTINGS, identities(SETTINGS))
                 if c.location == 0}
    pose = camera_poses(SETTINGS, 0)[0]
    intr = Intrinsics.centred(SETTINGS.width, SETTINGS.height, SETTINGS.focal_px)
    checked = 0
    models = {i: make_model(SETTINGS.models, FAMILIES[m // 2], m % 2)
              for i, m in ids["model_id"].items()}
    for _, row in gt.iterrows():
        c = crossings[row["id"]]
        model = models[row["id"]]
        flip = 1.0 if c.direction > 0 else -1.0
        world = model.vertices * [flip, flip, 1.0] + [c.x_at((row["frame"] - 1) / SETTINGS.fps),
                                                       c.lane_y, 0.0]
        uv, _ = project(world, pose, intr)
        lo = np.clip(np.floor(uv.min(axis=0)), 0, [intr.width - 1, intr.height - 1]) + 1
        hi = np.clip(np.floor(uv.max(axis=0)), 0, [intr.width - 1, intr.height - 1]) + 1
        left, top = row["left"], row["top"]
        right, bottom = left + row["width"] - 1, top + row["height"] - 1
        assert lo[0] - 1 <= left and right <= hi[0] + 1 and lo[1] - 1 <= top and \
            bottom <= hi[1] + 1
        if row["visibility"] == 1.0:  # unoccluded: the box is the projection's box
            assert abs(left - lo[0]) <= 1 and abs(right - hi[0]) <= 1
            checked += 1
    assert checked > 0
