"""Progress bars: the one place the project makes them.

In a terminal, tqdm's text bar on stderr. In a notebook kernel, tqdm's widget when ipywidgets is
installed, else the text bar on stdout, so an executed report never opens with a warning or a red
stderr box (importing ``tqdm.auto`` without ipywidgets prints a ``TqdmWarning``).

The runner's terminal (:mod:`dreyeve.study.runner`): while a notebook runs under the runner, its
kernel's bars are also shown on the runner's terminal, whether or not the notebook shows them in
its report (the profiles' ``progress`` key decides that). The runner names a folder in the
environment variable :data:`MIRROR_ENV_VAR`; every bar made by :func:`progress_bar` in a
process that sees it writes its state there, one small JSON file per process
(:func:`read_mirrored`), at most every :data:`MIRROR_INTERVAL_S` seconds and when it closes.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

#: Folder where the bars of the processes that see it record their state (set by the runner).
MIRROR_ENV_VAR = "DREYEVE_PROGRESS_MIRROR"
#: Least seconds between two records of one bar (tqdm's own display interval).
MIRROR_INTERVAL_S = 0.5


def _in_kernel() -> bool:
    return "ipykernel" in sys.modules


def _mirror_dir() -> Path | None:
    folder = os.environ.get(MIRROR_ENV_VAR, "")
    return Path(folder) if folder else None


def _record(folder: Path, state: dict[str, Any]) -> None:
    """Write one process's bar state into ``folder`` (a rename: a reader never sees half)."""
    target = folder / f"{os.getpid()}.json"
    temporary = folder / f".{os.getpid()}.json.tmp"
    try:
        temporary.write_text(json.dumps(state), encoding="utf-8")
        os.replace(temporary, target)
    except OSError:  # the runner removed its folder (it is done): nothing is watching
        pass


def read_mirrored(folder: Path) -> dict[str, Any] | None:
    """The state of the most recently updated open bar recorded in ``folder``: ``desc``,
    ``n``, ``total`` (None when unknown), ``elapsed`` (s), ``updated`` (epoch s); None when
    no bar is open."""
    newest = None
    for path in folder.glob("[0-9]*.json"):
        try:
            state = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if not state.get("closed") and (newest is None or state["updated"] > newest["updated"]):
            newest = state
    return newest


def _mirrored_class(base: type) -> type:
    """``base`` (a tqdm class) whose displays are also recorded for the runner's terminal."""

    class Mirrored(base):
        _mirror_folder: Path | None = None
        _mirror_last = 0.0

        def _mirror(self, closed: bool = False) -> None:
            now = time.time()
            if self._mirror_folder is None or (not closed and
                                               now - self._mirror_last < MIRROR_INTERVAL_S):
                return
            self._mirror_last = now
            _record(self._mirror_folder, {
                "desc": self.desc, "n": self.n, "total": self.total,
                "elapsed": self.format_dict.get("elapsed", 0.0), "updated": now,
                "closed": closed})

        def display(self, *args: Any, **kwargs: Any):
            shown = None
            if not getattr(self, "_mirror_hidden", False):
                shown = super().display(*args, **kwargs)
            self._mirror()
            return shown

        def close(self) -> None:
            was_open = not self.disable
            super().close()  # its last display records the bar open once more
            if was_open:
                self._mirror(closed=True)

    return Mirrored


def _mirrored_bar(base: type, folder: Path, iterable, *, total, desc: str, hidden: bool,
                  **options: Any):
    cls = _mirrored_class(base)
    if hidden:  # the report shows no bar: tqdm counts and times it, drawing into nothing
        options = {**options, "file": _devnull()}
    options.setdefault("mininterval", MIRROR_INTERVAL_S)
    bar = cls.__new__(cls)
    bar._mirror_folder = folder
    bar._mirror_hidden = hidden
    cls.__init__(bar, iterable, total=total, desc=desc, **options)
    return bar


_null_stream = None


def _devnull():
    """One stream into ``os.devnull`` per process, for the bars the report does not show."""
    global _null_stream
    if _null_stream is None:
        _null_stream = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - kept open
    return _null_stream


def progress_bar(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
                 enabled: bool = True, **options: Any):
    """A tqdm bar over ``iterable`` (or a manual one of ``total`` steps); silent when disabled
    (but still recorded for the runner's terminal while a runner watches, see the module
    docstring)."""
    from tqdm.std import tqdm

    folder = _mirror_dir()
    if enabled and _in_kernel():
        try:
            import ipywidgets  # noqa: F401
        except ImportError:
            if folder is not None:
                return _mirrored_bar(tqdm, folder, iterable, total=total, desc=desc,
                                     hidden=False, file=sys.stdout, **options)
            return tqdm(iterable, total=total, desc=desc, file=sys.stdout, **options)
        from tqdm.notebook import tqdm as notebook_tqdm

        if folder is not None:
            return _mirrored_bar(notebook_tqdm, folder, iterable, total=total, desc=desc,
                                 hidden=False, **options)
        return notebook_tqdm(iterable, total=total, desc=desc, **options)
    if folder is not None:
        return _mirrored_bar(tqdm, folder, iterable, total=total, desc=desc,
                             hidden=not enabled, **options)
    return tqdm(iterable, total=total, desc=desc, disable=not enabled, **options)
