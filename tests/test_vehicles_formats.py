"""The world's files round-trip, and bad files give errors naming the file and the line."""

from __future__ import annotations

import numpy as np
import pytest

from vehicles.meshes import KEYPOINT_NAMES, ModelSettings, make_models
from vehicles.scenes import formats
from vehicles.scenes.camera import look_at


@pytest.fixture(scope="module")
def model():
    return make_models(ModelSettings(per_family=1, seed=2))[1]


def _replace_line(path, lineno, text):
    lines = path.read_text().splitlines()
    lines[lineno - 1] = text
    path.write_text("\n".join(lines) + "\n")


def test_ply_round_trip(model, tmp_path):
    path = formats.write_ply(tmp_path / "m.ply", model)
    back = formats.read_ply(path)
    np.testing.assert_allclose(back["vertices"], model.vertices, atol=1e-8)
    np.testing.assert_array_equal(back["faces"], model.faces)
    np.testing.assert_array_equal(back["face_rgb"], model.face_colours())
    np.testing.assert_array_equal(back["face_part"], model.face_part)


def test_bad_ply_lines_are_named(model, tmp_path):
    path = formats.write_ply(tmp_path / "m.ply", model)
    lines = path.read_text().splitlines()
    header = lines.index("end_header") + 1
    _replace_line(path, header + 5, "1.0 nan-ish 2.0")
    with pytest.raises(formats.FormatError, match=rf"m\.ply:{header + 5}: vertex 4"):
        formats.read_ply(path)
    path = formats.write_ply(tmp_path / "m.ply", model)
    face_line = header + len(model.vertices) + 3
    _replace_line(path, face_line, f"3 0 1 {len(model.vertices)} 10 10 10 0")
    with pytest.raises(formats.FormatError, match=rf"m\.ply:{face_line}: face 2: vertex index"):
        formats.read_ply(path)
    path.write_text("\n".join(lines[: header + 10]) + "\n")
    with pytest.raises(formats.FormatError, match="the file ends after"):
        formats.read_ply(path)


def test_keypoint_yaml_round_trip_and_errors(model, tmp_path):
    path = formats.write_keypoints_yaml(tmp_path / "m.yaml", model)
    back = formats.read_keypoints_yaml(path)
    np.testing.assert_allclose(back["keypoints"], model.keypoints, atol=1e-8)
    assert back["family"] == model.family and back["model_id"] == model.model_id
    lines = path.read_text().splitlines()
    lineno = next(i for i, line in enumerate(lines, start=1) if "upper_left_rearwindow" in line)
    _replace_line(path, lineno, "  upper_left_rearwindow: [1.0, oops]")
    with pytest.raises(formats.FormatError,
                       match=rf"m\.yaml:{lineno}: keypoint upper_left_rearwindow"):
        formats.read_keypoints_yaml(path)
    _replace_line(path, lineno, "  upper_left_rearwindow: [1.0, [")
    with pytest.raises(formats.FormatError, match=r"m\.yaml:\d+: not valid YAML"):
        formats.read_keypoints_yaml(path)


def test_pose_views_round_trip_and_errors(tmp_path):
    rows = [{"image": f"images/{k:03d}.png", "mask": f"masks/{k:03d}.png", "model_id": k,
             "family_id": k % 3, "split": "train",
             "pose": look_at(np.array([10.0, k + 1.0, 1.5]), np.zeros(3)), "fx": 140.0,
             "fy": 140.0, "cx": 64.0, "cy": 64.0, "width": 128, "height": 128}
            for k in range(3)]
    path = formats.write_pose_views(tmp_path / "views.csv", rows)
    back = formats.read_pose_views(path)
    for a, b in zip(rows, back, strict=True):
        np.testing.assert_allclose(b["pose"], a["pose"], atol=1e-11)
        assert {k: b[k] for k in ("image", "model_id", "family_id", "fx", "width")} == \
            {k: a[k] for k in ("image", "model_id", "family_id", "fx", "width")}
    text = path.read_text().splitlines()
    fields = text[2].split(",")
    fields[5] = "2.0"  # pose_00: no longer a rotation
    _replace_line(path, 3, ",".join(fields))
    with pytest.raises(formats.FormatError, match=r"views\.csv:3: the pose is not a rigid"):
        formats.read_pose_views(path)
    _replace_line(path, 3, text[2].replace("140", "abc", 1))
    with pytest.raises(formats.FormatError, match=r"views\.csv:3: not a number"):
        formats.read_pose_views(path)
    _replace_line(path, 1, "image,mask")
    with pytest.raises(formats.FormatError, match=r"views\.csv:1: expected the header"):
        formats.read_pose_views(path)


def test_view_meta_round_trip_and_errors(tmp_path):
    kp = {KEYPOINT_NAMES[0]: (0.25, 0.75), KEYPOINT_NAMES[5]: (0.5, 0.5)}
    path = formats.write_view_meta(tmp_path / "a.yaml", kpoints_2d=kp, azimuth=30.0,
                                   elevation=10.0, distance=14.5, focal_px=300.0, cad_idx=7)
    back = formats.read_view_meta(path)
    assert back["kpoints_2d"] == kp
    assert (back["azimuth"], back["elevation"], back["cad_idx"]) == (30.0, 10.0, 7)
    lines = path.read_text().splitlines()
    lineno = next(i for i, line in enumerate(lines, start=1) if KEYPOINT_NAMES[5] in line)
    _replace_line(path, lineno, f"  {KEYPOINT_NAMES[5]}: [1.5, 0.5]")
    with pytest.raises(formats.FormatError, match=rf"a\.yaml:{lineno}: keypoint "
                       rf"{KEYPOINT_NAMES[5]}: expected \[u, v\] fractions"):
        formats.read_view_meta(path)
    _replace_line(path, lineno, "  hub_cap: [0.5, 0.5]")
    with pytest.raises(formats.FormatError, match=rf"a\.yaml:{lineno}: unknown keypoint"):
        formats.read_view_meta(path)
