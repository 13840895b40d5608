"""The reader against a release written by an independent writer (dreyeve.fixture), and its
errors on every kind of malformed input."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from dreyeve import data
from dreyeve.data import fixture, reader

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
    zero_based = data.read_subsequences(release / data.SUBSEQUENCES_FILE, base=0)
    np.testing.assert_array_equal(zero_based["start"], table["start"] + 1)
    # Read 0-based, the fixture's last range (ending on the run's last frame) ends past the video.
    last = len(expected)
    expect_format_error(lambda: data.open_dataset(release, subsequence_base=0).subsequences(),
                        release / data.SUBSEQUENCES_FILE, last)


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


def test_design_must_list_every_run_of_the_release(release):
    path = release / data.DESIGN_FILE
    original = path.read_text()
    lines = [ln for ln in original.splitlines() if not ln.startswith("38\t")]
    path.write_text("\n".join(lines) + "\n")
    message = expect_format_error(lambda: open_(release), path, None)
    assert "not listed: 38" in message
    # two rows joined on one line: the second would pass as "extra columns" but its run is lost
    path.write_text(original.replace("\n02\t", "\t02\t", 1))
    assert "not listed: 2" in expect_format_error(lambda: open_(release), path, None)
    path.write_text(original + "75\tMorning\tSunny\tHighway\tD1\ttest_set\n")
    assert "run 75" in expect_format_error(lambda: open_(release), path, 75)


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


# ------------------------------------------------------------------------------------------
# the stricter reader: one test per class of defect


def test_gaze_header_must_name_the_columns(release):
    path = release / "01" / data.GAZE_FILE
    replace_line(path, 1, "frame_gar frame_etg X Y event_type code")  # swapped: read by name
    message = expect_format_error(lambda: open_(release).run(1).gaze(), path, 1)
    assert "frame_etg frame_gar X Y event_type code" in message
    replace_line(path, 1, "a b c d e f")
    expect_format_error(lambda: open_(release).run(1).gaze(), path, 1)
    replace_line(path, 1, "frame_etg  frame_gar\tX Y event_type code  ")  # blanks do not matter
    assert len(open_(release).run(1).gaze()) == SPEC.n_frames * 60 // 25


def test_gaze_frames_must_lie_inside_the_videos(release):
    path = release / "02" / data.GAZE_FILE
    n_etg = round(SPEC.n_frames * 30 / 25)
    replace_line(path, 9, f"3 {SPEC.n_frames} 10.0 20.0 Fixation 0")  # one past the roof video
    message = expect_format_error(lambda: open_(release).run(2).gaze(), path, 9)
    assert data.GARMIN_VIDEO in message and f"frame_gar {SPEC.n_frames}" in message
    assert len(data.read_gaze(path)) == SPEC.n_frames * 60 // 25  # the parser cannot know
    replace_line(path, 9, f"{SPEC.n_frames - 1} 3 10.0 20.0 Fixation 0")
    replace_line(path, 2, "")  # a blank line does not shift the line reported
    replace_line(path, 30, f"{n_etg} 12 10.0 20.0 Fixation 0")
    message = expect_format_error(lambda: open_(release).run(2).gaze(), path, 30)
    assert data.ETG_VIDEO in message
    replace_line(path, 30, f"{n_etg - 1} {SPEC.n_frames - 1} 10.0 20.0 Fixation 0")
    assert open_(release).run(2).gaze()["frame_etg"].max() == n_etg - 1


@pytest.mark.parametrize("value", ["inf", "-inf", "Infinity", "1e999"])
def test_gaze_infinite_coordinates_rejected(release, value):
    path = release / "38" / data.GAZE_FILE
    replace_line(path, 5, f"1 0 {value} 20.0 Fixation 17")
    expect_format_error(lambda: open_(release).run(38).gaze(), path, 5)
    replace_line(path, 5, f"1 0 20.0 {value} Fixation 17")
    expect_format_error(lambda: open_(release).run(38).gaze(), path, 5)


def test_speed_file_needs_one_row_per_roof_frame(release):
    path = release / "01" / data.SPEED_FILE
    original = path.read_text()
    lines = original.splitlines()
    path.write_text("\n".join(lines[:-1]) + "\n")
    assert len(data.read_speed_course(path)) == SPEC.n_frames - 1  # the parser cannot know
    message = expect_format_error(lambda: open_(release).run(1).speed_course(), path, None)
    assert f"{SPEC.n_frames - 1} rows" in message and data.GARMIN_VIDEO in message
    path.write_text(original + f"{SPEC.n_frames}\t40.0\t90.0\t\t\n")
    expect_format_error(lambda: open_(release).run(1).speed_course(), path, SPEC.n_frames + 1)
    path.write_text("frame\tspeed\tcourse\tlat\tlon\n" + original + f"{SPEC.n_frames}\t4\t9\n")
    expect_format_error(lambda: open_(release).run(1).speed_course(), path, SPEC.n_frames + 2)


@pytest.mark.parametrize("speed, course", [
    ("NaN", "90.0"), ("", "90.0"), ("40.0", "nan"), ("40.0", ""), ("inf", "90.0"),
    ("-0.5", "90.0"), (f"{reader.MAX_PLAUSIBLE_SPEED_KMH + 0.1:.1f}", "90.0"),
    ("40.0", "360.0"), ("40.0", "-0.1"), ("40.0", "1e999"),
])
def test_speed_and_course_must_be_finite_and_plausible(release, speed, course):
    path = release / "02" / data.SPEED_FILE
    replace_line(path, 4, f"3\t{speed}\t{course}\t\t")
    expect_format_error(lambda: open_(release).run(2).speed_course(), path, 4)


def test_speed_limits_and_empty_or_nan_positions_accepted(release):
    path = release / "02" / data.SPEED_FILE
    replace_line(path, 4, "3\t0\t0\tNaN\tnan")  # standing still, heading north, no fix
    replace_line(path, 5, f"4\t{reader.MAX_PLAUSIBLE_SPEED_KMH:g}\t359.99\t\t")
    table = open_(release).run(2).speed_course()
    assert table.loc[3, ["speed_kmh", "course_deg"]].tolist() == [0.0, 0.0]
    assert table.loc[3, ["lat", "lon"]].isna().all()
    assert table.loc[4, "speed_kmh"] == reader.MAX_PLAUSIBLE_SPEED_KMH
    replace_line(path, 6, "5\t40.0\t90.0\t91.0\t10.9")  # latitude beyond the pole
    expect_format_error(lambda: open_(release).run(2).speed_course(), path, 6)
    replace_line(path, 6, "5\t40.0\t90.0\t44.6\t")  # a fix has both coordinates
    expect_format_error(lambda: open_(release).run(2).speed_course(), path, 6)


def test_a_damaged_first_speed_row_is_not_taken_for_a_header(release):
    path = release / "02" / data.SPEED_FILE
    first = path.read_text().splitlines()[0].split("\t")
    replace_line(path, 1, "\t".join(["x" + first[0], *first[1:]]))
    expect_format_error(lambda: data.read_speed_course(path), path, 1)
    replace_line(path, 1, "#frame\tspeed_kmh\tcourse\tlat\tlon")  # names: a header
    assert data.read_speed_course(path).attrs["file_frame_base"] == 1


def test_subsequence_ranges_must_end_inside_present_runs(release):
    path = release / data.SUBSEQUENCES_FILE
    replace_line(path, 3, f"2\t40\t{SPEC.n_frames + 1}\tk")  # 1-based: one past the last frame
    message = expect_format_error(lambda: open_(release).subsequences(), path, 3)
    assert "run 2" in message
    expect_format_error(lambda: open_(release).run(2).subsequences(), path, 3)
    replace_line(path, 3, f"2\t40\t{SPEC.n_frames}\tk")  # the last frame itself
    assert open_(release).run(2).subsequences()["end"].max() == SPEC.n_frames - 1
    # run 5 has no folder here: its ranges cannot be checked and are kept
    replace_line(path, 3, "5\t40\t7000\tk")
    assert 5 in set(open_(release).subsequences()["run"])
    replace_line(path, 3, "75\t40\t45\tk")  # not a run of the release
    expect_format_error(lambda: open_(release).subsequences(), path, 3)


def test_overlapping_subsequences_are_kept_and_counted_once(release):
    """Accepted on purpose: the reference gives no rule against overlaps (an error range ``e``
    may lie inside an annotated stretch), and every count takes a frame once."""
    path = release / data.SUBSEQUENCES_FILE
    path.write_text("1\t10\t20\tk\n1\t15\t30\tk\n1\t18\t19\te\n1\t10\t20\tk\n")
    ds = open_(release)
    rows = ds.run(1).subsequences()
    assert len(rows) == 4
    counts = data.annotated_frame_counts(ds.subsequences(), {1: ds.run(1).n_frames})
    assert counts.loc[1, "k"] == 21 and counts.loc[1, "annotated"] == 21  # frames 9..29


def test_missing_gt_frames_must_exist(release):
    path = release / data.MISSING_GT_FILE
    path.write_text(f"1\t0\n2\t{SPEC.n_frames}\n")
    expect_format_error(lambda: open_(release).missing_gt(), path, 2)
    path.write_text("1\t-1\n")
    expect_format_error(lambda: open_(release).missing_gt(), path, 1)


@pytest.mark.parametrize("bad", ["2.7", "NaN", "inf", "1e1", "1_0", "\u0663", "True", "0x2"])
def test_fractional_or_nan_frame_numbers_rejected_in_every_file(release, bad):
    gaze, speed = release / "01" / data.GAZE_FILE, release / "01" / data.SPEED_FILE
    sub, missing = release / data.SUBSEQUENCES_FILE, release / data.MISSING_GT_FILE
    replace_line(gaze, 3, f"1 {bad} 10.0 20.0 Fixation 0")
    expect_format_error(lambda: data.read_gaze(gaze), gaze, 3)
    replace_line(gaze, 3, f"{bad} 0 10.0 20.0 Fixation 0")
    expect_format_error(lambda: data.read_gaze(gaze), gaze, 3)
    replace_line(speed, 3, f"{bad}\t40.0\t90.0\t\t")
    expect_format_error(lambda: data.read_speed_course(speed), speed, 3)
    replace_line(sub, 1, f"1\t{bad}\t30\tk")
    expect_format_error(lambda: data.read_subsequences(sub), sub, 1)
    replace_line(sub, 1, f"{bad}\t10\t30\tk")
    expect_format_error(lambda: data.read_subsequences(sub), sub, 1)
    missing.write_text(f"1\t{bad}\n")
    expect_format_error(lambda: data.read_missing_gt(missing), missing, 1)
    design = release / data.DESIGN_FILE
    replace_line(design, 4, f"{bad}\tEvening\tSunny\tHighway\tD3\ttraining_set")
    expect_format_error(lambda: data.read_design(design), design, 4)


def test_integral_decimal_frame_numbers_keep_their_value(release):
    """Documented: ``7.0`` is read as 7 (the same value), unlike ``2.7`` or ``1e1``."""
    gaze = release / "01" / data.GAZE_FILE
    replace_line(gaze, 3, "1.0 0.00 10.0 20.0 Fixation 0")
    table = data.read_gaze(gaze)
    assert (table.loc[1, "frame_etg"], table.loc[1, "frame_gar"]) == (1, 0)


def test_frame_indices_of_the_api_must_be_integers(release):
    run = open_(release).run(1)
    roof = release / "01" / data.GARMIN_VIDEO
    for bad in (2.7, 3.0, np.float64(3), float("nan"), True, np.bool_(True), "3"):
        expect_format_error(lambda bad=bad: run.garmin_frame(bad), roof, None)
        expect_format_error(lambda bad=bad: run.etg_index_for_garmin(bad), roof, None)
    for bad in (2.7, float("nan"), True):
        etg = release / "01" / data.ETG_VIDEO
        expect_format_error(lambda bad=bad: run.etg_frame(bad), etg, None)
        expect_format_error(lambda bad=bad: run.saliency_frame(bad),
                            release / "01" / data.SALIENCY_VIDEO, None)
    assert fixture.decode_frame_index(run.garmin_frame(np.int64(7))) == 7
    with pytest.raises(TypeError, match="run number 1.5"):
        open_(release).run(1.5)


@pytest.mark.parametrize("start, stop, step", [
    (-1, 5, 1), (10, 5, 1), (0, 10, 0), (0, 10, -1), (0, 10, 1.5), (2.5, 10, 1),
    (0, 10.0, 1), (0, SPEC.n_frames + 1, 1), (True, 5, 1),
])
def test_frame_ranges_are_checked_before_reading(release, start, stop, step):
    run = open_(release).run(38)
    roof = release / "38" / data.GARMIN_VIDEO
    expect_format_error(lambda: run.garmin_frames(start, stop, step), roof, None)  # no next()
    expect_format_error(lambda: run.saliency_frames(start, stop, step),
                        release / "38" / data.SALIENCY_VIDEO, None)


def test_empty_frame_range_is_allowed(release):
    run = open_(release).run(38)
    assert list(run.garmin_frames(5, 5)) == []
    assert list(run.garmin_frames(SPEC.n_frames)) == []


def _frame_chunk(path: Path, index: int) -> tuple[int, int]:
    """(offset, size) of the data of frame ``index``'s chunk, found by scanning the movi list
    by hand (independently of the reader's container code)."""
    blob = path.read_bytes()
    pos = blob.find(b"movi") + 4
    seen = 0
    while True:
        size = int.from_bytes(blob[pos + 4:pos + 8], "little")
        if blob[pos:pos + 4] == b"00dc":
            if seen == index:
                return pos + 8, size
            seen += 1
        pos += 8 + size + (size & 1)


def test_video_cut_inside_a_frame_is_an_error_not_data(release):
    import cv2

    path = release / "02" / data.GARMIN_VIDEO
    offset, size = _frame_chunk(path, 30)
    path.write_bytes(path.read_bytes()[:offset + size // 2])
    # OpenCV alone decodes the half frame (ffmpeg conceals the rest and only warns on stderr)
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    cap.set(cv2.CAP_PROP_POS_FRAMES, 30)
    assert cap.read()[0]
    cap.release()
    run = open_(release).run(2)
    assert fixture.decode_frame_index(run.garmin_frame(29)) == 29
    message = expect_format_error(lambda: run.garmin_frame(30), path, None)
    assert "frame 30 is cut short" in message and f"of the {SPEC.n_frames}" in message
    assert "frame 31 is missing" in expect_format_error(lambda: run.garmin_frame(31), path, None)
    with pytest.raises(data.DatasetFormatError, match="frame 30 is cut short"):
        list(run.garmin_frames(25))


def test_mjpeg_frame_without_end_of_image_marker_is_an_error(release):
    path = release / "38" / data.SALIENCY_VIDEO
    offset, size = _frame_chunk(path, 12)
    blob = bytearray(path.read_bytes())
    assert blob[offset + size - 2:offset + size] == b"\xff\xd9"
    blob[offset + size - 2:offset + size] = b"\x12\x34"
    path.write_bytes(bytes(blob))
    run = open_(release).run(38)
    assert fixture.decode_frame_index(run.saliency_frame(11)) == 11
    message = expect_format_error(lambda: run.saliency_frame(12), path, None)
    assert "frame 12 is not a whole JPEG image" in message


def test_container_index_of_other_codecs_and_writers(tmp_path):
    """The chunk check reads any AVI (here ffmpeg's muxer, MPEG-4 part 2); only Motion JPEG
    frames are also checked for their JPEG markers."""
    import cv2

    path = tmp_path / "mpeg4.avi"
    writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"FMP4"), 25,
                             (64, 48))
    if not writer.isOpened():
        pytest.skip("no MPEG-4 encoder in this OpenCV build")
    for i in range(6):
        writer.write(np.full((48, 64, 3), 40 * i, np.uint8))
    writer.release()
    chunks = reader.index_avi_frames(path)
    assert chunks is not None and chunks.codec.upper() in ("FMP4", "XVID", "DIVX", "MP4V")
    assert len(chunks.offsets) == chunks.declared_frames == 6 and not chunks.cut_short
    video = data.VideoReader(path)
    assert video.read(5).shape == (48, 64, 3)
    offset, size = int(chunks.offsets[3]), int(chunks.sizes[3])
    path.write_bytes(path.read_bytes()[:offset + size - 1])
    video = data.VideoReader(path)
    assert video.read(2).shape == (48, 64, 3)
    expect_format_error(lambda: video.read(3), path, None)
    not_avi = tmp_path / "x.mp4"
    not_avi.write_bytes(b"\x00\x00\x00\x18ftypmp42")
    assert reader.index_avi_frames(not_avi) is None  # other containers: no chunk check


@pytest.mark.parametrize("size", [(0, 10), (10, 0), (-4, 8), (10.5, 4), (10.0, 4), "a", "ab",
                                  (1, 2, 3), (7,), (True, 4), 12, (None, 4)])
def test_bad_size_arguments_name_the_argument(release, size):
    run = open_(release).run(1)
    for call in (lambda: run.garmin_frame(0, size), lambda: run.saliency_frame(0, size),
                 lambda: run.garmin_frames(0, 2, 1, size), lambda: run.mean_frame(size),
                 lambda: data.resize(np.zeros((4, 4), np.uint8), size)):
        with pytest.raises(ValueError, match=r"size .*must be \(height, width\), two positive "
                                             r"integers"):
            call()


def test_good_size_arguments(release):
    run = open_(release).run(1)
    assert run.garmin_frame(0, [45, 80]).shape == (45, 80, 3)
    assert run.saliency_frame(0, np.array([9, 16])).shape == (9, 16)
    assert run.garmin_frame(0, (np.int32(3), 5)).shape == (3, 5, 3)
