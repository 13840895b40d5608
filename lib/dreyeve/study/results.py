"""The results page a reader opens first: ``reports/<profile>/index.html``.

It reads as a summary: one section per thesis chapter (a notebook's chapter follows from its
number, :data:`CHAPTERS`: 00-10 are Chapter 3, 11 on Chapter 4), each opening with how many of
the thesis's statements hold and the ones that do not, then its headline tables
(:data:`HEADLINE_TABLES`), then its other thesis tables, figures and tables; then the notebooks'
status and the run's provenance. A table longer than :data:`COLLAPSE_ROWS` rows is one line that
opens it ("74 of 74 runs match Tables 3.3, 3.4" where it has a boolean ``match*`` column); every
number is shown to :data:`SIGNIFICANT_DIGITS` significant digits of its column's largest value
(:func:`formatted_table`), intervals ``X_lo``/``X_hi`` under ``X``, each thesis column beside
ours.

It is built from what the notebooks left behind, by convention, with no hand-kept list:

* every ``tables/tab_C_N_*.csv`` is thesis Table C.N reproduced (its ``*_thesis`` /
  ``thesis_*`` columns are the thesis's values beside ours);
* every ``tables/*_statements.csv`` (columns ``claim, thesis, ours, holds``, and
  ``decidable, reason`` where the run says which rows its data settle) is merged into its
  chapter's claims table, the rows the run cannot decide counted and listed apart;
* every figure and table is attributed to the notebook and section that saved it, by reading
  the executed notebooks' ``save_figure(fig, "name", ...)`` / ``save_table(t, "name", ...)``
  calls (the name is a literal) and the markdown heading above each;
* the synthetic-world caveat and the run's provenance come from ``manifest.json``.

Files no current notebook saves (left by an earlier version, say) are not shown as results; the
page lists them apart so they can be deleted.
"""

from __future__ import annotations

import ast
import html
import re
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .report import SYNTHETIC_DISCLAIMER
from .statements import STATEMENT_COLUMNS

#: Columns every statements table (``*_statements.csv``) has; the others are its decision's.
REQUIRED_STATEMENT_COLUMNS = STATEMENT_COLUMNS[:4]
#: Columns a statements table may have (:mod:`dreyeve.study.statements`), with the value a
#: table without them means: every row decided.
DECISION_COLUMNS = {"decidable": True, "reason": ""}
_SAVERS = {"save_figure": "figure", "save_table": "table"}
_HEADING = re.compile(r"^(#{1,6})\s+(.+?)\s*$", re.MULTILINE)
_THESIS_TABLE = re.compile(r"^tab_(\d+)_(\d+)((?:_\1_\d+)*)(?:_(.*))?$")


@dataclass(frozen=True)
class Product:
    """A figure or table file and where it was made."""

    kind: str  # "figure" or "table"
    name: str  # file stem
    notebook: str  # notebook stem
    section: str  # heading of the notebook section that saved it
    anchor: str  # id of that heading in the notebook's HTML report


def thesis_item(name: str) -> str | None:
    """``tab_3_6_baselines`` -> ``Table 3.6``; ``tab_3_3_3_4_design`` -> ``Tables 3.3, 3.4``;
    ``tab_3_8`` -> ``Table 3.8``, ``tab_4_2_x`` -> ``Table 4.2``; None for a name that is not a
    thesis table."""
    numbers = thesis_numbers(name)
    if not numbers:
        return None
    text = [f"{chapter}.{table}" for chapter, table in numbers]
    return ("Tables " if len(text) > 1 else "Table ") + ", ".join(text)


def thesis_numbers(name: str) -> list[tuple[int, int]]:
    """(chapter, table) of each thesis table a table's name reproduces: ``tab_3_3_3_4_design``
    -> ``[(3, 3), (3, 4)]``; empty for a name that is not a thesis table."""
    match = _THESIS_TABLE.match(name)
    if not match:
        return []
    chapter = int(match.group(1))
    return [(chapter, int(match.group(2)))] + [
        (chapter, int(n)) for n in re.findall(r"_\d+_(\d+)", match.group(3))]


def _heading_ids(report_html: str) -> dict[str, str]:
    """Unquoted heading id -> id as written, of the headings of an nbconvert HTML report."""
    ids = re.findall(r'<h[1-6] id="([^"]+)"', report_html)
    return {urllib.parse.unquote(i): i for i in ids}


def _saved_names(source: str) -> list[tuple[str, str]]:
    """(kind, literal name) of every ``save_figure`` / ``save_table`` call in a code cell."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return []
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
        if name in _SAVERS and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) \
                and isinstance(node.args[1].value, str):
            found.append((_SAVERS[name], node.args[1].value))
    return found


def notebook_products(executed: Path, report_html: Path | None = None) -> list[Product]:
    """Figures and tables an executed notebook saves, each with the section that saved it."""
    import nbformat

    nb = nbformat.read(executed, as_version=4)
    ids = _heading_ids(report_html.read_text(encoding="utf-8")) if report_html and \
        report_html.is_file() else {}
    section, anchor, products = "", "", []
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for _, text in _HEADING.findall(cell.source):
                section = text
                anchor = ids.get(text.replace(" ", "-"), "")
        elif cell.cell_type == "code":
            products.extend(Product(kind, name, executed.stem, section, anchor)
                            for kind, name in _saved_names(cell.source))
    return products


def collect_products(out_dir: Path, manifest: dict[str, Any]) -> dict[tuple[str, str], Product]:
    """(kind, name) -> :class:`Product` over the executed notebooks of the manifest."""
    products: dict[tuple[str, str], Product] = {}
    for name, entry in sorted(manifest.get("notebooks", {}).items()):
        executed = out_dir / entry.get("executed", f"{name}.ipynb")
        if executed.is_file():
            for p in notebook_products(executed, out_dir / entry.get("html", f"{name}.html")):
                products[(p.kind, p.name)] = p
    return products


def claims_table(tables_dir: Path, products: dict[tuple[str, str], Product]) -> pd.DataFrame:
    """Every ``*_statements.csv`` a current notebook saves, merged: ``claim, thesis, ours,
    holds, decidable, reason, notebook``, ordered by notebook (a table without ``decidable``
    and ``reason`` has every row decided).

    Raises:
        ValueError: naming the file, when a statements table lacks a column.
    """
    parts = []
    for path in sorted(tables_dir.glob("*_statements.csv")):
        product = products.get(("table", path.stem))
        if product is None:
            continue
        table = pd.read_csv(path)
        missing = [c for c in REQUIRED_STATEMENT_COLUMNS if c not in table.columns]
        if missing:
            raise ValueError(f"{path}: a statements table needs columns "
                             f"{', '.join(REQUIRED_STATEMENT_COLUMNS)}; missing {', '.join(missing)}")
        for column, default in DECISION_COLUMNS.items():  # a CSV's empty reason reads as NaN
            values = table[column] if column in table.columns else [default] * len(table)
            table[column] = [default if pd.isna(v) else v for v in values]
        parts.append(table[[*REQUIRED_STATEMENT_COLUMNS, *DECISION_COLUMNS]].assign(
            notebook=product.notebook))
    if not parts:
        return pd.DataFrame(columns=[*REQUIRED_STATEMENT_COLUMNS, *DECISION_COLUMNS, "notebook"])
    claims = pd.concat(parts, ignore_index=True)  # in run order, each notebook's in its order
    return claims.sort_values("notebook", kind="stable", ignore_index=True)


# --------------------------------------------------------------------------------------------
# chapters and headline tables

#: The thesis's chapters, each with the number of its first notebook: a notebook belongs to the
#: last chapter that starts at or before its number (00-10: Chapter 3, 11 on: Chapter 4).
CHAPTERS: tuple[tuple[int, int, str], ...] = (
    (0, 3, "the driver's viewpoint: the DR(eye)VE study"),
    (11, 4, "the vehicle's viewpoint"),
)
#: Tables that lead their chapter's results, by name (``tab_3_6`` also stands for
#: ``tab_3_6_*``: the one of them with the most rows leads, the others follow with the rest).
HEADLINE_TABLES: tuple[str, ...] = ("tab_3_6", "tab_3_8", "tab_3_9", "gap_to_ceiling", "tab_4_2")
#: Tables longer than this are collapsed into one line that opens them.
COLLAPSE_ROWS = 12
#: Significant digits of a column's largest value; the column's other values get as many
#: decimals.
SIGNIFICANT_DIGITS = 3


def notebook_number(notebook: str) -> int | None:
    """``07_multibranch`` -> 7; None for a name without a two-digit prefix."""
    prefix = notebook.split("_", 1)[0]
    return int(prefix) if prefix.isdigit() else None


def chapter_of(notebook: str) -> int:
    """The thesis chapter of a notebook, by its number (:data:`CHAPTERS`)."""
    number = notebook_number(notebook)
    chapter = CHAPTERS[0][1]
    for first, candidate, _ in CHAPTERS:
        if number is not None and number >= first:
            chapter = candidate
    return chapter


def headline_name(name: str) -> str | None:
    """The :data:`HEADLINE_TABLES` entry a table's name falls under, if any."""
    for headline in HEADLINE_TABLES:
        if name == headline or name.startswith(headline + "_"):
            return headline
    return None


# --------------------------------------------------------------------------------------------
# numbers as a reader takes them in


def format_duration(seconds: float) -> str:
    """``12.4 s``, ``2 min 05 s``, ``1 h 07 min``."""
    if round(seconds, 1) < 60:
        return f"{seconds:.1f} s"
    minutes, secs = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    return f"{minutes // 60} h {minutes % 60:02d} min"


def column_decimals(values: Any, significant: int = SIGNIFICANT_DIGITS) -> int | None:
    """Decimals that show a float column's largest magnitude with ``significant`` digits
    (0.4926 -> 3: ``0.493``; 6.1667 -> 2: ``6.17``; 60.62 -> 1); None when the column's values
    are all whole numbers (they show as integers) or span magnitudes a fixed number of
    decimals would hide (a largest magnitude below 0.001 or from 100 000 up: each value then
    gets ``significant`` digits of its own)."""
    finite = [abs(float(v)) for v in values if pd.notna(v) and abs(float(v)) != float("inf")]
    if not finite or all(v == int(v) for v in finite):
        return None
    largest = max(finite)
    if largest < 1e-3 or largest >= 1e5:
        return None
    digits = significant - 1 - int(_floor_log10(largest))
    return max(0, min(digits, 6))


def _floor_log10(value: float) -> int:
    import math

    return math.floor(math.log10(value)) if value > 0 else 0


def format_number(value: Any, decimals: int | None = None) -> str:
    """A number as the page shows it: floats with ``decimals`` decimals (None: whole numbers as
    integers, others with :data:`SIGNIFICANT_DIGITS` significant digits), integers as
    integers, no ``-0``; blank for NaN; anything else as its text."""
    if value is None or (isinstance(value, float) and value != value):
        return ""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value in (float("inf"), float("-inf")):
            return "∞" if value > 0 else "-∞"
        if decimals is None and value == int(value) and abs(value) < 1e15:
            return str(int(value))
        text = (f"{value:.{decimals}f}" if decimals is not None else
                f"{value:.0f}" if abs(value) >= 10 ** SIGNIFICANT_DIGITS and abs(value) < 1e15
                else f"{value:.{SIGNIFICANT_DIGITS}g}")
        return text[1:] if text.startswith("-") and float(text) == 0 else text
    return str(value)


def _format_text_cell(value: Any) -> str:
    """A cell of a column of mixed text and numbers (``this_dataset`` of Table 3.1): a cell that
    is a number is formatted on its own."""
    if isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return value
        if value.strip().lower() in ("nan", "inf", "-inf", "infinity"):
            return value
        return format_number(number)
    return format_number(value)


def formatted_table(table: pd.DataFrame) -> pd.DataFrame:
    """Every cell of ``table`` as the text the page shows (:func:`format_number`; per column:
    the decimals of :func:`column_decimals`)."""
    shown = {}
    for column in table.columns:
        values = table[column]
        if pd.api.types.is_bool_dtype(values) or pd.api.types.is_integer_dtype(values):
            shown[column] = [format_number(v.item() if hasattr(v, "item") else v)
                             for v in values]
        elif pd.api.types.is_float_dtype(values):
            decimals = column_decimals(values)
            shown[column] = [format_number(float(v), decimals) for v in values]
        else:
            shown[column] = [_format_text_cell(v) for v in values]
    return pd.DataFrame(shown, index=table.index, columns=table.columns)


# --------------------------------------------------------------------------------------------
# HTML


def _link(product: Product | None, manifest: dict[str, Any]) -> str:
    if product is None:
        return ""
    entry = manifest.get("notebooks", {}).get(product.notebook, {})
    target = entry.get("html", f"{product.notebook}.html")
    href = f"{target}#{product.anchor}" if product.anchor else target
    label = f"{product.notebook}: {product.section}" if product.section else product.notebook
    return f'<a href="{html.escape(href)}">{html.escape(label)}</a>'


def _read_table(path: Path) -> pd.DataFrame:
    """A saved table; an unnamed index column (``save_table(..., index=True)``) keeps a blank
    header."""
    table = pd.read_csv(path)
    return table.rename(columns={c: "" for c in table.columns if str(c).startswith("Unnamed: ")})


def _is_thesis_column(column: Any) -> bool:
    return "thesis" in str(column)


def _thesis_partner(column: str, columns: list[str]) -> str | None:
    """The column of ours a thesis column stands beside (``cc_thesis``, ``thesis_cc`` ->
    ``cc``), if the table has it."""
    for ours in (column.removesuffix("_thesis"), column.removeprefix("thesis_")):
        if ours != column and ours in columns:
            return ours
    return None


def _table_html(table: pd.DataFrame) -> str:
    """A table as the page shows it: numbers formatted (:func:`formatted_table`), each value
    with interval columns ``X_lo``/``X_hi`` shown as ``X`` over ``[lo, hi]``, each thesis
    column (grey: a reference, never a result) right after the column of ours it matches."""
    columns = [str(c) for c in table.columns]
    table = table.set_axis(columns, axis=1)
    text = formatted_table(table)
    intervals = {c for c in columns if f"{c}_lo" in columns and f"{c}_hi" in columns and all(
        pd.api.types.is_float_dtype(table[x]) for x in (c, f"{c}_lo", f"{c}_hi"))}
    hidden = {f"{c}_{end}" for c in intervals for end in ("lo", "hi")}
    order = [c for c in columns if c not in hidden and not (
        _is_thesis_column(c) and _thesis_partner(c, columns))]
    for column in columns:  # a thesis column right after its partner
        partner = _thesis_partner(column, columns) if _is_thesis_column(column) else None
        if partner is not None and column not in hidden:
            order.insert(order.index(partner) + 1, column)
    esc = html.escape
    head = "".join(
        ("<th class='thesis'>" if _is_thesis_column(c) else "<th>") + esc(c)
        + (" <span class='ci'>[95% CI]</span>" if c in intervals else "") + "</th>"
        for c in order)
    rows = []
    for i in range(len(table)):
        cells = []
        for c in order:
            value = esc(text[c].iat[i])
            if c in intervals and text[f"{c}_lo"].iat[i] != "":
                decimals = column_decimals(table[c])
                lo, hi = (format_number(float(table[f"{c}_{end}"].iat[i]), decimals)
                          for end in ("lo", "hi"))
                value += f"<br><span class='ci'>[{esc(lo)}, {esc(hi)}]</span>"
            numeric = pd.api.types.is_numeric_dtype(table[c]) and \
                not pd.api.types.is_bool_dtype(table[c])
            classes = " ".join(k for k, on in (("thesis", _is_thesis_column(c)),
                                               ("num", numeric)) if on)
            cells.append((f"<td class='{classes}'>" if classes else "<td>") + value + "</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return (f"<div class='wide'><table class='data'><tr>{head}</tr>" + "".join(rows)
            + "</table></div>")


def _match_summary(table: pd.DataFrame, item: str | None) -> str | None:
    """``74 of 74 runs match Tables 3.3, 3.4`` for a table with a boolean ``match*`` column."""
    for column in table.columns:
        if str(column).startswith("match") and pd.api.types.is_bool_dtype(table[column]):
            first = str(table.columns[0])
            noun = f"{first}s" if first.isalpha() and first.islower() else "rows"
            return (f"{int(table[column].sum())} of {len(table)} {noun} match "
                    f"{item or 'the thesis'}")
    return None


def _collapsible_table_html(table: pd.DataFrame, csv_href: str, item: str | None) -> str:
    """The table, or, beyond :data:`COLLAPSE_ROWS` rows, one line saying what it holds (how
    many rows match the thesis, where it has a ``match*`` column) that opens it."""
    body = _table_html(table)
    if len(table) <= COLLAPSE_ROWS:
        return body
    summary = _match_summary(table, item) or f"{len(table)} rows"
    return (f"<details><summary>{html.escape(summary)}: open the table "
            f"(or <a href=\"{html.escape(csv_href)}\">the CSV</a>)</summary>{body}</details>")


def _holds(value: Any) -> bool:
    return str(value).strip().lower() in ("true", "1")


def _claims_rows(claims: pd.DataFrame, manifest: dict[str, Any]) -> str:
    esc = html.escape
    rows = []
    for row in claims.itertuples(index=False):
        mark = ('<td class="holds nowrap">holds</td>' if _holds(row.holds)
                else '<td class="fails nowrap">does not hold</td>')
        if not _decided(row):
            verdict = "holds" if _holds(row.holds) else "does not hold"
            mark = (f'<td class="undecided">{verdict}, not decidable on this run: '
                    f"{esc(str(row.reason))}</td>")
        entry = manifest.get("notebooks", {}).get(row.notebook, {})
        notebook = f'<a href="{esc(entry.get("html", row.notebook + ".html"))}">' \
                   f"{esc(str(row.notebook))}</a>"
        rows.append(f"<tr><td>{esc(str(row.claim))}</td>"
                    f'<td class="thesis">{esc(_format_text_cell(row.thesis))}</td>'
                    f"<td>{esc(_format_text_cell(row.ours))}</td>{mark}<td>{notebook}</td></tr>")
    return ("<div class='wide'><table class='data'><tr><th>claim</th><th class='thesis'>thesis"
            "</th><th>ours</th><th>holds</th><th>notebook</th></tr>" + "".join(rows)
            + "</table></div>")


def _decided(row: Any) -> bool:
    """Whether a claims row is decidable (a row without the column is)."""
    return _holds(getattr(row, "decidable", True))


def _decided_mask(claims: pd.DataFrame) -> list[bool]:
    if "decidable" not in claims.columns:
        return [True] * len(claims)
    return [_holds(v) for v in claims["decidable"]]


def claims_summary(claims: pd.DataFrame) -> str:
    """``22 of 68 statements hold``, followed by ``(5 of them not decidable)`` where some rows
    are not decidable on the run."""
    n_hold = int(sum(_holds(v) for v in claims["holds"]))
    n_open = int(sum(not d for d in _decided_mask(claims)))
    tail = f" ({n_open} of them not decidable)" if n_open else ""
    return f"{n_hold} of {len(claims)} statements hold{tail}"


def _claims_html(claims: pd.DataFrame, manifest: dict[str, Any]) -> str:
    """How many of the thesis's statements hold, the ones that do not (in full), and the ones
    that do (collapsed)."""
    if claims.empty:
        return "<p>No notebook of this chapter has written a statements table yet.</p>"
    decided = _decided_mask(claims)
    failing = claims[[not _holds(v) and d for v, d in zip(claims["holds"], decided, strict=True)]]
    holding = claims[[_holds(v) and d for v, d in zip(claims["holds"], decided, strict=True)]]
    undecided = claims[[not d for d in decided]]
    parts = [f"<p class='lead'>{html.escape(claims_summary(claims))} on this run.</p>"]
    if len(failing):
        which = "The one that does not:" if len(failing) == 1 else \
            f"The {len(failing)} that do not:"
        parts.append(f"<p>{which}</p>" + _claims_rows(failing, manifest))
    if len(holding):
        which = "The one that holds" if len(holding) == 1 else f"The {len(holding)} that hold"
        parts.append(f"<details><summary>{which}: open</summary>"
                     + _claims_rows(holding, manifest) + "</details>")
    if len(undecided):
        which = "The one this run cannot decide" if len(undecided) == 1 else \
            f"The {len(undecided)} this run cannot decide"
        parts.append(f"<details><summary>{which} (too few runs, frames or training): open"
                     "</summary>" + _claims_rows(undecided, manifest) + "</details>")
    return "".join(parts)


def _table_section(path: Path, product: Product, manifest: dict[str, Any], *,
                   level: int = 4) -> str:
    esc = html.escape
    item = thesis_item(path.stem)
    title = product.section or item or path.stem
    heading = title if not item or item in title or title.startswith("Table") \
        else f"{item}: {title}"
    source = " · ".join(x for x in (esc(item) if item else "",
                                    f"<a href='tables/{esc(path.name)}'><code>tables/"
                                    f"{esc(path.name)}</code></a>",
                                    f"made by {_link(product, manifest)}") if x)
    try:
        body = _collapsible_table_html(_read_table(path), f"tables/{path.name}", item)
    except (ValueError, UnicodeDecodeError) as exc:  # pandas' parser errors are ValueErrors
        body = f"<p class='fails'>{esc(path.name)} cannot be read as a table: {esc(str(exc))}</p>"
    return f"<h{level}>{esc(heading)}</h{level}><p class='source'>{source}</p>{body}"


def _table_order(path: Path) -> tuple:
    """Thesis tables by chapter and number, then the rest by name."""
    numbers = thesis_numbers(path.stem)
    return (0, numbers[0], path.stem) if numbers else (1, (0, 0), path.stem)


def _chapter_html(chapter: int, title: str, notebooks: list[str], out_dir: Path,
                  manifest: dict[str, Any], products: dict[tuple[str, str], Product]) -> str:
    """One chapter's results: its claims, its headline tables, its other thesis tables, its
    figures, the list of its other tables."""
    esc = html.escape
    tables_dir = out_dir / "tables"
    mine = {key: p for key, p in products.items() if p.notebook in notebooks}
    tables = sorted((p for p in tables_dir.glob("*.csv") if ("table", p.stem) in mine),
                    key=_table_order)

    try:
        claims_html = _claims_html(claims_table(tables_dir, mine), manifest)
    except ValueError as exc:
        claims_html = f'<p class="fails">{esc(str(exc))}</p>'

    leads: dict[str, Path] = {}
    for path in tables:
        headline = headline_name(path.stem)
        if headline is None:
            continue
        rows = sum(1 for _ in path.open(encoding="utf-8")) - 1
        best = leads.get(headline)
        if best is None or rows >= sum(1 for _ in best.open(encoding="utf-8")) - 1:
            leads[headline] = path
    headline_html = "".join(_table_section(leads[h], mine[("table", leads[h].stem)], manifest)
                            for h in HEADLINE_TABLES if h in leads)
    thesis_html = "".join(_table_section(p, mine[("table", p.stem)], manifest)
                          for p in tables if thesis_numbers(p.stem)
                          and p not in leads.values())
    others = sorted((p for p in tables if not thesis_numbers(p.stem)
                     and p not in leads.values() and not p.stem.endswith("_statements")),
                    key=lambda p: (mine[("table", p.stem)].notebook, p.stem))
    other_tables = "".join(
        f'<li><a href="tables/{esc(p.name)}">{esc(p.name)}</a> · '
        f"{_link(mine[('table', p.stem)], manifest)}</li>" for p in others)
    if len(others) > COLLAPSE_ROWS:
        other_tables = (f"<details><summary>{len(others)} tables, by notebook: open</summary>"
                        f"<ul>{other_tables}</ul></details>")
    elif other_tables:
        other_tables = f"<ul>{other_tables}</ul>"

    figure_cells = []
    for path in sorted((out_dir / "figures").glob("*.png"),
                       key=lambda p: (getattr(mine.get(("figure", p.stem)), "notebook", "~"),
                                      p.stem)):
        product = mine.get(("figure", path.stem))
        if product is None:
            continue
        entry = manifest.get("notebooks", {}).get(product.notebook, {})
        href = f"{entry.get('html', product.notebook + '.html')}#{product.anchor}"
        figure_cells.append(
            f'<figure><a href="{esc(href)}"><img src="figures/{esc(path.name)}" '
            f'alt="{esc(path.stem)}" loading="lazy"></a><figcaption><code>{esc(path.stem)}'
            f"</code><br>{esc(product.section)}</figcaption></figure>")

    span = f"notebooks {notebooks[0][:2]}-{notebooks[-1][:2]}" if len(notebooks) > 1 else \
        f"notebook {notebooks[0][:2]}"
    return (
        f"<h2 id='chapter-{chapter}'>Chapter {chapter}: {esc(title)}</h2>"
        f"<p class='source'>{span}</p>"
        f"<h3>The thesis's statements, checked on this run</h3>{claims_html}"
        + (f"<h3>Headline tables</h3>{headline_html}" if headline_html else "")
        + (f"<h3>{'The other thesis tables' if headline_html else 'Thesis tables'}</h3>"
           f"{thesis_html}" if thesis_html else "")
        + (f"<h3>Figures</h3><p class='source'>Each thumbnail opens the notebook section that "
           f"made it.</p>{''.join(figure_cells)}" if figure_cells else "")
        + (f"<h3>Other tables</h3>{other_tables}" if other_tables else ""))


def render_index(out_dir: Path, manifest: dict[str, Any]) -> str:
    """The results page of ``out_dir`` (``reports/<profile>/``) as HTML text: per thesis
    chapter (:data:`CHAPTERS`) its statements checked, its headline tables, the rest; then the
    notebooks' status and the run's provenance."""
    esc = html.escape
    products = collect_products(out_dir, manifest)
    dataset = manifest.get("dataset", {})
    caveat = (f'<p class="caveat">{esc(SYNTHETIC_DISCLAIMER)}</p>' if dataset.get("synthetic")
              else "")
    entries = manifest.get("notebooks", {})

    by_chapter: dict[int, list[str]] = {}
    for name in sorted(entries):
        by_chapter.setdefault(chapter_of(name), []).append(name)
    titles = {chapter: title for _, chapter, title in CHAPTERS}
    chapters_html, summary_items = [], []
    for chapter, notebooks in sorted(by_chapter.items()):
        chapters_html.append(_chapter_html(chapter, titles.get(chapter, ""), notebooks,
                                           out_dir, manifest, products))
        mine = {k: p for k, p in products.items() if p.notebook in notebooks}
        try:
            claims = claims_table(out_dir / "tables", mine)
            claims_text = claims_summary(claims) if not claims.empty else "no statements yet"
        except ValueError:
            claims_text = "a statements table is malformed"
        ok = sum(entries[n].get("status") == "ok" for n in notebooks)
        summary_items.append(
            f"<li><a href='#chapter-{chapter}'>Chapter {chapter}</a>: {esc(claims_text)}; "
            f"{ok} of {len(notebooks)} notebooks ran ok</li>")

    notebook_rows = []
    for name, entry in sorted(entries.items()):
        status = entry.get("status", "?")
        links = " · ".join(
            f'<a href="{esc(entry[key])}">{label}</a>'
            for key, label in (("html", "report"), ("html_full", "with code"),
                               ("executed", "notebook")) if entry.get(key))
        notebook_rows.append(
            f"<tr><td>{esc(name)}</td><td class='{'holds' if status == 'ok' else 'fails'}'>"
            f"{esc(status)}</td><td class='num'>"
            f"{esc(format_duration(float(entry.get('duration_s', 0))))}</td><td>{links}</td>"
            f"<td>{esc(entry.get('error') or '')}</td></tr>")

    stale = sorted(f"{p.parent.name}/{p.name}" for folder, kind, suffix in
                   (("figures", "figure", "*.png"), ("tables", "table", "*.csv"))
                   for p in (out_dir / folder).glob(suffix) if (kind, p.stem) not in products)
    packages = manifest.get("packages", {})
    provenance = (
        f"<p>Commit <code>{esc(str(manifest.get('git_commit', '?')))}</code>; dataset "
        f"<code>{esc(str(dataset.get('root', '?')))}</code> ({esc(str(dataset.get('runs', '?')))}"
        f" runs, fingerprint <code>{esc(str(dataset.get('sha256', '?')))}</code>, "
        f"{'synthetic world' if dataset.get('synthetic') else 'real release'}); updated "
        f"{esc(str(manifest.get('updated_at', '')))}. Every notebook's parameters are in "
        f'<a href="manifest.json">manifest.json</a>.</p><p class="source">'
        + ", ".join(f"{esc(k)} {esc(str(v))}" for k, v in packages.items()) + "</p>")

    profile = esc(str(manifest.get("profile", "?")))
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>dreyeve-study results: {profile}</title>
<style>
body{{font-family:sans-serif;margin:2em auto;max-width:80em;padding:0 1em;color:#1f2328}}
table{{border-collapse:collapse;margin:.5em 0 1.5em}}
td,th{{padding:.25em .7em;border-bottom:1px solid #ddd;text-align:left;font-size:90%;
vertical-align:top}}
td.num{{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}}
th.thesis,td.thesis{{color:#6e7781;font-style:italic}}
.ci{{color:#6e7781;font-size:85%;font-weight:normal}}
.wide{{overflow-x:auto}} .nowrap{{white-space:nowrap}}
.holds{{color:#1a7f37;font-weight:bold}} .fails{{color:#cf222e;font-weight:bold}}
.undecided{{color:#6e7781}}
.caveat{{background:#fff8c5;border:1px solid #d4a72c;padding:.6em 1em}}
.lead{{font-size:115%;font-weight:bold}}
.source{{color:#6e7781;font-size:85%}}
h2{{border-bottom:2px solid #d0d7de;padding-bottom:.2em;margin-top:1.8em}}
details{{margin:.4em 0 1.2em}} summary{{cursor:pointer;color:#0969da}}
figure{{display:inline-block;width:250px;margin:.4em;vertical-align:top}}
figure img{{width:250px;border:1px solid #ddd}} figcaption{{font-size:80%}}
</style></head>
<body><h1>dreyeve-study: results of profile <code>{profile}</code></h1>
{caveat}
<p>A re-implementation of the thesis "Smart Cities: Bridging Driver's, Vehicle and Infrastructure
Viewpoints" (A. Palazzi). Thesis values are shown beside ours in grey, as references; they never
enter a result. Intervals are 95% bootstrap intervals over the test runs.</p>
<ul>{''.join(summary_items)}</ul>
{''.join(chapters_html) or '<p>No notebook has run yet.</p>'}
<h2>Notebooks</h2>
<table><tr><th>notebook</th><th>status</th><th>duration</th><th>reports</th><th>error</th></tr>
{''.join(notebook_rows)}</table>
<h2>Provenance</h2>
{provenance}
{"<p class='source'>Left by earlier runs, made by no current notebook (safe to delete): "
 + ", ".join(f"<code>{esc(s)}</code>" for s in stale) + "</p>" if stale else ""}
</body></html>
"""
