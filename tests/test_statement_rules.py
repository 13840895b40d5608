"""The shared rules of the statements tables (dreyeve.study.statements): the claims a run decides
against the thesis, and the note a notebook shows for them."""

import pandas as pd

from dreyeve.study.statements import (
    contradicted,
    contradiction_note,
    intervals_decide,
    statements_table,
)


def _table():
    return statements_table([
        ("A above B in cc", "0.56 vs 0.51", "0.65 vs 0.57", True, intervals_decide((.62, .68), (.55, .58))),
        ("A above B in ig", "0.51 vs 0.00", "-0.30 vs 0.00", False, intervals_decide((-.5, -.1), (0, 0))),
        ("A above C in cc", "0.41 vs 0.22", "0.47 vs 0.48", False, intervals_decide((.40, .54), (.40, .55))),
    ])


def test_only_decided_rows_that_fail_are_contradicted():
    table = _table()
    assert table["decidable"].tolist() == [True, True, False]
    assert contradicted(table)["claim"].tolist() == ["A above B in ig"]


def test_the_note_names_each_contradicted_claim_with_both_numbers():
    note = contradiction_note(_table())
    assert note.startswith("**1 of the 3 comparisons are decided against the thesis")
    assert "*A above B in ig* (thesis 0.51 vs 0.00, here -0.30 vs 0.00)" in note
    assert "A above C" not in note and "A above B in cc" not in note


def test_no_note_when_nothing_is_decided_against_the_thesis():
    table = _table().iloc[[0, 2]]
    assert contradiction_note(table) == ""
    # as read back from a CSV, where the booleans are strings
    as_read = table.astype({"holds": str, "decidable": str})
    assert contradicted(as_read).empty
    assert contradicted(pd.concat([as_read, _table().iloc[[1]].astype(str)]))["claim"].tolist() \
        == ["A above B in ig"]
