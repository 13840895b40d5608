"""Derived-data cache under ``data/cache/``, keyed by what produced each entry.

A key is the SHA-256 of a JSON description of the inputs (dataset fingerprint, parameters) and
of the *code version*: a hash of the source files of the modules that compute the entry. Editing
one of those modules, changing a parameter or the data gives a new key, so a stale entry is never
served; old entries are simply left behind (``make clean-data`` removes them).

Entries are written to a temporary name and renamed, so a crash never leaves a half-written file
that a later run would read back.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

import numpy as np
import pandas as pd

from . import paths, report

T = TypeVar("T")


def worker_context():
    """Start method of the project's process pools: ``spawn``.

    Forking a process whose torch / OpenMP thread pools are running can leave a lock held in
    the child, which then waits forever; spawned workers start clean (a second of imports).
    """
    import multiprocessing

    return multiprocessing.get_context("spawn")


def cache_root() -> Path:
    return paths.DATA_DIR / "cache"


def code_version(*modules: ModuleType) -> str:
    """Short hash of the source of ``modules`` (the code that computes a cached entry)."""
    digest = hashlib.sha256()
    for module in modules:
        digest.update(module.__name__.encode())
        digest.update(Path(inspect.getfile(module)).read_bytes())
    return digest.hexdigest()[:16]


def array_digest(array: np.ndarray) -> str:
    """Short hash of an array's shape, dtype and bytes."""
    a = np.ascontiguousarray(array)
    digest = hashlib.sha256(f"{a.shape}{a.dtype}".encode())
    digest.update(a.tobytes())
    return digest.hexdigest()[:16]


def make_key(**parts: Any) -> str:
    """Hash of keyword parts (JSON-serialisable, or reduced to ``str``)."""
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def entry_path(kind: str, key: str, suffix: str) -> Path:
    """``data/cache/<kind>/<key><suffix>``."""
    return cache_root() / kind / f"{key}{suffix}"


def cached_array(kind: str, key: str, compute: Callable[[], np.ndarray]) -> np.ndarray:
    """The array stored under (kind, key), computing and storing it when absent."""
    path = entry_path(kind, key, ".npy")
    if path.is_file():
        return np.load(path)
    value = np.asarray(compute())
    import io

    buf = io.BytesIO()
    np.save(buf, value)
    report.atomic_write_bytes(path, buf.getvalue())
    return value


def cached_table(kind: str, key: str, compute: Callable[[], pd.DataFrame]) -> pd.DataFrame:
    """The DataFrame stored under (kind, key) (pickled), computing and storing it when absent."""
    path = entry_path(kind, key, ".pkl")
    if path.is_file():
        return pd.read_pickle(path)
    value = compute()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    value.to_pickle(tmp)
    os.replace(tmp, path)
    return value
