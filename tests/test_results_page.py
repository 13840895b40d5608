"""The results page (``reports/<profile>/index.html``): it reads as a summary. The claims and the
headline tables come first, grouped by thesis chapter (by notebook number); long tables are
collapsed into one line; numbers are shown to their precision."""

from __future__ import annotations

import json

import nbformat
import pandas as pd
import pytest

from dreyeve.study import results


def write_notebook(out, name, sections):
    """An executed notebook ``out/<name>.ipynb`` whose sections (heading -> table names) each
    save their tables with ``save_table``."""
    cells = [nbformat.v4.new_markdown_cell(f"# {name}")]
    for heading, tables in sections.items():
        cells.append(nbformat.v4.new_markdown_cell(f"## {heading}"))
        cells.extend(nbformat.v4.new_code_cell(f'report.save_table(t, "{table}", profile)')
                     for table in tables)
    nbformat.write(nbformat.v4.new_notebook(cells=cells), out / f"{name}.ipynb")


def write_csv(out, name, table):
    (out / "tables").mkdir(exist_ok=True)
    pd.DataFrame(table).to_csv(out / "tables" / f"{name}.csv", index=False)


@pytest.fixture
def reports(tmp_path):
    """A reports folder of three notebooks: 00 and 03 (Chapter 3) and 11 (Chapter 4)."""
    out = tmp_path / "ci"
    out.mkdir()
    (out / "figures").mkdir()
    runs = list(range(1, 21))
    write_csv(out, "tab_3_1_summary", {"": ["videos", "hours"], "this_dataset": [6, 0.0053],
                                       "thesis_reference": ["74", "6.166666666666667"]})
    write_csv(out, "tab_3_3_3_4_design", {"run": runs, "split": ["train"] * 20,
                                          "matches_thesis": [True] * 19 + [False]})
    write_csv(out, "run_statistics", {"run": runs, "frames": [80] * 20})
    write_csv(out, "overview_statements", {"claim": ["the design matches", "runs are long"],
                                           "thesis": ["74 runs", "5 min"],
                                           "ours": ["20 runs", "3.2 s"],
                                           "holds": [True, False]})
    write_csv(out, "tab_3_8_models", {"model": ["a"], "cc": [0.5]})
    write_csv(out, "tab_3_8", {"model": ["a", "b"], "cc": [0.4926, -0.07342],
                               "cc_lo": [0.344, -0.0949], "cc_hi": [0.5672, -0.0437],
                               "cc_thesis": [0.51, 2.0]})
    write_csv(out, "gap_to_ceiling", {"model": ["a"], "cc_gap_share": [0.0]})
    write_csv(out, "metrics_statements", {"claim": ["a beats b"], "thesis": ["0.56 vs 0.55"],
                                          "ours": ["0.49 vs -0.07"], "holds": [True]})
    write_csv(out, "tab_4_1_vehicles", {"vehicle": ["car"], "ap": [0.7]})
    write_notebook(out, "00_overview", {
        "Table 3.1: summary": ["tab_3_1_summary"], "Tables 3.3 and 3.4": ["tab_3_3_3_4_design"],
        "Runs": ["run_statistics"], "Claims": ["overview_statements"]})
    write_notebook(out, "03_metrics", {
        "The models": ["tab_3_8_models"], "Every model": ["tab_3_8"],
        "The gap": ["gap_to_ceiling"], "Claims": ["metrics_statements"]})
    write_notebook(out, "11_vehicles", {"Detection": ["tab_4_1_vehicles"]})
    manifest = {"profile": "ci", "dataset": {"synthetic": True}, "updated_at": "now",
                "notebooks": {name: {"status": "ok", "duration_s": 125.0,
                                     "executed": f"{name}.ipynb", "html": f"{name}.html"}
                              for name in ("00_overview", "03_metrics", "11_vehicles")}}
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out, manifest


def test_the_page_leads_with_the_claims_then_the_headline_tables_by_chapter(reports):
    page = results.render_index(*reports)
    order = [page.index(marker) for marker in (
        "<h2 id='chapter-3'>Chapter 3: ",
        "2 of 3 statements hold on this run",  # the claims of Chapter 3 first ...
        "runs are long",  # ... the one that does not hold in full,
        "The 2 that hold",  # the others collapsed
        "tables/tab_3_8.csv",  # then the headline tables: the fullest Table 3.8
        "tables/gap_to_ceiling.csv",
        "The other thesis tables",  # then the rest, in thesis order
        "tables/tab_3_1_summary.csv",
        "tables/tab_3_3_3_4_design.csv",
        "tables/tab_3_8_models.csv",
        "run_statistics.csv",
        "<h2 id='chapter-4'>Chapter 4: ",  # notebook 11 opens Chapter 4, with no code naming it
        "tables/tab_4_1_vehicles.csv",
        "<h2>Notebooks</h2>",
    )]
    assert order == sorted(order)
    summary = page[:page.index("<h2 id='chapter-3'>")]
    assert "Chapter 3</a>: 2 of 3 statements hold; 2 of 2 notebooks ran ok" in summary
    assert "Chapter 4</a>: no statements yet; 1 of 1 notebooks ran ok" in summary
    assert "Table 4.1" in page and "2 min 05 s" in page


def test_long_tables_collapse_into_one_line_that_says_what_they_hold(reports):
    page = results.render_index(*reports)
    assert ("<details><summary>19 of 20 runs match Tables 3.3, 3.4: open the table (or "
            "<a href=\"tables/tab_3_3_3_4_design.csv\">the CSV</a>)</summary>") in page
    table = pd.DataFrame({"x": range(20)})
    assert "<summary>20 rows: open the table" in results._collapsible_table_html(
        table, "tables/x.csv", None)
    short = results._collapsible_table_html(table.head(results.COLLAPSE_ROWS), "x.csv", None)
    assert "<details>" not in short and short.count("<tr>") == results.COLLAPSE_ROWS + 1


def test_intervals_stand_under_their_value_and_thesis_columns_beside_ours(reports):
    page = results.render_index(*reports)
    section = page[page.index("tables/tab_3_8.csv"):page.index("tables/gap_to_ceiling.csv")]
    assert "cc_lo" not in section and "cc_hi" not in section
    assert "cc <span class='ci'>[95% CI]</span></th><th class='thesis'>cc_thesis</th>" in section
    assert "0.493<br><span class='ci'>[0.344, 0.567]</span>" in section
    assert "-0.073<br><span class='ci'>[-0.095, -0.044]</span>" in section
    assert "<td class='thesis num'>2.00</td>" in section  # a whole number in a column of 0.51


@pytest.mark.parametrize("values, decimals", [
    ([0.4926, 0.2824, -0.07342], 3), ([6.166666666666667, 0.0053], 2), ([60.625, 100.0], 0),
    ([2.958, 6.265], 2), ([1.0, 2.0, float("nan")], None), ([1.1e-7, 9.8e-8], None),
    ([123456.7], None)])
def test_a_column_gets_the_decimals_of_three_significant_digits_of_its_largest_value(
        values, decimals):
    assert results.column_decimals(values) == decimals


def test_numbers_are_shown_to_their_precision():
    table = pd.DataFrame({"name": ["hours", "frames", "share", "weathers"],
                          "ours": ["6.166666666666667", "555000", "0.1938", "Rainy, Sunny"],
                          "cc": [0.4926, -0.00004, 1.11e-07, float("nan")],
                          "frames": [480, 80, 6, 1], "ok": [True, False, True, True]})
    shown = results.formatted_table(table)
    assert list(shown["ours"]) == ["6.17", "555000", "0.194", "Rainy, Sunny"]
    assert list(shown["cc"]) == ["0.493", "0.000", "0.000", ""]  # no "-0.000"
    assert list(shown["frames"]) == ["480", "80", "6", "1"]
    assert list(shown["ok"]) == ["True", "False", "True", "True"]
    assert results.format_number(1.11e-07) == "1.11e-07"
    assert results.format_number(12345.678) == "12346"
    assert results.format_number(3.0) == "3"


@pytest.mark.parametrize("name, item, numbers", [
    ("tab_3_6_baselines", "Table 3.6", [(3, 6)]),
    ("tab_3_3_3_4_design", "Tables 3.3, 3.4", [(3, 3), (3, 4)]),
    ("tab_3_10", "Table 3.10", [(3, 10)]),
    ("tab_4_2_detection", "Table 4.2", [(4, 2)]),
    ("gap_to_ceiling", None, []),
])
def test_thesis_tables_are_named_by_chapter_and_number(name, item, numbers):
    assert results.thesis_item(name) == item
    assert results.thesis_numbers(name) == numbers


def test_a_notebooks_chapter_follows_its_number():
    assert [results.chapter_of(n) for n in ("00_a", "10_b", "11_c", "15_d")] == [3, 3, 4, 4]


@pytest.mark.parametrize("seconds, shown", [(12.44, "12.4 s"), (125, "2 min 05 s"),
                                            (4020, "1 h 07 min"), (59.96, "1 min 00 s")])
def test_durations_read_as_a_person_says_them(seconds, shown):
    assert results.format_duration(seconds) == shown


def test_a_table_that_cannot_be_read_is_named_and_the_page_still_made(reports):
    out, manifest = reports
    (out / "tables" / "tab_3_1_summary.csv").write_text("")
    page = results.render_index(out, manifest)
    assert "tab_3_1_summary.csv cannot be read as a table" in page
    assert "2 of 3 statements hold on this run" in page


def test_rows_a_run_cannot_decide_are_counted_and_shown_with_their_reason(reports):
    out, manifest = reports
    write_csv(out, "metrics_statements", {
        "claim": ["a beats b", "c beats d"], "thesis": ["0.56 vs 0.55", "1 vs 2"],
        "ours": ["0.49 vs -0.07", "0.2 vs 0.3"], "holds": [True, False],
        "decidable": [True, False], "reason": ["", "the 95% intervals overlap"]})
    claims = results.claims_table(out / "tables", results.collect_products(out, manifest))
    assert claims["decidable"].tolist() == [True, True, True, False]  # 00's table: all decided
    page = results.render_index(out, manifest)
    assert "2 of 4 statements hold (1 of them not decidable) on this run" in page
    assert "The one this run cannot decide" in page
    assert "does not hold, not decidable on this run: the 95% intervals overlap" in page


def test_the_decision_rules_of_the_statements():
    from dreyeve.study import statements

    assert statements.intervals_decide((0.1, 0.2), (0.3, 0.4)) == (True, "")
    assert not statements.intervals_decide((0.1, 0.35), (0.3, 0.4))[0]
    assert not statements.intervals_decide((0.1, float("nan")), (0.3, 0.4))[0]
    assert statements.difference_interval((1.0, 2.0), (0.5, 0.75)) == (0.25, 1.5)
    # four levels can never reach p < 0.05 (a perfect series has p = 1/12); five can
    ok, reason = statements.trend_decides([4.0, 3.0, 2.0, 1.0])
    assert not ok and "p = 0.083" in reason
    assert statements.trend_decides([5.0, 4.0, 3.0, 2.0, 1.0]) == (True, "")
    assert not statements.trend_decides([5.0, 1.0, 3.0, 2.0, 4.0])[0]
    assert statements.count_decides(2, 5, "runs")[1] == "2 runs, the rule needs at least 5"
    table = statements.statements_table([("x", "t", "o", True, (False, "why"))])
    assert table.to_dict("records") == [{"claim": "x", "thesis": "t", "ours": "o", "holds": True,
                                         "decidable": False, "reason": "why"}]
