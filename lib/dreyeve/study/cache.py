"""Derived-data cache under ``data/cache/``, keyed by everything that produced each entry.

A key is the SHA-256 of a JSON description of the inputs (dataset fingerprint, parameters), of
the *code* the entry depends on, and of the versions of the libraries that wrote the file. Every
cached function declares its code with ``code=``:

* modules: the hash of their source and, recursively, of every ``dreyeve`` module they import
  (found statically, function-level imports included), so an edited constant in a module two
  imports away gives a new key;
* or an explicit version string, bumped by hand, for entries that must survive unrelated edits.

A stale entry is therefore never served; old entries are simply left behind
(``make clean-data`` removes them). Entries are written atomically (:mod:`dreyeve.study.atomic`),
so a crash never leaves a half-written file that a later run would read back.
"""

from __future__ import annotations

import ast
import hashlib
import io
import json
from collections.abc import Callable, Iterable, Sequence
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pandas as pd

from .. import paths
from .atomic import atomic_write_bytes

PACKAGE = "dreyeve"
PACKAGE_DIR = Path(__file__).resolve().parents[1]


def cache_root() -> Path:
    return paths.DATA_DIR / "cache"


# --------------------------------------------------------------------------------------------
# code versions


def _module_file(name: str, package_dir: Path) -> Path | None:
    """Source file of module ``dreyeve.a.b`` (``a/b.py`` or ``a/b/__init__.py``), or None."""
    parts = name.split(".")[1:]
    base = package_dir.joinpath(*parts)
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _module_name(path: Path, package_dir: Path) -> str:
    rel = path.relative_to(package_dir).with_suffix("")
    parts = [PACKAGE, *rel.parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imported_modules(path: Path, package_dir: Path) -> set[str]:
    """Names of the ``dreyeve`` modules a source file imports (anywhere in the file)."""
    name = _module_name(path, package_dir)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == PACKAGE)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - (node.level - 1)]
                base = ".".join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            if base.split(".")[0] != PACKAGE:
                continue
            found.add(base)
            # ``from pkg import sub`` may name a submodule rather than an attribute
            found.update(f"{base}.{a.name}" for a in node.names
                         if _module_file(f"{base}.{a.name}", package_dir) is not None)
    return found


def dependency_files(modules: Iterable[ModuleType | str],
                     package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """Source files of ``modules`` and of every ``dreyeve`` module they import, recursively,
    with the ``__init__.py`` of every package on the way (sorted)."""
    todo = [m if isinstance(m, str) else m.__name__ for m in modules]
    seen: dict[str, Path] = {}
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = _module_file(name, package_dir)
        if path is None:
            continue
        seen[name] = path
        todo.extend(_imported_modules(path, package_dir))
        parent = name.rpartition(".")[0]
        if parent:
            todo.append(parent)
    return sorted(set(seen.values()))


@lru_cache(maxsize=256)
def _file_digest(path: Path, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def code_version(*modules: ModuleType | str, package_dir: Path = PACKAGE_DIR) -> str:
    """Short hash of the source of ``modules`` and everything of ``dreyeve`` they import."""
    digest = hashlib.sha256()
    for path in dependency_files(modules, package_dir):
        stat = path.stat()
        digest.update(str(path.relative_to(package_dir)).encode())
        digest.update(_file_digest(path, stat.st_mtime_ns, stat.st_size).encode())
    return digest.hexdigest()[:16]


def library_versions(names: Sequence[str]) -> dict[str, str]:
    """Installed versions of the distributions that read and write an entry's file format."""
    return {name: metadata.version(name) for name in names}


# --------------------------------------------------------------------------------------------
# keys and entries


def array_digest(array: np.ndarray) -> str:
    """Short hash of an array's shape, dtype and bytes."""
    a = np.ascontiguousarray(array)
    digest = hashlib.sha256(f"{a.shape}{a.dtype}".encode())
    digest.update(a.tobytes())
    return digest.hexdigest()[:16]


def make_key(*, code: Sequence[ModuleType | str] | str, **parts: Any) -> str:
    """Hash of the code an entry depends on and of its keyword parts (JSON-serialisable, or
    reduced to ``str``).

    Args:
        code: the modules that compute the entry (hashed with everything they import, see
            :func:`code_version`) or an explicit version string.
    """
    version = code if isinstance(code, str) else code_version(*code)
    text = json.dumps({"code": version, **parts}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def entry_path(kind: str, key: str, suffix: str, libraries: Sequence[str] = ("numpy",)) -> Path:
    """``data/cache/<kind>/<key'><suffix>``, ``key'`` also covering the libraries' versions."""
    text = json.dumps({"key": key, "libraries": library_versions(libraries)}, sort_keys=True)
    return cache_root() / kind / f"{hashlib.sha256(text.encode()).hexdigest()[:20]}{suffix}"


def cached_array(kind: str, key: str, compute: Callable[[], np.ndarray]) -> np.ndarray:
    """The array stored under (kind, key) as ``.npy``, computing and storing it when absent."""
    path = entry_path(kind, key, ".npy", ("numpy",))
    if path.is_file():
        return np.load(path)
    value = np.asarray(compute())
    buf = io.BytesIO()
    np.save(buf, value)
    atomic_write_bytes(path, buf.getvalue())
    return value


def cached_table(kind: str, key: str, compute: Callable[[], pd.DataFrame]) -> pd.DataFrame:
    """The DataFrame stored under (kind, key) (pickled), computing and storing it when absent.

    The key covers the pandas and numpy versions: a pickle is only read back by the versions
    that wrote it.
    """
    path = entry_path(kind, key, ".pkl", ("pandas", "numpy"))
    if path.is_file():
        return pd.read_pickle(path)
    value = compute()
    buf = io.BytesIO()
    value.to_pickle(buf)
    atomic_write_bytes(path, buf.getvalue())
    return value
