"""The ablation of the multi-branch model (thesis Table 3.9) and, beyond the thesis, the same
ablation with the segmentation branch trained on other segmentation inputs.

* Rows I, F, S, I+F, I+S, F+S, I+F+S (:func:`dreyeve.models.branch_combinations`): the
  fine-tuned multi-branch model with the other branches disabled, its prediction the
  normalised ReLU of the summed outputs of the kept branches (as the model combines them:
  :meth:`dreyeve.models.MultiBranch.predict` with ``branches=``), every row evaluated by the
  same harness on the test runs and the acting sub-sequences. I+F+S is the model itself (the
  table of its own evaluation, served from the evaluation cache).
* Segmentation variants: the segmentation branch trained again on another source
  (``oracle``: the synthetic world's exact labels; ``degraded``: those labels degraded like a
  real network's output, the profile's default), the multi-branch model fine-tuned again from
  the same RGB and flow branches and that segmentation branch (Alg. 1), and the ablation
  repeated: does better segmentation change the semantic branch's contribution?
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
import torch

from .. import data, thesis
from ..evaluation import protocol as protocol_module
from ..models.layers import normalise_maps
from ..models.multibranch import BRANCHES, branch_combinations, combination_name
from ..preprocess.clips import ClipDataset, ClipSpec
from ..study import statements
from ..training.loop import TrainConfig, collate
from ..training.predictor import ModelPredictor
from ..training.recipes import predictor_for
from ..training.store import TrainedModel, train_model

#: Table 3.9's rows, in its order.
ABLATION_ROWS = tuple(combination_name(c) for c in branch_combinations(BRANCHES))
#: The rows a segmentation variant needs for :func:`segmentation_comparison`'s gains (the others
#: are skipped there to save their evaluations).
VARIANT_ROWS = ("I", "S", "I+F", "I+F+S")
#: The scores the ablation's rows are evaluated with (Table 3.9's; the harness's other columns
#: are left NaN for them, which saves about 60% of their evaluation).
ABLATION_METRICS = ("cc", "kld", "ig")
#: The columns compared when a branch's contribution is measured (higher is better for CC and
#: IG, lower for KLD).
CONTRIBUTION_COLUMNS = ("cc", "kld", "ig", "cc_acting", "kld_acting", "ig_acting")


def evaluate_ablation(dataset: data.Dataset, multibranch: TrainedModel, *,
                      baseline_map: np.ndarray,
                      test_protocol: protocol_module.Protocol = protocol_module.Protocol(),
                      batch_size: int = 16, full_name: str | None = None, prefix: str = "",
                      rows: Sequence[str] | None = None, full_from_branches: bool = False,
                      metrics: Sequence[str] | None = ABLATION_METRICS,
                      progress: bool = False) -> dict[str, pd.DataFrame]:
    """Per-frame tables of the Table 3.9 rows ``rows`` (default: every one, ``I`` ...
    ``I+F+S``) of ``multibranch``.

    The full combination is evaluated as the predictor ``full_name`` (default: the trained
    model's name, as :func:`dreyeve.training.predictor_for` names it, so notebook 07's
    evaluation of the model is served from the cache): all branches, the model's own
    prediction; the others as ``<prefix><row>``; every table comes from
    :func:`dreyeve.evaluation.protocol.evaluate_many` (cached; the rows not cached scored in one
    pass over the ground truth).

    ``full_from_branches``: the full combination too is summed from the branches' shared
    outputs (as ``<prefix>I+F+S``), for a model whose own evaluation is not cached: the same
    maps as the model's prediction to float32 rounding, without a second forward pass.
    ``metrics``: the score columns computed (:func:`dreyeve.evaluation.protocol.evaluate_many`;
    None: all of them); a table cached with every column is served as it is.
    """
    full = predictor_for(multibranch, dataset, name=full_name, batch_size=batch_size)
    outputs = BranchOutputs(full)
    predictors = {}
    for combo in branch_combinations(tuple(multibranch.model.branches)):
        row = combination_name(combo)
        if rows is not None and row not in rows:
            continue
        whole = len(combo) == len(multibranch.model.branches)
        predictors[row] = (full if whole and not full_from_branches else
                           SubsetPredictor(name=f"{prefix}{row}", outputs=outputs, branches=combo))
    return protocol_module.evaluate_many(dataset, predictors, baseline_map=baseline_map,
                                         protocol=test_protocol, metrics=metrics,
                                         progress=progress)


class BranchOutputs:
    """Every branch's raw refined output (before the sum and its ReLU) on the test samples of
    each run, computed once per run and kept, so that the ablation's rows share one forward
    pass of each branch instead of running the model again for every subset.

    ``run_outputs(number)`` -> branch -> (N, F, F) float32, with ``frames(number)`` the samples'
    last frames in the same order.
    """

    def __init__(self, predictor: ModelPredictor):
        self.predictor = predictor
        self._outputs: dict[int, dict[str, np.ndarray]] = {}
        self._frames: dict[int, dict[int, int]] = {}

    def _compute(self, number: int) -> None:
        p = self.predictor
        clips = ClipDataset(p.dataset_root, p.split, p.spec, runs=[number], augment=False)
        device = next(p.model.parameters()).device
        parts: dict[str, list[np.ndarray]] = {name: [] for name in p.model.branches}
        p.model.eval()
        with torch.inference_mode():
            for start in range(0, len(clips), p.batch_size):
                batch = collate(clips, range(start, min(start + p.batch_size, len(clips))),
                                device)
                for name, branch in p.model.branches.items():
                    full = branch(batch, crop=False)["full"][:, 0]
                    parts[name].append(full.to("cpu", torch.float32).numpy())
        self._outputs[number] = {name: np.concatenate(chunks) for name, chunks in parts.items()}
        self._frames[number] = {int(frame): i for i, (_, frame) in enumerate(clips.samples)}

    def sample(self, number: int, frame: int) -> tuple[dict[str, np.ndarray], int]:
        """The run's outputs and the row of ``frame`` in them."""
        if number not in self._outputs:
            self._compute(number)
        try:
            return self._outputs[number], self._frames[number][int(frame)]
        except KeyError:
            raise KeyError(f"{self.predictor.name}: frame {frame} of run {number:02d} is not a "
                           f"{self.predictor.split} sample (no full clip ends there)") from None


@dataclasses.dataclass
class SubsetPredictor:
    """One Table 3.9 row from shared :class:`BranchOutputs`: the normalised ReLU of the summed
    outputs of ``branches``, the same map as ``MultiBranch.predict(batch, branches=...)``."""

    name: str
    outputs: BranchOutputs
    branches: tuple[str, ...]
    version: str = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        self.branches = tuple(self.branches)
        self.version = f"{self.outputs.predictor.version}:{'+'.join(self.branches)}"

    def predict(self, run: data.Run, frame: int) -> np.ndarray:
        outputs, row = self.outputs.sample(run.number, frame)
        summed = torch.from_numpy(sum(outputs[b][row] for b in self.branches))
        return normalise_maps(torch.relu(summed)[None, None])[0, 0].numpy()


def table_3_9(per_frame: Mapping[str, pd.DataFrame], *, n_boot: int, seed: int) -> pd.DataFrame:
    """Table 3.9: per row CC / KLD / IG on the test frames and the acting sub-sequences with
    95% bootstrap intervals (``_lo``, ``_hi``), the thesis's values in ``<col>_thesis``."""
    table = protocol_module.results_table(dict(per_frame), protocol_module.TABLE_3_8_COLUMNS,
                                          n_boot=n_boot, seed=seed)
    table = table.reindex([r for r in ABLATION_ROWS if r in table.index])
    table.index.name = "branches"
    return protocol_module.with_thesis_columns(table, thesis.TABLE_3_9)


def train_segmentation_variant(dataset: data.Dataset, spec: ClipSpec, *, source: str,
                               branches: Mapping[str, TrainedModel], multibranch: TrainedModel,
                               branch_config: TrainConfig, finetune_config: TrainConfig,
                               processes: int = 1, workers: int | None = None,
                               progress: bool = True) -> tuple[TrainedModel, TrainedModel]:
    """Alg. 1 with the segmentation branch trained on ``source`` (a
    :mod:`dreyeve.preprocess.segmentation` kind): that branch trained alone with the settings of
    ``branches["seg"]``, then a multi-branch model with the settings of ``multibranch``,
    initialised from ``branches``' RGB and flow branches and the new one and fine-tuned end to
    end (both cached like every model; with the profile's own source this is the profile's own
    model, served from the cache).

    Returns: the segmentation branch and the fine-tuned multi-branch model.
    """
    variant = dataclasses.replace(spec, segmentation_source=source)
    seg = train_model("branch_seg", dataset=dataset, spec=variant,
                      settings=dict(branches["seg"].settings), config=branch_config,
                      processes=processes, workers=workers, progress=progress)
    init = {m: (seg if m == "seg" else branches[m]) for m in BRANCHES}
    multi = train_model("multibranch", dataset=dataset, spec=variant,
                        settings=dict(multibranch.settings), config=finetune_config, init=init,
                        processes=processes, workers=workers, progress=progress)
    return seg, multi


def _better(column: str, a: float, b: float) -> bool:
    """Whether value ``a`` is better than ``b`` in ``column``."""
    return bool(a < b) if column.startswith("kld") else bool(a > b)


def gain(table: pd.DataFrame, column: str, with_: str, without: str) -> float:
    """Improvement of row ``with_`` over row ``without`` in ``column``, signed so that a
    positive value is better (KLD: ``without - with_``; CC and IG: ``with_ - without``); NaN
    when a row is absent."""
    if with_ not in table.index or without not in table.index:
        return float("nan")
    a, b = float(table.at[with_, column]), float(table.at[without, column])
    return b - a if column.startswith("kld") else a - b


def segmentation_comparison(tables: Mapping[str, pd.DataFrame],
                            columns: Sequence[str] = CONTRIBUTION_COLUMNS) -> pd.DataFrame:
    """The semantic branch's contribution under each segmentation variant: per variant
    (``segmentation``) and column, the S branch alone, the gain of I+F+S over I+F (S added to
    the other two) and the gain of I+F over I (motion added to the image), each signed so that
    positive is better.

    Args:
        tables: variant name -> its :func:`table_3_9`.
    """
    rows = []
    for variant, table in tables.items():
        for column in columns:
            if column not in table.columns:
                continue
            rows.append({"segmentation": variant, "metric": column,
                         "S_alone": float(table.at["S", column]),
                         "I_alone": float(table.at["I", column]),
                         "gain_S_over_IF": gain(table, column, "I+F+S", "I+F"),
                         "gain_F_over_I": gain(table, column, "I+F", "I"),
                         "gain_S_over_I": gain(table, column, "I+S", "I")})
    return pd.DataFrame(rows).set_index(["segmentation", "metric"])


def _size_interval(interval: tuple[float, float]) -> tuple[float, float]:
    """The interval of ``|x|`` for ``x`` in ``interval`` (0 at its low end when it holds 0)."""
    lo, hi = abs(interval[0]), abs(interval[1])
    return (0.0 if interval[0] <= 0 <= interval[1] else min(lo, hi)), max(lo, hi)


def gain_interval(table: pd.DataFrame, column: str, with_: str, without: str
                  ) -> tuple[float, float]:
    """The 95% interval of :func:`gain` from the two rows' intervals
    (:func:`dreyeve.study.statements.difference_interval`: conservative)."""
    a = statements.table_interval(table, with_, column)
    b = statements.table_interval(table, without, column)
    return statements.difference_interval(b, a) if column.startswith("kld") else \
        statements.difference_interval(a, b)


def ablation_statements(table: pd.DataFrame,
                        comparison: pd.DataFrame | None = None, *,
                        converged: tuple[bool, str] | None = None) -> pd.DataFrame:
    """Sec. 3.3.3's claims about Table 3.9 against this run's ``table`` (:func:`table_3_9`),
    and (with ``comparison``, :func:`segmentation_comparison` holding ``degraded`` and
    ``oracle``) whether better segmentation raises the semantic branch's contribution.

    Rules: "the RGB branch plays a major role": I is the best single branch in CC and KLD on the
    test frames; "motion is beneficial": I+F better than I in KLD on the test frames and on the
    acting frames; "clearer on acting": the KLD gain of I+F over I is larger on the acting
    frames; "segmentation adds little": the KLD gain of I+F+S over I+F is smaller in size than
    that of I+F over I; "better segmentation helps S": the oracle's gain of I+F+S over I+F in
    KLD exceeds the degraded one's.

    Decidable (:mod:`dreyeve.study.statements`) where the multi-branch model the rows come from
    has converged (``converged``: its decision, as
    :func:`dreyeve.experiments.summaries.convergence` gives it; None: not known) and the
    compared values' 95% intervals are disjoint (a gain's interval from its two rows',
    :func:`gain_interval`); the segmentation comparison has no intervals and is not decided.

    Returns: DataFrame ``claim, thesis, ours, holds, decidable, reason``.
    """
    ref = thesis.TABLE_3_9
    singles = ["I", "F", "S"]
    trained = converged if converged is not None else (
        False, "whether the multi-branch model converged is not known")

    def apart(a: str, b: str, column: str) -> tuple[bool, str]:
        return statements.intervals_decide(statements.table_interval(table, a, column),
                                           statements.table_interval(table, b, column),
                                           f"{a} vs {b} in {column}")

    rows = []
    best_cc = max(singles, key=lambda r: table.at[r, "cc"])
    best_kld = min(singles, key=lambda r: table.at[r, "kld"])
    runner_cc = max((r for r in singles if r != best_cc), key=lambda r: table.at[r, "cc"])
    runner_kld = min((r for r in singles if r != best_kld), key=lambda r: table.at[r, "kld"])
    rows.append(("the RGB branch plays a major role: I is the best single branch (Table 3.9)",
                 f"CC {ref.at['I', 'cc']:.3f} / {ref.at['F', 'cc']:.3f} / "
                 f"{ref.at['S', 'cc']:.3f} (I / F / S)",
                 f"CC {table.at['I', 'cc']:.3f} / {table.at['F', 'cc']:.3f} / "
                 f"{table.at['S', 'cc']:.3f}; best CC {best_cc}, best KLD {best_kld}",
                 best_cc == "I" and best_kld == "I",
                 statements.all_decide([trained, apart(best_cc, runner_cc, "cc"),
                                        apart(best_kld, runner_kld, "kld")])))
    for subset, label in (("", "test frames"), ("_acting", "acting frames")):
        column = f"kld{subset}"
        rows.append((f"the motion branch improves on the image branch ({label}, I+F vs I, KLD)",
                     f"KLD {ref.at['I+F', column]:.3f} vs {ref.at['I', column]:.3f}",
                     f"KLD {table.at['I+F', column]:.3f} vs {table.at['I', column]:.3f}",
                     _better(column, table.at["I+F", column], table.at["I", column]),
                     statements.all_decide([trained, apart("I+F", "I", column)])))
    g_test, g_acting = gain(table, "kld", "I+F", "I"), gain(table, "kld_acting", "I+F", "I")
    rows.append(("motion's gain is clearer on the acting sub-sequences (KLD gain of I+F over I)",
                 f"{gain(ref, 'kld', 'I+F', 'I'):.3f} test, "
                 f"{gain(ref, 'kld_acting', 'I+F', 'I'):.3f} acting",
                 f"{g_test:.3f} test, {g_acting:.3f} acting", bool(g_acting > g_test),
                 statements.all_decide([trained, statements.intervals_decide(
                     gain_interval(table, "kld_acting", "I+F", "I"),
                     gain_interval(table, "kld", "I+F", "I"), "the two gains")])))
    g_s = gain(table, "kld", "I+F+S", "I+F")
    s_iv, f_iv = gain_interval(table, "kld", "I+F+S", "I+F"), gain_interval(table, "kld", "I+F", "I")
    rows.append(("the semantic branch adds little beyond I+F (its KLD gain smaller than "
                 "motion's)",
                 f"{gain(ref, 'kld', 'I+F+S', 'I+F'):.3f} vs {gain(ref, 'kld', 'I+F', 'I'):.3f}",
                 f"{g_s:.3f} vs {g_test:.3f}", bool(abs(g_s) < abs(g_test)),
                 statements.all_decide([trained, statements.intervals_decide(
                     _size_interval(s_iv), _size_interval(f_iv), "the two gains' sizes")])))
    if comparison is not None and {"degraded", "oracle"} <= set(
            comparison.index.get_level_values("segmentation")):
        o = comparison.at[("oracle", "kld"), "gain_S_over_IF"]
        d = comparison.at[("degraded", "kld"), "gain_S_over_IF"]
        rows.append(("better segmentation raises the semantic branch's contribution (KLD gain "
                     "of I+F+S over I+F, oracle vs degraded segmentation; the thesis expects it)",
                     "expected, not measured", f"{o:.3f} vs {d:.3f}", bool(o > d),
                     (False, "the two gains come without intervals")))
    return statements.statements_table(rows)


__all__ = ["ABLATION_ROWS", "CONTRIBUTION_COLUMNS", "VARIANT_ROWS", "ablation_statements",
           "evaluate_ablation", "gain", "gain_interval", "segmentation_comparison", "table_3_9", "train_segmentation_variant"]
