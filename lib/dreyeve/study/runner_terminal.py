"""What the runner's terminal shows while a notebook runs (:mod:`dreyeve.study.runner`).

Two modes, chosen per run:

* **live** (the runner's standard output is a terminal): a status block redrawn in place a few
  times a second, ``[ci 8/15] 07_multibranch: cell 12/40, 1 min 05 s (last run 1 min 40 s)``,
  and below it the tqdm bar of the stage the notebook is in, drawn from the state the kernel's
  bars record (:mod:`dreyeve.study.progress`, :data:`~dreyeve.study.progress.MIRROR_ENV_VAR`);
  the block is cleared when the notebook ends and its one result line printed in its place;
* **plain** (a pipe or a file): the start line ``[ci 8/15] 07_multibranch ...`` and the result
  line, nothing in between, so that a log holds two lines per notebook.

Cells are counted as code cells (papermill's injected-parameters cell included), through a
papermill engine (:class:`WatchedEngine`, registered as :data:`ENGINE_NAME`) whose notebook
manager reports each cell it starts.
"""

from __future__ import annotations

import shutil
import sys
import threading
import time
from pathlib import Path
from typing import Any, TextIO

from . import progress, results

#: The papermill engine the runner executes notebooks with.
ENGINE_NAME = "dreyeve-watched"
#: Seconds between two redraws of the live block.
REDRAW_INTERVAL_S = 0.25

_CLEAR_LINE = "\x1b[K"
_UP = "\x1b[1A"
_CLEAR_BELOW = "\x1b[J"


class NotebookStatus:
    """The terminal's view of one notebook: start, cells, stage bars, result."""

    def __init__(self, step: str, *, estimate_s: float | None, live: bool,
                 mirror_dir: Path | None = None, stream: TextIO | None = None):
        self.step, self.estimate_s, self.live = step, estimate_s, live
        self.mirror_dir = mirror_dir
        self.stream = stream or sys.stdout
        self.cell_number, self.cell_total = 0, 0
        self.phase = ""  # what happens outside the cells
        self._started = time.perf_counter()
        self._drawn = 0  # lines of the live block now on the screen
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- what the runner and the engine call

    def start(self) -> None:
        self._started = time.perf_counter()
        if not self.live:
            print(f"{self.step} ...", file=self.stream, flush=True)
            return
        self._draw()
        self._thread = threading.Thread(target=self._redraw, name="runner-terminal",
                                        daemon=True)
        self._thread.start()

    def cell(self, number: int, total: int) -> None:
        """The notebook started its ``number``-th code cell of ``total``."""
        self.cell_number, self.cell_total = number, total

    def rendering(self) -> None:
        """The notebook has run; its reports are being rendered."""
        self.phase = "rendering its reports"

    def finish(self, line: str) -> None:
        """Stop redrawing, clear the block, print the notebook's result ``line``."""
        self.stop()
        print(line, file=self.stream, flush=True)

    def stop(self) -> None:
        """Stop redrawing and clear the block (again: nothing happens)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        with self._lock:
            self._clear()

    # -- drawing

    def lines(self) -> list[str]:
        """The live block's lines now (the status, then the stage bar when there is one)."""
        width = max(40, shutil.get_terminal_size((100, 24)).columns - 1)
        elapsed = time.perf_counter() - self._started
        status = f"{self.step}: "
        status += (f"{self.phase}, " if self.phase
                   else f"cell {self.cell_number}/{self.cell_total}, " if self.cell_total
                   else "starting its kernel, ")
        status += results.format_duration(elapsed)
        status += (f" (last run {results.format_duration(self.estimate_s)})"
                   if self.estimate_s is not None else " (no earlier run to compare)")
        out = [status[:width]]
        bar = progress.read_mirrored(self.mirror_dir) if self.mirror_dir else None
        if bar is not None:
            from tqdm.std import tqdm

            running = bar["elapsed"] + max(0.0, time.time() - bar["updated"])
            meter = tqdm.format_meter(bar["n"], bar["total"], running, ncols=width - 2,
                                      prefix=bar["desc"] or "")
            if not self.phase:
                out.append(f"  {meter}"[:width])
        return out

    def _clear(self) -> None:
        if self._drawn:
            self.stream.write("\r" + _UP * (self._drawn - 1) + _CLEAR_BELOW)
            self.stream.flush()
            self._drawn = 0

    def _draw(self) -> None:
        with self._lock:
            block = self.lines()
            self.stream.write("\r" + _UP * max(0, self._drawn - 1)
                              + "\n".join(line + _CLEAR_LINE for line in block) + _CLEAR_BELOW)
            self.stream.flush()
            self._drawn = len(block)

    def _redraw(self) -> None:
        while not self._stop.wait(REDRAW_INTERVAL_S):
            self._draw()


def _watched_engine() -> type:
    """A papermill engine: nbclient's, its notebook manager also telling
    :attr:`WatchedEngine.status` which code cell starts."""
    from papermill.engines import NBClientEngine

    class WatchedEngine(NBClientEngine):
        status: NotebookStatus | None = None

        @classmethod
        def execute_managed_notebook(cls, nb_man, kernel_name, **kwargs: Any):
            status = cls.status
            if status is not None:
                code = [i for i, c in enumerate(nb_man.nb.cells) if c.cell_type == "code"]
                number = {index: k for k, index in enumerate(code, start=1)}
                started = nb_man.cell_start

                def cell_start(cell, cell_index=None, **options: Any):
                    started(cell, cell_index, **options)
                    if cell_index in number:
                        status.cell(number[cell_index], len(code))

                nb_man.cell_start = cell_start
            return super().execute_managed_notebook(nb_man, kernel_name, **kwargs)

    return WatchedEngine


_engine: type | None = None


def engine(status: NotebookStatus | None) -> str:
    """Register the watched engine (once), point it at ``status``; returns its name."""
    global _engine
    from papermill.engines import papermill_engines

    if _engine is None:
        _engine = _watched_engine()
        papermill_engines.register(ENGINE_NAME, _engine)
    _engine.status = status
    return ENGINE_NAME


def last_durations(manifest: dict[str, Any]) -> dict[str, float]:
    """Seconds each notebook took in the last run that finished it ``ok`` (from a manifest)."""
    return {name: float(entry["duration_s"])
            for name, entry in (manifest.get("notebooks") or {}).items()
            if entry.get("status") == "ok" and entry.get("duration_s") is not None}
