"""Writes that never leave a half-written file: a temporary name in the same folder, then a rename.

Every product of the project (reports, cache entries, registrations, the synthetic world's files)
is written through these.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)

#: What can be written: ``bytes``, ``bytearray``, ``memoryview`` (a buffer is not copied).
Buffer = bytes | bytearray | memoryview


def atomic_write_parts(path: str | os.PathLike[str], parts: Iterable[Buffer]) -> Path:
    """Write the concatenation of ``parts`` to ``path`` through a temporary file in the same
    folder, then rename. On any error the temporary file is removed and ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            for part in parts:
                fh.write(part)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: str | os.PathLike[str], data: Buffer) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename."""
    return atomic_write_parts(path, (data,))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))
