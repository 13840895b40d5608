"""Writes that never leave a half-written file: a temporary name in the same folder, then a rename.

Every product of the project (reports, cache entries, registrations, the synthetic world's files,
checkpoints, videos) is written through these; :func:`file_sha256` is the one hash of a file's
content.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

_UMASK = os.umask(0)
os.umask(_UMASK)

#: What can be written: ``bytes``, ``bytearray``, ``memoryview`` (a buffer is not copied).
Buffer = bytes | bytearray | memoryview


def temporary_prefix(path: str | os.PathLike[str], pid: int | None = None) -> str:
    """The start of the names of ``path``'s temporaries written by process ``pid`` (default:
    this one): ``.<name>.<pid>.``, so a cleaner can tell a dead writer's leftovers from a live
    one's (:func:`temporary_pid`)."""
    return f".{Path(path).name}.{os.getpid() if pid is None else pid}."


def temporary_pid(path: str | os.PathLike[str], temporary: str | os.PathLike[str]) -> int | None:
    """The id of the process that wrote ``temporary`` (a temporary of ``path``), or None when
    its name is not one of :func:`atomic_path`'s."""
    name, head = Path(temporary).name, f".{Path(path).name}."
    if not name.startswith(head):
        return None
    pid = name[len(head):].split(".", 1)[0]
    return int(pid) if pid.isdigit() else None


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (one owned by another user counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_dead_temporaries(path: str | os.PathLike[str], *, suffix: str = ".tmp",
                            include_own: bool = False) -> list[Path]:
    """Delete the temporaries of ``path`` (names ``.<name>.*<suffix>``) whose writer is gone or
    whose name holds no process id (:func:`temporary_pid`); a live writer's stay, and with
    ``include_own`` this process's own go too (a build of this process that failed earlier).
    Returns the removed paths."""
    path = Path(path)
    removed: list[Path] = []
    if not path.parent.is_dir():
        return removed
    for tmp in path.parent.glob(f".{path.name}.*{suffix}"):
        pid = temporary_pid(path, tmp)
        if pid is not None and process_alive(pid) and not (include_own and pid == os.getpid()):
            continue
        tmp.unlink(missing_ok=True)
        removed.append(tmp)
    return removed


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary file name in ``path``'s folder for any writer that takes a name (a video
    encoder, ``torch.save``); renamed to ``path`` when the block ends without error, removed
    (and ``path`` untouched) otherwise.

    Args:
        suffix: the temporary's suffix (a writer that picks its format by the name's suffix,
            such as OpenCV's video writer, needs the real one).
    Yields:
        The temporary path (created empty, mode 0600 until the rename gives the usual mode).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=temporary_prefix(path), suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_parts(path: str | os.PathLike[str], parts: Iterable[Buffer], *,
                       fsync: bool = False) -> Path:
    """Write the concatenation of ``parts`` to ``path`` through a temporary file in the same
    folder, then rename (``fsync``: flushed to the disk first). On any error the temporary file
    is removed and ``path`` is untouched."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        for part in parts:
            fh.write(part)
        if fsync:
            fh.flush()
            os.fsync(fh.fileno())
    return path


def atomic_write_bytes(path: str | os.PathLike[str], data: Buffer) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename."""
    return atomic_write_parts(path, (data,))


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Text version of :func:`atomic_write_bytes` (UTF-8)."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def file_sha256(path: str | os.PathLike[str], *, block: int = 1 << 20) -> str:
    """SHA-256 (hex) of a file's content, read ``block`` bytes at a time."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(block), b""):
            digest.update(chunk)
    return digest.hexdigest()
