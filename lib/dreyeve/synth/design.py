"""The 74-run design of the DR(eye)VE dataset (thesis Tables 3.3 and 3.4).

``DESIGN`` is a tuple of :class:`RunDesign` records, one per run, in run order. Values are spelled
as in the released ``dr(eye)ve_design.txt`` (``Morning``/``Evening``/``Night``,
``Sunny``/``Cloudy``/``Rainy``, ``Countryside``/``Highway``/``Downtown``, ``D1``..``D8``,
``training_set``/``test_set``).
"""

from __future__ import annotations

from typing import NamedTuple

from .. import thesis


class RunDesign(NamedTuple):
    """One row of the design table."""

    run: int
    time_of_day: str
    weather: str
    landscape: str
    driver: str
    split: str  # "training_set" or "test_set"


_SET_NAME = {"train": "training_set", "test": "test_set"}


def _parse() -> tuple[RunDesign, ...]:
    """The thesis's Tables 3.3/3.4 (:data:`dreyeve.thesis.DESIGN_ROWS`), spelled as the file."""
    return tuple(RunDesign(run, tod, weather, landscape, driver, _SET_NAME[split])
                 for run, tod, weather, landscape, driver, split in thesis.DESIGN_ROWS)


#: The 74 runs, in run order (``DESIGN[r - 1].run == r``).
DESIGN: tuple[RunDesign, ...] = _parse()
N_RUNS = len(DESIGN)
LANDSCAPES = ("Countryside", "Downtown", "Highway")


def design_of(run: int) -> RunDesign:
    """Design record of a run (1..74)."""
    if not 1 <= run <= N_RUNS:
        raise ValueError(f"run must be in 1..{N_RUNS}, got {run}")
    return DESIGN[run - 1]


def design_text() -> str:
    """Content of ``dr(eye)ve_design.txt``: one tab-separated line per run, no header."""
    return "".join(
        f"{d.run:02d}\t{d.time_of_day}\t{d.weather}\t{d.landscape}\t{d.driver}\t{d.split}\n"
        for d in DESIGN
    )


def landscape_slot(run: int) -> tuple[int, int]:
    """(index of the run among the runs of its landscape, number of such runs) in DESIGN."""
    land = design_of(run).landscape
    same = [d.run for d in DESIGN if d.landscape == land]
    return same.index(run), len(same)
