"""The 74-run design of the DR(eye)VE dataset (thesis Tables 3.3 and 3.4) as the generator uses it.

``DESIGN`` is a tuple of :class:`dreyeve.data.RunDesign` records (the reader's own type, split
``train``/``test``), one per run, in run order; :func:`design_text` spells them as the released
``dr(eye)ve_design.txt`` does (``training_set``/``test_set``).
"""

from __future__ import annotations

from .. import thesis
from ..data import LANDSCAPES, SET_NAMES, RunDesign

#: The 74 runs, in run order (``DESIGN[r - 1].run == r``).
DESIGN: tuple[RunDesign, ...] = tuple(
    RunDesign(run=run, time_of_day=tod, weather=weather, landscape=landscape, driver=driver,
              split=split)
    for run, tod, weather, landscape, driver, split in thesis.DESIGN_ROWS)
N_RUNS = len(DESIGN)

__all__ = ["DESIGN", "LANDSCAPES", "N_RUNS", "RunDesign", "design_of", "design_text",
           "landscape_slot"]


def design_of(run: int) -> RunDesign:
    """Design record of a run (1..74)."""
    if not 1 <= run <= N_RUNS:
        raise ValueError(f"run must be in 1..{N_RUNS}, got {run}")
    return DESIGN[run - 1]


def design_text() -> str:
    """Content of ``dr(eye)ve_design.txt``: one tab-separated line per run, no header."""
    return "".join(
        f"{d.run:02d}\t{d.time_of_day}\t{d.weather}\t{d.landscape}\t{d.driver}\t"
        f"{SET_NAMES[d.split]}\n"
        for d in DESIGN
    )


def landscape_slot(run: int) -> tuple[int, int]:
    """(index of the run among the runs of its landscape, number of such runs) in DESIGN."""
    land = design_of(run).landscape
    same = [d.run for d in DESIGN if d.landscape == land]
    return same.index(run), len(same)
