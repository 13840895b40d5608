"""Repository-anchored paths.

Every path the project uses comes from here, anchored on this file's location, never on the
current working directory (notebooks run from ``notebooks/``, tests from anywhere).
"""

from __future__ import annotations

import os
from pathlib import Path

#: Repository root (the folder holding ``pyproject.toml``).
REPO_ROOT: Path = Path(__file__).resolve().parents[2]
NOTEBOOKS_DIR: Path = REPO_ROOT / "notebooks"
PARAMS_DIR: Path = REPO_ROOT / "params"
#: Cached and generated data (git-ignored). ``DREYEVE_DATA_DIR`` moves it elsewhere.
DATA_DIR: Path = Path(os.environ.get("DREYEVE_DATA_DIR", REPO_ROOT / "data"))
REPORTS_DIR: Path = REPO_ROOT / "reports"


def reports_dir(profile: str) -> Path:
    """Folder of one profile's products: ``reports/<profile>/``."""
    return REPORTS_DIR / profile


def figures_dir(profile: str) -> Path:
    """Figures of a profile: ``reports/<profile>/figures/``."""
    return reports_dir(profile) / "figures"


def tables_dir(profile: str) -> Path:
    """CSV tables of a profile: ``reports/<profile>/tables/``."""
    return reports_dir(profile) / "tables"


def resolve_repo_path(path: str | os.PathLike[str]) -> Path:
    """An absolute path as is; a relative one relative to the repository root."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else REPO_ROOT / p
