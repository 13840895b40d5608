"""Helpers the notebooks use to save their products under ``reports/<profile>/``.

Figures go to ``reports/<profile>/figures/<name>.png``, tables to
``reports/<profile>/tables/<name>.csv``. Names are stable across profiles: ``tab_3_N_*`` only for
thesis tables, ``fig_3_N_*`` for thesis figures and the numbers behind them, a plain topic name
otherwise (``reports/README.md`` lists them all). Tables of thesis statements are named
``*_statements`` with columns ``claim, thesis, ours, holds, decidable, reason``
(:mod:`dreyeve.study.statements`); the results page merges them.
Every write goes through :mod:`dreyeve.study.atomic`.
"""

from __future__ import annotations

import ast
import json
import platform
import subprocess
import sys
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

from .. import paths
from .atomic import atomic_write_bytes, atomic_write_text

#: Distributions whose versions every provenance record lists.
KEY_PACKAGES: tuple[str, ...] = (
    "numpy",
    "scipy",
    "pandas",
    "matplotlib",
    "opencv-python-headless",
    "scikit-learn",
    "torch",
    "papermill",
    "nbconvert",
    "dreyeve-study",
)

#: Sentence every report prints where its numbers come from the synthetic world.
SYNTHETIC_DISCLAIMER = (
    "These results were computed on the synthetic DR(eye)VE world, whose truth is known. "
    "They validate the code, not the science: thesis numbers are shown beside ours as "
    "references only."
)


def save_figure(fig: Any, name: str, profile: str, *, dpi: int = 110) -> Path:
    """Save a matplotlib figure as ``reports/<profile>/figures/<name>.png``; return the path."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return atomic_write_bytes(paths.figures_dir(profile) / f"{name}.png", buf.getvalue())


def save_table(table: Any, name: str, profile: str, *, index: bool = True) -> Path:
    """Save a pandas DataFrame as ``reports/<profile>/tables/<name>.csv``; return the path.

    Floats are written with 6 significant digits so that reruns give byte-identical tables.
    """
    text = table.to_csv(index=index, float_format="%.6g", lineterminator="\n")
    return atomic_write_text(paths.tables_dir(profile) / f"{name}.csv", text)


def git_commit(repo: Path = paths.REPO_ROOT) -> str:
    """Current commit hash, with ``+dirty`` when the work tree has changes; ``unknown`` outside git."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=repo, capture_output=True, text=True, check=True,
        ).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def package_versions(names: Iterable[str] = KEY_PACKAGES) -> dict[str, str]:
    """Installed version of each distribution (``not installed`` when absent)."""
    versions = {"python": platform.python_version()}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def declared_parameter_names(notebook: str | Path) -> list[str]:
    """Names assigned in the ``parameters``-tagged cell of ``notebooks/<notebook>.ipynb``.

    The notebook is read as the JSON it is (nbformat 4: ``cells``, each with ``metadata.tags``
    and ``source``, a string or a list of lines), not through ``nbformat``, whose import (its
    schema validator) costs every notebook's closing cell seconds; the runner has validated
    the notebook before it ran."""
    path = Path(notebook)
    if not path.suffix:
        path = paths.NOTEBOOKS_DIR / f"{notebook}.ipynb"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such notebook")
    nb = json.loads(path.read_text(encoding="utf-8"))
    cells = [c for c in nb.get("cells", [])
             if "parameters" in (c.get("metadata") or {}).get("tags", [])]
    if len(cells) != 1:
        raise ValueError(f"{path}: expected one cell tagged 'parameters', found {len(cells)}")
    source = cells[0].get("source", "")
    names = []
    for node in ast.parse(source if isinstance(source, str) else "".join(source)).body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.append(node.target.id)
        elif isinstance(node, ast.Assign):
            names.extend(t.id for t in node.targets if isinstance(t, ast.Name))
    return names


def provenance(notebook: str, namespace: dict[str, Any],
               dataset_identity: dict[str, Any] | None = None) -> dict:
    """What a notebook's closing provenance cell prints: versions, the parameters it ran with
    (read from ``namespace``, e.g. ``globals()``, for every name its ``parameters`` cell
    declares), and the data identity."""
    names = declared_parameter_names(notebook)
    missing = [n for n in names if n not in namespace]
    if missing:
        raise KeyError(f"notebook {notebook}: parameters {missing} are not defined")
    parameters = {name: namespace[name] for name in names}
    return {
        "git_commit": git_commit(),
        "executable": sys.executable,
        "packages": package_versions(),
        "notebook": str(notebook),
        "parameters": parameters,
        "dataset": dataset_identity or {},
    }
