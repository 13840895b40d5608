"""Fuzzing the release's text-file parsers with corrupted copies of valid files.

The valid files are written by the independent fixture writer (:mod:`dreyeve.data.fixture`).
Each parser must, for a corrupted copy, either return exactly the values of the valid file or
raise :class:`DatasetFormatError` naming the file; never another exception, never a different
table. One corruption per example: two corruptions can turn a file into a *different valid* file
(e.g. delete the blank between two gaze frame numbers and insert one inside the X coordinate:
``0 0 48.08 ...`` -> ``00 48.0 8 ...``), which no reader can tell from real data; for several
corruptions only "a documented table or DatasetFormatError" is required.

Deterministic (``derandomize=True``, no example database) and bounded (``max_examples``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dreyeve import data
from dreyeve.data import fixture, reader

SPEC = fixture.FixtureSpec(runs=(1, 2, 38), n_frames=30)

PARSERS = {
    "design": (data.DESIGN_FILE, data.read_design),
    "subsequences": (data.SUBSEQUENCES_FILE, data.read_subsequences),
    "missing_gt": (data.MISSING_GT_FILE, data.read_missing_gt),
    "speed": (f"01/{data.SPEED_FILE}", data.read_speed_course),
    "gaze": (f"01/{data.GAZE_FILE}", data.read_gaze),
}
KINDS = sorted(PARSERS)

#: Characters no valid field contains (no digits, signs, '.', 'e', or letters of NaN / inf):
#: ASCII punctuation, letters, controls, non-ASCII blanks and line separators, non-ASCII digits.
ALIENS = ["x", "Q", "#", ",", ";", "_", "'", '"', "/", "*", "|", "\\", "\x00", "\x0b", "\x0c",
          "\x1c", "\x85", "\xa0", "\u2028", "\ufeff", "\u0663", "\uff11", "\xe9"]
SEPARATORS = ["\t", " ", "\n", "\r"]

FUZZ = settings(max_examples=120, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> dict[str, tuple[str, Path, object]]:
    """kind -> (valid text, a scratch path to write corrupted copies to, the parsed values)."""
    root = fixture.write_fixture(tmp_path_factory.mktemp("fuzz") / "release", SPEC)
    missing = root / data.MISSING_GT_FILE  # the fixture's has one row; write a fuller one
    missing.write_text("".join(f"{run}\t{frame}\n" for run in SPEC.runs for frame in (0, 7, 29)))
    scratch = tmp_path_factory.mktemp("fuzz_scratch")
    files = {}
    for kind, (name, parser) in PARSERS.items():
        files[kind] = ((root / name).read_text(encoding="utf-8"), scratch / Path(name).name,
                       parser(root / name))
    return files


def parse(kind: str, text: str, path: Path):
    """The parser's result for ``text``, or None when it raised DatasetFormatError (checked to
    name ``path`` and a line of the file)."""
    path.write_bytes(text.encode("utf-8"))
    try:
        return PARSERS[kind][1](path)
    except data.DatasetFormatError as exc:
        assert exc.path == path and str(path) in str(exc)
        n_lines = text.count("\n") + text.count("\r") + 1
        assert exc.line is None or 1 <= exc.line <= n_lines
        return None


def assert_same(got, expected) -> None:
    if isinstance(expected, dict):
        assert got == expected
        return
    pd.testing.assert_frame_equal(got, expected, check_exact=True)
    assert got.attrs == expected.attrs


def corrupt(draw, text: str) -> str:
    """One corruption of ``text``: an alien character inserted or replacing a non-separator, a
    separator inserted, replaced by another, or deleted."""
    separators = [i for i, c in enumerate(text) if c in SEPARATORS]
    others = [i for i, c in enumerate(text) if c not in SEPARATORS]
    kind = draw(st.sampled_from(["insert alien", "replace with alien", "insert separator",
                                 "swap separator", "delete separator"]))
    if kind == "insert alien":
        i = draw(st.integers(0, len(text)))
        return text[:i] + draw(st.sampled_from(ALIENS)) + text[i:]
    if kind == "replace with alien":
        i = draw(st.sampled_from(others))
        return text[:i] + draw(st.sampled_from(ALIENS)) + text[i + 1:]
    if kind == "insert separator":
        i = draw(st.integers(0, len(text)))
        return text[:i] + draw(st.sampled_from(SEPARATORS)) + text[i:]
    i = draw(st.sampled_from(separators))
    if kind == "swap separator":
        new = draw(st.sampled_from([s for s in SEPARATORS if s != text[i]]))
        return text[:i] + new + text[i + 1:]
    return text[:i] + text[i + 1:]


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@FUZZ
@given(fuzz=st.data())
def test_one_corruption_gives_the_same_values_or_a_format_error(valid, kind, fuzz):
    text, path, expected = valid[kind]
    got = parse(kind, corrupt(fuzz.draw, text), path)
    if got is not None:
        assert_same(got, expected)


def respell(draw, text: str) -> str:
    """The same content spelled differently: CRLF or CR line ends, trailing blanks, blank lines
    after the first, no final newline, a byte-order mark."""
    lines = text.split("\n")[:-1]
    out = [lines[0]]
    for line in lines[1:]:
        if draw(st.booleans()):
            out.append(draw(st.sampled_from(["", " ", "\t ", "  \t"])))
        out.append(line)
    out = [line + draw(st.sampled_from(["", "", " ", "  "])) for line in out]
    newline = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    body = newline.join(out) + draw(st.sampled_from([newline, ""]))
    return draw(st.sampled_from(["", "\ufeff"])) + body


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@settings(FUZZ, max_examples=25)
@given(fuzz=st.data())
def test_respelled_files_give_the_same_values(valid, kind, fuzz):
    text, path, expected = valid[kind]
    got = parse(kind, respell(fuzz.draw, text), path)
    assert got is not None
    assert_same(got, expected)


def check_documented(kind: str, table) -> None:
    """What the parsers promise about any table they return."""
    if kind == "design":
        assert sorted(table) == list(data.RUNS)
        for run, design in table.items():
            assert design.run == run and design.landscape in data.LANDSCAPES
            assert design.split in ("train", "test")
        return
    columns = {
        "subsequences": ["run", "start", "end", "type"],
        "missing_gt": ["run", "frame"],
        "speed": ["frame", "speed_kmh", "course_deg", "lat", "lon"],
        "gaze": ["frame_etg", "frame_gar", "x", "y", "event"],
    }[kind]
    assert list(table.columns) == columns
    if kind == "subsequences":
        assert table["run"].isin(data.RUNS).all() and (table["start"] >= 0).all()
        assert (table["end"] >= table["start"]).all()
        assert table["type"].isin(data.SUBSEQUENCE_TYPES).all()
    elif kind == "missing_gt":
        assert table["run"].isin(data.RUNS).all() and (table["frame"] >= 0).all()
    elif kind == "speed":
        np.testing.assert_array_equal(table["frame"], np.arange(len(table)))
        assert table["speed_kmh"].between(0, reader.MAX_PLAUSIBLE_SPEED_KMH).all()
        assert ((table["course_deg"] >= 0) & (table["course_deg"] < 360)).all()
        assert (table["lat"].isna() == table["lon"].isna()).all()
        assert table.attrs["file_frame_base"] in (0, 1)
    else:
        assert (table[["frame_etg", "frame_gar"]] >= 0).all().all()
        assert not np.isinf(table[["x", "y"]].to_numpy()).any()
        assert table["event"].isin(data.GAZE_EVENTS).all()


@pytest.mark.parametrize("kind", KINDS)
@settings(FUZZ, max_examples=40)
@given(fuzz=st.data())
def test_several_corruptions_never_raise_anything_else(valid, kind, fuzz):
    text, path, _ = valid[kind]
    for _ in range(fuzz.draw(st.integers(2, 5))):
        text = corrupt(fuzz.draw, text)
    got = parse(kind, text, path)
    if got is not None:
        check_documented(kind, got)


# ---------------------------------------------------------------------------------------------
# one field replaced by a malformed value: always an error naming that line

_NOT_INTEGERS = ["2.7", "-1", "NaN", "nan", "inf", "1e2", "1_0", "\u0663", "0x1", "+-1", "1.",
                 "True", "", "1.5e0"]
_NOT_COORDINATES = ["inf", "-inf", "Infinity", "1e999", "1_0.5", "0x1p3", "1,5", "\u0663.5",
                    "12.3.4", "--1", ""]
INTEGER_COLUMNS = {"design": {0}, "subsequences": {0, 1, 2}, "missing_gt": {0, 1},
                   "speed": {0}, "gaze": {0, 1}}
#: (column, malformed values) per file; columns index the fields of a data line.
MALFORMED = {
    "design": [(0, _NOT_INTEGERS + ["75", "0"]), (1, ["morning", "Noon", ""]),
               (2, ["Snowy", "sunny"]), (3, ["Urban"]), (4, ["D9", "D0", "d1"]),
               (5, ["train", "validation_set", ""])],
    "subsequences": [(0, _NOT_INTEGERS + ["75", "0"]), (1, _NOT_INTEGERS + ["0"]),
                     (2, _NOT_INTEGERS + ["0"]), (3, ["K", "x", "ki", ""])],
    "missing_gt": [(0, _NOT_INTEGERS + ["75"]), (1, _NOT_INTEGERS)],
    "speed": [(0, _NOT_INTEGERS + ["0.5"]),
              (1, ["nan", "", "-0.001", "1e999", "inf", "1_0",
                   f"{reader.MAX_PLAUSIBLE_SPEED_KMH + 0.001:.3f}"]),
              (2, ["nan", "", "360", "360.0", "-1e-9", "1e3", "inf", "-0.5"]),
              (3, ["inf", "91", "-90.5", "1_0", "x"]), (4, ["181", "-inf", "-180.01", "x"])],
    "gaze": [(0, _NOT_INTEGERS), (1, _NOT_INTEGERS), (2, _NOT_COORDINATES),
             (3, _NOT_COORDINATES), (4, ["fixation", "Wink", "Fixation,", ""])],
}


@pytest.mark.parametrize("kind", KINDS)
@settings(FUZZ, max_examples=60)
@given(fuzz=st.data())
def test_a_malformed_field_is_an_error_naming_its_line(valid, kind, fuzz):
    text, path, _ = valid[kind]
    lines = text.split("\n")[:-1]
    first = 1 if kind == "gaze" else 0
    sep = " " if kind == "gaze" else "\t"
    index = fuzz.draw(st.integers(first, len(lines) - 1))
    fields = lines[index].split(sep)
    column, values = fuzz.draw(st.sampled_from(
        [(c, v) for c, v in MALFORMED[kind] if c < len(fields)]))
    value = fuzz.draw(st.sampled_from(values))
    if column in INTEGER_COLUMNS[kind]:
        fraction = fuzz.draw(st.floats(-1e6, 1e6, allow_nan=False).filter(
            lambda v: v != math.floor(v)))
        value = fuzz.draw(st.sampled_from([value, repr(fraction)]))
    if kind == "speed" and column == 3 and fields[3] == "":
        value = fuzz.draw(st.sampled_from([value, "44.6"]))  # a latitude without longitude
    fields[column] = value
    lines[index] = sep.join(fields)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(data.DatasetFormatError) as info:
        PARSERS[kind][1](path)
    assert info.value.path == path
    assert info.value.line == index + 1, str(info.value)
