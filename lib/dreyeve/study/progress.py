"""Progress bars: the one place the project makes them.

In a terminal, tqdm's text bar on stderr. In a notebook kernel, tqdm's widget when ipywidgets is
installed, else the text bar on stdout, so an executed report never opens with a warning or a red
stderr box (importing ``tqdm.auto`` without ipywidgets prints a ``TqdmWarning``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any


def _in_kernel() -> bool:
    return "ipykernel" in sys.modules


def progress_bar(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
                 enabled: bool = True, **options: Any):
    """A tqdm bar over ``iterable`` (or a manual one of ``total`` steps); silent when disabled."""
    if enabled and _in_kernel():
        try:
            import ipywidgets  # noqa: F401
        except ImportError:
            from tqdm.std import tqdm

            return tqdm(iterable, total=total, desc=desc, file=sys.stdout, **options)
        from tqdm.notebook import tqdm as notebook_tqdm

        return notebook_tqdm(iterable, total=total, desc=desc, **options)
    from tqdm.std import tqdm

    return tqdm(iterable, total=total, desc=desc, disable=not enabled, **options)
