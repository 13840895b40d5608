"""Thesis Table 3.8 (notebook 08): every predictor's CC / KLD / IG on the test frames and the
acting sub-sequences, what kind of row it is and the thesis's values of the row it stands for
(:data:`TABLE_3_8_ROWS`, :func:`table_3_8`), and Sec. 3.3.3's claims about it
(:func:`competitor_statements`)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd

from ... import thesis
from ...competitors.bottom_up import STAND_INS
from ...evaluation import protocol as protocol_module
from ...study import statements

# --------------------------------------------------------------------------------------------
# Table 3.8

#: Our predictor names -> (kind of row, the Table 3.8 row of the thesis it stands for).
TABLE_3_8_ROWS: dict[str, tuple[str, str]] = {
    "gaussian": ("baseline", "gaussian"),
    "mean_train_gt": ("baseline", "mean_train_gt"),
    **{name: ("unsupervised bottom-up stand-in (not the cited method)", row)
       for name, row in STAND_INS.items()},
    "mlnet": ("re-implementation: MLNet-like (idea of the paper, small)", "mlnet"),
    "rmdn": ("re-implementation: RMDN-like (idea of the paper, small)", "rmdn"),
    "palazzi_2017": ("this project's Sec. 3.2 model (notebook 06)", "palazzi_2017"),
    "multi_branch": ("this project's multi-branch model (notebook 07)", "multi_branch"),
    "expected_map": ("ceiling: the synthetic driver model's expected map", ""),
}


def table_3_8(per_frame: Mapping[str, pd.DataFrame], *, n_boot: int, seed: int) -> pd.DataFrame:
    """Table 3.8: one row per predictor (in the order of :data:`TABLE_3_8_ROWS`, others after),
    CC / KLD / IG on the test frames and the acting sub-sequences with 95% bootstrap intervals,
    ``kind``, ``thesis_row`` and the thesis's values of that row as ``<col>_thesis``."""
    order = [n for n in TABLE_3_8_ROWS if n in per_frame] + \
        [n for n in per_frame if n not in TABLE_3_8_ROWS]
    table = protocol_module.results_table({n: per_frame[n] for n in order},
                                          protocol_module.TABLE_3_8_COLUMNS, n_boot=n_boot,
                                          seed=seed)
    table.index.name = "model"
    table.insert(0, "kind", [TABLE_3_8_ROWS.get(n, ("beyond the thesis", ""))[0] for n in order])
    rows = [TABLE_3_8_ROWS.get(n, ("", ""))[1] for n in order]
    table.insert(1, "thesis_row", rows)
    for column in thesis.TABLE_3_8.columns:
        table[f"{column}_thesis"] = [thesis.TABLE_3_8.at[r, column]
                                     if r in thesis.TABLE_3_8.index else math.nan for r in rows]
    return table


def _better(column: str, a: float, b: float) -> bool:
    return bool(a < b) if column.startswith("kld") else bool(a > b)


def competitor_statements(table: pd.DataFrame, near_mean: pd.DataFrame | None = None, *,
                          model: str = "multi_branch",
                          converged: Mapping[str, tuple[bool, str]] | None = None
                          ) -> pd.DataFrame:
    """Sec. 3.3.3's claims about Table 3.8 against ``table`` (:func:`table_3_8`) and the RMDN
    check ``near_mean`` (:func:`dreyeve.competitors.rmdn.kld_to_reference`).

    Rules: "best on all test sequences" / "on acting": ``model`` better than every other row in
    each of CC, KLD, IG; "RMDN beats MLNet in KLD and IG"; "RMDN close to the mean": its mean
    KLD to the mean training map below its KLD to the ground truth; "bottom-up far behind":
    every stand-in's CC below the learned models' (MLNet, RMDN, ``model``).

    Decidable (:mod:`dreyeve.study.statements`) where the trained rows the claim is about have
    converged (``converged``: trained row -> decision, as
    :func:`dreyeve.experiments.notebook_models.comparison_convergence`; a trained row missing
    from it has not) and the compared rows' 95% intervals are disjoint: ``model`` and the best
    other row; RMDN and MLNet; the best stand-in and the weakest learned model.

    Returns: DataFrame ``claim, thesis, ours, holds, decidable, reason``.
    """
    ref = thesis.TABLE_3_8
    learned_rows = {"mlnet", "rmdn", "palazzi_2017", model}
    decisions = dict(converged or {})

    def trained_ok(*names: str) -> list[tuple[bool, str]]:
        return [decisions.get(n, (False, f"whether {n} converged is not known"))
                for n in names if n in learned_rows]

    def apart(a: str, b: str, column: str) -> tuple[bool, str]:
        return statements.intervals_decide(statements.table_interval(table, a, column),
                                           statements.table_interval(table, b, column),
                                           f"{a} vs {b} in {column}")

    rows = []
    others = [n for n in table.index if n != model]
    for subset in ("", "_acting"):
        for metric in ("cc", "kld", "ig"):
            column = f"{metric}{subset}"
            values = table[column].drop(index=model).dropna()
            if values.empty:
                continue
            best = values.idxmin() if metric == "kld" else values.idxmax()
            label = "acting sub-sequences" if subset else "test sequences"
            rest = ref[column].drop(index="multi_branch")
            next_best = rest.min() if metric == "kld" else rest.max()
            rows.append((f"multi-branch is the best model on the {label} in {metric.upper()} "
                         f"(Table 3.8)",
                         f"{ref.at['multi_branch', column]:.2f} (next best {next_best:.2f})",
                         f"{table.at[model, column]:.3f} vs {best} {values[best]:.3f}",
                         all(_better(column, table.at[model, column], table.at[o, column])
                             for o in others if np.isfinite(table.at[o, column])),
                         statements.all_decide([*trained_ok(model, best),
                                                apart(model, best, column)])))
    if {"rmdn", "mlnet"} <= set(table.index):
        for metric in ("kld", "ig"):
            rows.append((f"RMDN outperforms MLNet in {metric.upper()} (Table 3.8)",
                         f"{ref.at['rmdn', metric]:.2f} vs {ref.at['mlnet', metric]:.2f}",
                         f"{table.at['rmdn', metric]:.3f} vs {table.at['mlnet', metric]:.3f}",
                         _better(metric, table.at["rmdn", metric], table.at["mlnet", metric]),
                         statements.all_decide([*trained_ok("rmdn", "mlnet"),
                                                apart("rmdn", "mlnet", metric)])))
    if near_mean is not None and "rmdn" in near_mean.index:
        r = near_mean.loc["rmdn"]
        rows.append(("RMDN's predictions sit closer to the mean training map than to the ground "
                     "truth (mean KLD, Sec. 3.3.3)",
                     f"KLD to the mean {thesis.RMDN_KLD_TO_MEAN:.2f} vs to the GT "
                     f"{ref.at['rmdn', 'kld']:.2f}",
                     f"{r['kld_to_mean']:.3f} vs {r['kld_to_ground_truth']:.3f}",
                     bool(r["closer_to_mean"]), statements.all_decide(trained_ok("rmdn"))))
    stand_ins = [n for n in STAND_INS if n in table.index]
    learned = [n for n in ("mlnet", "rmdn", model) if n in table.index]
    if stand_ins and learned:
        top_name = max(stand_ins, key=lambda n: table.at[n, "cc"])
        low_name = min(learned, key=lambda n: table.at[n, "cc"])
        top, low = table.at[top_name, "cc"], table.at[low_name, "cc"]
        rows.append(("the bottom-up approaches are far behind the learned models (CC, Table 3.8)",
                     f"CC at most {ref.loc[list(STAND_INS.values()), 'cc'].max():.2f} vs at "
                     f"least {ref.loc[['mlnet', 'rmdn', 'multi_branch'], 'cc'].min():.2f}",
                     f"CC at most {top:.3f} (stand-ins) vs at least {low:.3f}",
                     bool(top < low),
                     statements.all_decide([*trained_ok(*learned),
                                            apart(top_name, low_name, "cc")])))
    return statements.statements_table(rows)
