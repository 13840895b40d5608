"""The reader's errors: a file missing (:class:`DatasetMissingError`) or malformed
(:class:`DatasetFormatError`, naming the file and line).
"""

from __future__ import annotations

import os
from pathlib import Path


class DatasetError(Exception):
    """Base class of the reader's errors."""


class DatasetMissingError(DatasetError, FileNotFoundError):
    """A file or folder the layout requires is absent."""


class DatasetFormatError(DatasetError, ValueError):
    """A file does not follow the release's format.

    Attributes:
        path: the offending file.
        line: 1-based line number in a text file, or None.
    """

    def __init__(self, path: str | os.PathLike[str], message: str, line: int | None = None):
        self.path = Path(path)
        self.line = line
        where = f"{self.path}, line {line}" if line is not None else str(self.path)
        super().__init__(f"{where}: {message}")
