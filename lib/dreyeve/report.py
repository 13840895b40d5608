"""Helpers the notebooks use to save their products under ``reports/<profile>/``.

Figures go to ``reports/<profile>/figures/<name>.png``, tables to
``reports/<profile>/tables/<name>.csv``; names are the stable ones the issues give (for example
``tab_3_5_trajectory``). Every write goes to a temporary name first and is then renamed, so a
crash never leaves a half-written product behind.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

from . import paths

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


_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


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


def provenance(parameters: dict[str, Any], dataset_identity: dict[str, Any] | None = None) -> dict:
    """What a notebook's closing provenance cell prints: versions, parameters, data identity."""
    return {
        "git_commit": git_commit(),
        "executable": sys.executable,
        "packages": package_versions(),
        "parameters": dict(parameters),
        "dataset": dataset_identity or {},
    }
