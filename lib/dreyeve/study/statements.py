"""Statements tables (``*_statements.csv``): the thesis's claims checked on one run.

Columns ``claim, thesis, ours, holds, decidable, reason``. ``holds`` is the claim's rule applied
to this run's numbers; ``decidable`` says whether this run's data are enough to settle it, from
the data themselves (the 95% intervals of the compared values, the number of runs or frames
behind them, a test's attainable p-value); ``reason`` says why not where it is False (empty
where decidable). A row that is not decidable still shows ``holds``; a reader (and the tests of
the ci numbers) must not take it as evidence either way.

The rules, shared by every notebook's statements:

* two values with 95% intervals: decided when the intervals are disjoint
  (:func:`intervals_decide`); a difference of two values carries the interval of the difference
  of the intervals (:func:`difference_interval`), which is wide, never narrow;
* a trend over ordered levels (Kendall's tau): decided when the tau is significant at 5%, or,
  before looking at it, whether so few levels could ever be (:func:`trend_decides`);
* anything counted: decided when the count reaches the rule's minimum (:func:`count_decides`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd
import scipy.stats as sps

#: The columns of every statements table, in order.
STATEMENT_COLUMNS = ("claim", "thesis", "ours", "holds", "decidable", "reason")
#: Significance level of the trend rule (two-sided).
TREND_ALPHA = 0.05

Decision = tuple[bool, str]
DECIDED: Decision = (True, "")


def intervals_decide(a: tuple[float, float], b: tuple[float, float], what: str = "") -> Decision:
    """Decided when the 95% intervals ``a`` = (lo, hi) and ``b`` are disjoint (one value is
    then better than the other beyond the run-to-run noise); an interval with a NaN end
    decides nothing."""
    label = f" ({what})" if what else ""
    if not all(math.isfinite(float(v)) for v in (*a, *b)):
        return False, f"a 95% interval is undefined{label}"
    if a[1] < b[0] or b[1] < a[0]:
        return DECIDED
    return False, (f"the 95% intervals [{a[0]:.3g}, {a[1]:.3g}] and [{b[0]:.3g}, {b[1]:.3g}] "
                   f"overlap{label}")


def difference_interval(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
    """The interval of ``a - b`` from the intervals of ``a`` and ``b`` (their ends subtracted
    crosswise: conservative, as if the two were independent and at their extremes)."""
    return float(a[0]) - float(b[1]), float(a[1]) - float(b[0])


def table_interval(table: pd.DataFrame, row: str, column: str) -> tuple[float, float]:
    """The 95% interval (``<column>_lo``, ``<column>_hi``) of ``table.at[row, column]``; NaNs
    where the table has none."""
    lo, hi = f"{column}_lo", f"{column}_hi"
    if lo not in table.columns or hi not in table.columns:
        return math.nan, math.nan
    return float(table.at[row, lo]), float(table.at[row, hi])


def trend_decides(values: Sequence[float], what: str = "levels") -> Decision:
    """Decided when Kendall's tau of ``values`` (finite ones, in their order) against their
    rank is significant at :data:`TREND_ALPHA`; the reason says how many levels there were and,
    where they are too few, that no tau on them could be."""
    y = np.asarray(values, dtype=np.float64)
    y = y[np.isfinite(y)]
    n = int(y.size)
    if n < 2:
        return False, f"{n} {what} with a value: no trend to test"
    best = float(sps.kendalltau(np.arange(n), np.arange(n)).pvalue)
    if best >= TREND_ALPHA:
        return False, (f"{n} {what}: even a perfectly monotone series of {n} has Kendall "
                       f"p = {best:.2g} >= {TREND_ALPHA}")
    p = float(sps.kendalltau(np.arange(n), y).pvalue)
    if not math.isfinite(p) or p >= TREND_ALPHA:
        return False, f"Kendall's tau over {n} {what} not significant (p = {p:.2g})"
    return DECIDED


def count_decides(count: float, needed: float, what: str) -> Decision:
    """Decided when ``count`` reaches ``needed``; else the reason names both."""
    if count >= needed:
        return DECIDED
    return False, f"{count:g} {what}, the rule needs at least {needed:g}"


def all_decide(decisions: Iterable[Decision]) -> Decision:
    """Decided when every one of ``decisions`` is; the reasons of those that are not, joined."""
    reasons = [r for ok, r in decisions if not ok]
    return (not reasons, "; ".join(reasons))


def statements_table(rows: Iterable[Sequence], columns: Sequence[str] = STATEMENT_COLUMNS[:4]
                     ) -> pd.DataFrame:
    """A statements table from rows of ``(*columns, (decidable, reason))``: ``columns``
    followed by ``decidable`` (bool) and ``reason`` (str, empty where decidable)."""
    body = []
    for row in rows:
        *values, (decidable, reason) = row
        body.append([*values, bool(decidable), "" if decidable else str(reason)])
    return pd.DataFrame(body, columns=[*columns, "decidable", "reason"])


def contradicted(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of a statements table that this run decides against the thesis (decidable and
    not holding)."""
    decidable = table["decidable"].astype(str).str.lower() == "true"
    holds = table["holds"].astype(str).str.lower() == "true"
    return table[decidable & ~holds]


def contradiction_note(table: pd.DataFrame) -> str:
    """A Markdown paragraph naming the claims this run decides against the thesis, or "" when
    there are none. A notebook shows it and goes on: on a synthetic world such a row is a
    finding about the small models and the world, not a failure of the code (the ci world's
    decidable rows are asserted by the tests instead, tests/test_ci_numbers.py)."""
    rows = contradicted(table)
    if rows.empty:
        return ""
    claims = "; ".join(f"*{c}* (thesis {t}, here {o})"
                       for c, t, o in zip(rows["claim"], rows["thesis"], rows["ours"],
                                          strict=True))
    return (f"**{len(rows)} of the {len(table)} comparisons are decided against the thesis on "
            f"this run**: {claims}. The intervals are disjoint, so these are findings of this "
            f"run, not noise.")


__all__ = ["DECIDED", "STATEMENT_COLUMNS", "TREND_ALPHA", "all_decide", "contradicted",
           "contradiction_note", "count_decides", "difference_interval", "intervals_decide",
           "statements_table", "table_interval", "trend_decides"]
