"""Sec. 4.2's dashboard and bird's-eye pairs: the SVA list round-trips, bad lines are named,
the truth's distances, yaws, boxes and flags are consistent."""

from __future__ import annotations

import numpy as np
import pytest

from vehicles.meshes import ModelSettings
from vehicles.scenes.formats import FormatError
from vehicles.scenes.sva import SvaSettings, build_sva, read_sva, write_sva

SETTINGS = SvaSettings(models=ModelSettings(per_family=2, seed=1), runs=1, frames_per_run=3,
                       width=128, height=72, dash_focal_px=96.0)


def test_sva_list_round_trip_and_bad_lines(tmp_path):
    lines = [("a_f.jpg", "a_b.jpg", 7, 3, 20.367, 229.76, (0.535, 0.503, 0.618, 0.544),
              (0.549, 0.021, 0.679, 0.190))]
    path = write_sva(tmp_path / "sva.txt", lines * 2)
    table = read_sva(path)
    assert table.iloc[0]["entity_id"] == 7 and table.iloc[0]["yaw"] == pytest.approx(229.76)
    assert table.iloc[1]["birdeye_y_max"] == pytest.approx(0.19)
    good = path.read_text().splitlines()[0]
    for bad, message in ((good.replace("229.760", "400"), "yaw 400"),
                         (good.replace("0.618000", "0.400000"), "boxes must be"),
                         (good.replace(", 7,", ", seven,"), "not a number"),
                         (good.rsplit(",", 1)[0], "13 fields")):
        path.write_text(good + "\n" + bad + "\n")
        with pytest.raises(FormatError, match=rf"sva\.txt:2: {message}"):
            read_sva(path)


@pytest.fixture(scope="module")
def sva(tmp_path_factory):
    root = tmp_path_factory.mktemp("sva")
    return root, build_sva(SETTINGS, root)


@pytest.mark.slow
def test_truth_is_consistent_with_the_list(sva):
    root, truth = sva
    assert truth["distance"].between(5.0, 30.0).all()
    assert truth["yaw"].between(0.0, 360.0).all()
    listed = read_sva(root / "sva" / "sva_data.txt")
    assert len(listed) == int(truth["in_both"].sum()) > 0
    both = truth[truth["in_both"]].set_index("entity_id")
    for _, row in listed.iterrows():
        t = both.loc[row["entity_id"]]
        assert row["distance"] == pytest.approx(t["distance"], abs=1e-3)
        assert row["frontal_x_min"] == pytest.approx(t["frontal_x_min"], abs=1e-6)
        assert row["birdeye_y_max"] == pytest.approx(t["birdeye_y_max"], abs=1e-6)
    # ahead of the ego and farther: higher up in the bird's-eye frame (1 px = 40 m / 72 rows)
    centre_row = (both["birdeye_y_min"] + both["birdeye_y_max"]) / 2
    expected = (SETTINGS.bev_ahead - both["x"]) / (SETTINGS.bev_ahead + SETTINGS.bev_behind)
    assert (centre_row - expected).abs().max() < 0.06
    assert (truth["visibility"].between(0.0, 1.0)).all()
    assert (truth["occluded"] == (truth["visibility"] < SETTINGS.min_visibility)).all()
    frames = {(r, f) for r, f in zip(truth["run"], truth["frame"], strict=True)}
    for run, frame in frames:
        for view in ("f", "b"):
            assert (root / "sva" / "frames" / f"{run:03d}_{frame:04d}_{view}.jpg").is_file()
    assert np.isnan(truth.loc[~truth["in_both"], ["birdeye_x_min", "frontal_x_min"]]
                    .to_numpy()).any(axis=1).all()
