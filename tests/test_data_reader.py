"""The reader against a release written by an independent writer (dreyeve.fixture), and its
errors on every kind of malformed input."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from dreyeve import data
from dreyeve.data import fixture

from conftest import SPEC


def open_(root: Path) -> data.Dataset:
    return data.open_dataset(root)


# ------------------------------------------------------------------------------------------
# reading a well-formed release


def test_runs_design_and_counts(release):
    ds = open_(release)
    assert ds.runs == [1, 2, 38]
    assert len(ds.design) == 74  # the design file lists the whole release
    run = ds.run(38)
    assert (run.design.time_of_day, run.design.weather, run.design.landscape,
            run.design.driver, run.design.split) == ("Night", "Sunny", "Downtown", "D8", "test")
    assert ds.run(1).design.split == "train"
    assert run.n_frames == SPEC.n_frames
    assert run.n_etg_frames == round(SPEC.n_frames * 30 / 25)
    assert run.video(data.SALIENCY_VIDEO).n_frames == SPEC.n_frames


def test_speed_course_and_gaze_match_what_was_written(release, tmp_path):
    written = fixture.write_run(tmp_path / "38", 38, SPEC)  # same seed: same content
    run = open_(release).run(38)
    speed = run.speed_course()
    assert list(speed.columns) == ["frame", "speed_kmh", "course_deg", "lat", "lon"]
    assert len(speed) == SPEC.n_frames
    np.testing.assert_array_equal(speed["frame"], np.arange(SPEC.n_frames))
    np.testing.assert_allclose(speed["speed_kmh"], written["speed"], atol=1e-3)
    np.testing.assert_allclose(speed["course_deg"], written["course"], atol=1e-3)
    has_gps = speed["lat"].notna().to_numpy()
    np.testing.assert_array_equal(np.flatnonzero(has_gps), np.arange(0, SPEC.n_frames, 25))
    assert speed["lon"].notna().sum() == has_gps.sum()

    gaze = run.gaze()
    assert list(gaze.columns) == ["frame_etg", "frame_gar", "x", "y", "event"]
    assert len(gaze) == written["n_samples"] == SPEC.n_frames * 60 // 25
    np.testing.assert_array_equal(gaze["frame_gar"], written["frame_gar"])
    np.testing.assert_array_equal(gaze["frame_etg"], written["frame_etg"])
    np.testing.assert_allclose(gaze["x"], written["gaze_x"], atol=0.01)  # NaN == NaN here
    assert gaze["x"].isna().sum() == np.isnan(written["gaze_x"]).sum() > 0
    assert set(gaze["event"]) <= set(data.GAZE_EVENTS)


def test_subsequences_are_one_based_in_the_file_and_zero_based_here(release):
    ds = open_(release)
    table = ds.subsequences()
    expected = fixture.subsequence_rows(SPEC)
    assert [tuple(r) for r in table.itertuples(index=False)] == expected
    first_file_line = (release / data.SUBSEQUENCES_FILE).read_text().splitlines()[0].split("\t")
    assert int(first_file_line[1]) == table["start"].iloc[0] + 1
    run_rows = ds.run(2).subsequences()
    assert set(run_rows["run"]) == {2}
    zero_based = data.open_dataset(release, subsequence_base=0).subsequences()
    np.testing.assert_array_equal(zero_based["start"], table["start"] + 1)


def test_missing_gt_and_identity(release):
    ds = open_(release)
    missing = ds.missing_gt()
    assert missing.to_dict("list") == {"run": [1], "frame": [0]}
    ident = ds.identity()
    assert ident["runs"] == 3 and len(ident["sha256"]) == 16
    (release / data.SUBSEQUENCES_FILE).write_text("1\t1\t5\tk\n")
    assert data.open_dataset(release).identity()["sha256"] != ident["sha256"]


def test_exact_seeking_in_every_video(release):
    run = open_(release).run(2)
    order = [37, 3, 49, 0, 25, 24, 26, 12, 48]  # jumps forward and back, mid-video
    for i in order:
        assert fixture.decode_frame_index(run.garmin_frame(i)) == i
        assert fixture.decode_frame_index(run.saliency_frame(i)) == i
    for i in (59, 1, 33, 33, 34):
        assert fixture.decode_frame_index(run.etg_frame(i)) == i
    assert fixture.decode_frame_index(run.garmin_frame(-1)) == SPEC.n_frames - 1


def test_frame_types_sizes_and_iteration(release):
    run = open_(release).run(1)
    frame = run.garmin_frame(10)
    assert frame.dtype == np.uint8 and frame.shape == (*SPEC.garmin_size, 3)
    fmap = run.saliency_frame(10)
    assert fmap.ndim == 2 and fmap.dtype == np.uint8 and fmap.max() > 200
    assert run.garmin_frame(10, size=(45, 80)).shape == (45, 80, 3)
    assert run.saliency_frame(10, size=(180, 320)).shape == (180, 320)
    indices = [i for i, f in run.garmin_frames(5, 20, 3)]
    assert indices == list(range(5, 20, 3))
    decoded = [fixture.decode_frame_index(f) for _, f in run.garmin_frames(5, 20, 3)]
    assert decoded == indices
    assert [fixture.decode_frame_index(f) for _, f in run.saliency_frames(40)] == list(range(40, 50))
    # RGB order: the fixture's gaze disc is (250, 250, 40) in RGB
    disc = (frame[..., 0] > 200) & (frame[..., 1] > 200) & (frame[..., 2] < 120)
    assert disc.sum() > 10
    assert run.etg_index_for_garmin(25) == 30  # 25 roof frames = 1 s = 30 glasses frames


def test_mean_frame_read_or_computed(release):
    run = open_(release).run(1)
    stored = run.mean_frame()
    assert stored.shape == (*SPEC.garmin_size, 3) and stored.dtype == np.uint8
    (run.path / data.MEAN_FRAME_FILE).unlink()
    computed = run.mean_frame()  # from every 25th frame
    assert computed.shape == stored.shape
    assert run.mean_gt().ndim == 2


def test_dataset_root_from_environment(release, monkeypatch):
    monkeypatch.setenv(data.ROOT_ENV_VAR, str(release))
    assert data.open_dataset().runs == [1, 2, 38]
    assert data.open_dataset("").root == release
    monkeypatch.delenv(data.ROOT_ENV_VAR)
    with pytest.raises(data.DatasetMissingError, match="DREYEVE_ROOT"):
        data.open_dataset()


# ------------------------------------------------------------------------------------------
# malformed input: every error names the file and, for text files, the line


def replace_line(path: Path, lineno: int, text: str) -> None:
    lines = path.read_text().splitlines()
    lines[lineno - 1] = text
    path.write_text("\n".join(lines) + "\n")


def expect_format_error(call, path: Path, line: int | None):
    with pytest.raises(data.DatasetFormatError) as info:
        call()
    message = str(info.value)
    assert str(path) in message
    assert info.value.path == path
    if line is not None:
        assert info.value.line == line
        assert re.search(rf"line {line}\b", message)
    return message


def test_missing_root_folder_and_files(release, tmp_path):
    with pytest.raises(data.DatasetMissingError, match=re.escape(str(tmp_path / "nope"))):
        data.open_dataset(tmp_path / "nope")
    ds = open_(release)
    with pytest.raises(data.DatasetMissingError, match=re.escape(str(release / "05"))):
        ds.run(5)
    gaze_file = release / "01" / data.GAZE_FILE
    gaze_file.unlink()
    with pytest.raises(data.DatasetMissingError, match=re.escape(str(gaze_file))):
        ds.run(1).gaze()
    video = release / "02" / data.ETG_VIDEO
    video.unlink()
    with pytest.raises(data.DatasetMissingError, match=re.escape(str(video))):
        ds.run(2).etg_frame(0)
    (release / data.DESIGN_FILE).unlink()
    with pytest.raises(data.DatasetMissingError, match=re.escape(str(release / data.DESIGN_FILE))):
        data.open_dataset(release)


def test_gaze_wrong_column_count(release):
    path = release / "01" / data.GAZE_FILE
    replace_line(path, 7, "3 1 10.0 20.0 Fixation")
    message = expect_format_error(lambda: open_(release).run(1).gaze(), path, 7)
    assert "6" in message and "found 5" in message


def test_gaze_non_numeric_field(release):
    path = release / "01" / data.GAZE_FILE
    replace_line(path, 4, "1 0 12.5 abc Fixation 17")
    message = expect_format_error(lambda: open_(release).run(1).gaze(), path, 4)
    assert "'abc'" in message


def test_gaze_unknown_event(release):
    path = release / "38" / data.GAZE_FILE
    replace_line(path, 10, "4 3 12.5 14.0 Wink 17")
    message = expect_format_error(lambda: open_(release).run(38).gaze(), path, 10)
    assert "Wink" in message


def test_gaze_accepts_nan_and_all_event_types(release):
    path = release / "38" / data.GAZE_FILE
    replace_line(path, 2, "0 0 NaN NaN - 0")
    replace_line(path, 3, "0 0 nan nan Blink 1")
    gaze = open_(release).run(38).gaze()
    assert gaze["x"].iloc[:2].isna().all() and list(gaze["event"].iloc[:2]) == ["-", "Blink"]


def test_speed_wrong_column_count_and_non_numeric(release):
    path = release / "02" / data.SPEED_FILE
    replace_line(path, 3, "2\t40.0")
    expect_format_error(lambda: open_(release).run(2).speed_course(), path, 3)
    replace_line(path, 3, "2\tfast\t90.0\t\t")
    message = expect_format_error(lambda: open_(release).run(2).speed_course(), path, 3)
    assert "'fast'" in message


def test_speed_frames_must_be_consecutive_header_optional(release):
    path = release / "02" / data.SPEED_FILE
    original = path.read_text()
    path.write_text("frame\tspeed\tcourse\tlat\tlon\n" + original)
    assert len(open_(release).run(2).speed_course()) == SPEC.n_frames
    path.write_text(original)
    replace_line(path, 5, "7\t40.0\t90.0\t\t")
    expect_format_error(lambda: open_(release).run(2).speed_course(), path, 5)


def test_subsequences_errors(release):
    path = release / data.SUBSEQUENCES_FILE
    replace_line(path, 2, "1\t30\t35")
    expect_format_error(lambda: open_(release).subsequences(), path, 2)
    replace_line(path, 2, "1\tthirty\t35\tk")
    expect_format_error(lambda: open_(release).subsequences(), path, 2)
    replace_line(path, 2, "1\t30\t35\tx")
    message = expect_format_error(lambda: open_(release).subsequences(), path, 2)
    assert "'x'" in message
    replace_line(path, 2, "1\t0\t35\tk")  # frame 0 does not exist in a 1-based file
    expect_format_error(lambda: open_(release).subsequences(), path, 2)


def test_design_errors(release):
    path = release / data.DESIGN_FILE
    replace_line(path, 3, "03\tEvening\tSnowy\tHighway\tD3\ttraining_set")
    message = expect_format_error(lambda: open_(release), path, 3)
    assert "Snowy" in message
    replace_line(path, 3, "03\tEvening\tSunny\tHighway")
    expect_format_error(lambda: open_(release), path, 3)
    replace_line(path, 3, "03\tEvening\tSunny\tHighway\tD9\ttraining_set")
    expect_format_error(lambda: open_(release), path, 3)
    replace_line(path, 3, "x3\tEvening\tSunny\tHighway\tD3\ttraining_set")
    expect_format_error(lambda: open_(release), path, 3)
    # extra columns are ignored, as the reference asks
    replace_line(path, 3, "03\tEvening\tSunny\tHighway\tD3\ttraining_set\textra")
    assert open_(release).design[3].landscape == "Highway"


def test_run_missing_from_design(release):
    path = release / data.DESIGN_FILE
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("38\t")]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(data.DatasetFormatError, match="run 38 is not listed"):
        open_(release).run(38).design  # noqa: B018


def test_video_with_fewer_frames_than_asked(release):
    run = open_(release).run(1)
    path = release / "01" / data.GARMIN_VIDEO
    message = expect_format_error(lambda: run.garmin_frame(SPEC.n_frames), path, None)
    assert f"has {SPEC.n_frames} frames" in message
    with pytest.raises(data.DatasetFormatError, match=re.escape(str(path))):
        list(run.garmin_frames(40, SPEC.n_frames + 5))


def test_truncated_video_is_reported(release):
    path = release / "01" / data.GARMIN_VIDEO
    blob = path.read_bytes()
    path.write_bytes(blob[: len(blob) // 2])  # header still promises all frames
    run = open_(release).run(1)
    try:
        n = run.n_frames
    except data.DatasetFormatError as exc:  # unreadable header: also named
        assert str(path) in str(exc)
        return
    with pytest.raises(data.DatasetFormatError, match=re.escape(str(path))):
        for i in range(n):
            run.garmin_frame(i)
