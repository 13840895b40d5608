"""Derived-data cache under ``data/cache/``, keyed by everything that produced each entry.

A key is the SHA-256 of a JSON description of the inputs (dataset fingerprint, parameters), of
the *code* the entry depends on, and of the versions of the libraries that wrote the file. Every
cached function declares its code with ``code=``:

* modules: the hash of their source and, recursively, of every ``dreyeve`` module they import
  (found statically, function-level imports included), so an edited constant in a module two
  imports away gives a new key;
* or an explicit version string, bumped by hand, for entries that must survive unrelated edits.

A stale entry is therefore never served; old entries are simply left behind
(``make clean-data`` removes them).

Entries check themselves. Each file ``data/cache/<kind>/<hash><suffix>`` (the suffix names the
payload's format: ``.npy``, ``.pkl``, ``.npz``) holds a magic line, a one-line JSON header and
the payload. The header records the entry's kind and producing key, the payload's codec, length
and SHA-256, and a description of the value (shape and dtype of every array, columns and dtypes
of a table). An entry that cannot be read, is truncated, fails its checksum, decodes to something
other than its header describes, or does not meet what its caller expects is named in a
:class:`CacheWarning`, deleted and computed again. Callers declare what a value must be
(``cached_array(..., shape=(h, w), finite=True)``); a computed value that is not is never stored
(:class:`UnfitValueError`). Entries are written atomically (:mod:`dreyeve.study.atomic`), so a
crash never leaves a half-written file.
"""

from __future__ import annotations

import ast
import hashlib
import io
import json
import os
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, fields, is_dataclass
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from types import ModuleType
from typing import IO, Any

import numpy as np
import pandas as pd

from .. import paths
from .atomic import Buffer, atomic_write_parts, file_sha256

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


def _imported_modules(path: Path, package_dir: Path) -> frozenset[str]:
    """Names of the ``dreyeve`` modules a source file imports (anywhere in the file).

    Parsed once per version of the file (its modification time and size), since every cache key
    walks these imports and parsing dominated the cost of a key.
    """
    stat = path.stat()
    return _parsed_imports(path, package_dir, stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=1024)
def _parsed_imports(path: Path, package_dir: Path, mtime_ns: int, size: int) -> frozenset[str]:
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
    return frozenset(found)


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
    return file_sha256(path)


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
# keys


def array_digest(array: np.ndarray) -> str:
    """Short hash of an array's shape, dtype and bytes. An array of Python objects (strings
    read from a table, say) is hashed by its items' text: its bytes are pointers, which differ
    from process to process."""
    a = np.ascontiguousarray(array)
    if a.dtype.hasobject:
        a = np.ascontiguousarray(a.astype(str))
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


#: Version of the entry file layout (magic line, JSON header line, payload). It is part of every
#: entry's file name, so files of another layout are never opened as entries.
ENTRY_FORMAT = 1
_MAGIC = b"dreyeve cache entry\n"
_MAX_HEADER_BYTES = 1 << 20


def entry_path(kind: str, key: str, suffix: str, libraries: Sequence[str] = ("numpy",)) -> Path:
    """``data/cache/<kind>/<key'><suffix>``, ``key'`` also covering the libraries' versions and
    the entry layout :data:`ENTRY_FORMAT`."""
    text = json.dumps({"key": key, "libraries": library_versions(libraries),
                       "format": ENTRY_FORMAT}, sort_keys=True)
    return cache_root() / kind / f"{hashlib.sha256(text.encode()).hexdigest()[:20]}{suffix}"


# --------------------------------------------------------------------------------------------
# self-checking entries


class CacheWarning(UserWarning):
    """A cache entry could not be served (unreadable, truncated, corrupted, or not what its caller
    expects); it was deleted and is computed again."""


class UnfitValueError(ValueError):
    """A computed value is not what its caller declared (shape, dtype, finiteness, columns); it
    was not stored."""


class _BadEntry(Exception):
    """Why a stored entry cannot be served."""


#: A check of a value: None when it is acceptable, else a phrase saying what is wrong with it
#: (``"has shape (3,), expected (2, 2)"``).
Check = Callable[[Any], str | None]


@dataclass(frozen=True)
class Codec:
    """How a value becomes the payload of an entry and back.

    Attributes:
        name: the codec's name, recorded in each entry's header (``"npy"``).
        suffix: file suffix of its entries, naming the payload's format (``".npy"``).
        libraries: distributions that write and read the format; their versions key the entries.
        encode: value -> payload bytes.
        decode: payload (a writable ``bytearray``) -> value.
    """

    name: str
    suffix: str
    libraries: tuple[str, ...]
    encode: Callable[[Any], Buffer]
    decode: Callable[[bytearray], Any]

    @classmethod
    def from_file_io(cls, name: str, suffix: str, libraries: Sequence[str], *,
                     save: Callable[[Any, IO[bytes]], None],
                     load: Callable[[IO[bytes]], Any]) -> Codec:
        """A codec from a writer ``save(value, binary_file)`` and a reader
        ``load(binary_file) -> value``."""
        def encode(value: Any) -> Buffer:
            buf = io.BytesIO()
            save(value, buf)
            return buf.getbuffer()

        def decode(payload: bytearray) -> Any:
            return load(io.BytesIO(payload))

        return cls(name, suffix, tuple(libraries), encode, decode)


def _encode_npy(value: Any) -> Buffer:
    buf = io.BytesIO()
    np.save(buf, np.asarray(value), allow_pickle=False)
    return buf.getbuffer()


def _decode_npy(payload: bytearray) -> np.ndarray:
    """The array of a ``.npy`` payload, as a view of ``payload`` (no copy; writable)."""
    head = io.BytesIO(memoryview(payload)[:_MAX_HEADER_BYTES])
    version = np.lib.format.read_magic(head)
    if version == (1, 0):
        shape, fortran_order, dtype = np.lib.format.read_array_header_1_0(head)
    elif version == (2, 0):
        shape, fortran_order, dtype = np.lib.format.read_array_header_2_0(head)
    else:
        raise ValueError(f".npy format version {version} is not read here")
    if dtype.hasobject:
        raise ValueError("an array of Python objects is not a cacheable value")
    count = int(np.prod(shape, dtype=np.int64))
    offset = head.tell()
    if len(payload) - offset != count * dtype.itemsize:
        raise ValueError(f"{len(payload) - offset} data bytes, the .npy header announces "
                         f"{count * dtype.itemsize}")
    flat = np.frombuffer(payload, dtype=dtype, count=count, offset=offset)
    return flat.reshape(shape, order="F" if fortran_order else "C")


#: Arrays as ``.npy`` payloads.
NPY_CODEC = Codec("npy", ".npy", ("numpy",), _encode_npy, _decode_npy)
#: DataFrames as pickles: read back only by the pandas and numpy versions that wrote them.
TABLE_CODEC = Codec.from_file_io("pandas-pickle", ".pkl", ("pandas", "numpy"),
                                 save=lambda table, fh: table.to_pickle(fh), load=pd.read_pickle)


def describe(value: Any) -> Any:
    """JSON-ready description of a value's structure: an array's shape and dtype, a table's shape,
    columns and dtypes, a dataclass or dict field by field, a list item by item, a plain scalar
    as itself, anything else by its type's name."""
    if isinstance(value, np.ndarray):
        return {"shape": list(value.shape), "dtype": str(value.dtype)}
    if isinstance(value, pd.DataFrame):
        return {"shape": list(value.shape), "columns": [str(c) for c in value.columns],
                "dtypes": [str(d) for d in value.dtypes]}
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: describe(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, dict):
        return {str(k): describe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [describe(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return type(value).__name__


def _canonical(description: Any) -> str:
    return json.dumps(description, sort_keys=True)


def _write_entry(path: Path, kind: str, key: str, codec: Codec, value: Any) -> None:
    payload = codec.encode(value)
    header = {"format": ENTRY_FORMAT, "kind": kind, "key": key, "codec": codec.name,
              "payload_bytes": memoryview(payload).nbytes,
              "sha256": hashlib.sha256(payload).hexdigest(), "value": describe(value)}
    atomic_write_parts(path, (_MAGIC, _canonical(header).encode() + b"\n", payload))


def _read_entry(path: Path, kind: str, key: str, codec: Codec) -> Any:
    """The value of an entry file, or :class:`_BadEntry` saying why it cannot be served."""
    try:
        with open(path, "rb") as fh:
            if fh.read(len(_MAGIC)) != _MAGIC:
                raise _BadEntry("it is not a cache entry (no entry header)")
            try:
                header = json.loads(fh.readline(_MAX_HEADER_BYTES))
            except ValueError as exc:
                raise _BadEntry(f"its header is unreadable ({exc})") from exc
            if not isinstance(header, dict):
                raise _BadEntry("its header is unreadable")
            for name, expected in (("format", ENTRY_FORMAT), ("kind", kind), ("key", key),
                                   ("codec", codec.name)):
                if header.get(name) != expected:
                    raise _BadEntry(f"its header's {name} is {header.get(name)!r}, "
                                    f"expected {expected!r}")
            size = header.get("payload_bytes")
            remaining = os.fstat(fh.fileno()).st_size - fh.tell()
            if not isinstance(size, int) or remaining != size:
                raise _BadEntry(f"its payload has {remaining} bytes where the header records "
                                f"{size} (truncated or appended to)")
            payload = bytearray(size)
            if fh.readinto(payload) != size:
                raise _BadEntry("it was truncated while being read")
    except OSError as exc:
        raise _BadEntry(f"it cannot be read ({exc.strerror or exc})") from exc
    if hashlib.sha256(payload).hexdigest() != header.get("sha256"):
        raise _BadEntry("its payload does not match the recorded SHA-256 (corrupted)")
    try:
        value = codec.decode(payload)
    except Exception as exc:  # any decoder's failure means the same: recompute
        raise _BadEntry(f"its payload does not decode as {codec.name} "
                        f"({type(exc).__name__}: {exc})") from exc
    if _canonical(describe(value)) != _canonical(header.get("value")):
        raise _BadEntry(f"it decodes to {_canonical(describe(value))[:200]}, its header "
                        f"records {_canonical(header.get('value'))[:200]}")
    return value


def _discard(path: Path, reason: str) -> None:
    try:
        path.unlink(missing_ok=True)
        action = "deleted; computing it again"
    except OSError as exc:
        action = f"could not be deleted ({exc.strerror or exc}); computing it again"
    warnings.warn(f"{path}: invalid cache entry: {reason}; {action}", CacheWarning, stacklevel=4)


def entry_file(kind: str, key: str, codec: Codec) -> Path:
    """Path of the entry (``kind``, ``key``) written with ``codec`` (:func:`entry_path`)."""
    return entry_path(kind, key, codec.suffix, codec.libraries)


def cached_value(kind: str, key: str, compute: Callable[[], Any], *, codec: Codec,
                 check: Check | None = None) -> Any:
    """The value stored under (``kind``, ``key``), computed and stored when absent or invalid.

    A stored entry is served only when it reads back intact (magic, header naming this kind and
    key, payload length, SHA-256, the decoded value matching the header's description) and
    passes ``check``. Otherwise a :class:`CacheWarning` names the file, which is deleted, and the
    value is computed again.

    Args:
        compute: makes the value when it is not served from the cache.
        codec: how the value is written and read.
        check: what the caller expects of the value (:data:`Check`); applied to the stored and
            to the computed value.
    Raises:
        UnfitValueError: when the computed value fails ``check`` (it is not stored).
    """
    path = entry_file(kind, key, codec)
    if path.exists():
        try:
            value = _read_entry(path, kind, key, codec)
            problem = check(value) if check is not None else None
            if problem is not None:
                raise _BadEntry(f"the stored value {problem}")
            return value
        except _BadEntry as bad:
            _discard(path, str(bad))
    value = compute()
    problem = check(value) if check is not None else None
    if problem is not None:
        raise UnfitValueError(f"cache entry {kind}/{key}: the computed value {problem}; "
                              f"it was not stored")
    _write_entry(path, kind, key, codec, value)
    return value


def _shape_text(shape: Sequence[int | None]) -> str:
    return "(" + ", ".join("any" if n is None else str(n) for n in shape) + \
        ("," if len(shape) == 1 else "") + ")"


def array_check(shape: Sequence[int | None] | None = None, dtype: Any = None,
                finite: bool = False) -> Check:
    """A :data:`Check` that a value is an array of ``shape`` (``None`` entries match any length)
    and ``dtype``, and, with ``finite``, holds no NaN or infinity."""
    wanted = None if shape is None else tuple(None if n is None else int(n) for n in shape)
    wanted_dtype = None if dtype is None else np.dtype(dtype)

    def check(value: Any) -> str | None:
        if not isinstance(value, np.ndarray):
            return f"is a {type(value).__name__}, not an array"
        if wanted is not None and (value.ndim != len(wanted) or any(
                n is not None and n != m for n, m in zip(wanted, value.shape, strict=True))):
            return f"has shape {value.shape}, expected {_shape_text(wanted)}"
        if wanted_dtype is not None and value.dtype != wanted_dtype:
            return f"has dtype {value.dtype}, expected {wanted_dtype}"
        if finite:
            if value.dtype.kind not in "biufc":
                return f"has dtype {value.dtype}, expected numbers"
            bad = value.size - int(np.count_nonzero(np.isfinite(value)))
            if bad:
                return f"has {bad} non-finite value(s) of {value.size}, expected finite values"
        return None

    return check


def cached_array(kind: str, key: str, compute: Callable[[], np.ndarray], *,
                 shape: Sequence[int | None] | None = None, dtype: Any = None,
                 finite: bool = False) -> np.ndarray:
    """The array stored under (``kind``, ``key``) (``.npy`` payload), computed and stored when
    absent or invalid (:func:`cached_value`).

    Args:
        shape: the shape the array must have; ``None`` entries match any length.
        dtype: the dtype it must have.
        finite: it must hold no NaN or infinity.
    Raises:
        UnfitValueError: when the computed array is not as declared (it is not stored).
    """
    return cached_value(kind, key, lambda: np.asarray(compute()), codec=NPY_CODEC,
                        check=array_check(shape, dtype, finite))


def cached_table(kind: str, key: str, compute: Callable[[], pd.DataFrame], *,
                 columns: Iterable[str] | None = None) -> pd.DataFrame:
    """The DataFrame stored under (``kind``, ``key``) (pickled), computed and stored when absent
    or invalid (:func:`cached_value`).

    The key covers the pandas and numpy versions: a pickle is only read back by the versions
    that wrote it.

    Args:
        columns: columns the table must have (it may have more).
    Raises:
        UnfitValueError: when the computed table lacks one of ``columns`` (it is not stored).
    """
    required = list(columns or [])

    def check(value: Any) -> str | None:
        if not isinstance(value, pd.DataFrame):
            return f"is a {type(value).__name__}, not a DataFrame"
        missing = [c for c in required if c not in value.columns]
        return f"lacks the column(s) {', '.join(missing)}" if missing else None

    return cached_value(kind, key, compute, codec=TABLE_CODEC, check=check)
