"""One writer per job: an exclusive OS file lock (``flock``), released when the process dies."""

from __future__ import annotations

import fcntl
import os
from pathlib import Path


class LockedError(Exception):
    """Another process holds the lock; the message names the folder and the process."""


class FolderLock:
    """Holds ``<folder>/.<name>.lock`` exclusively while in the ``with`` block.

    The kernel drops the lock when the holder exits, however it exits (SIGKILL included), so
    a stale lock file never blocks anyone; it only records the last holder's pid.
    """

    def __init__(self, folder: Path, name: str, what: str):
        self.folder, self.path, self.what = Path(folder), Path(folder) / f".{name}.lock", what
        self._file = None

    def __enter__(self) -> FolderLock:
        file = open(self.path, "a+")
        try:
            fcntl.flock(file, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            file.seek(0)
            holder = file.read().strip() or "unknown"
            file.close()
            raise LockedError(
                f"{self.folder} is in use: process {holder} is {self.what} there; "
                "wait for it to finish or use another --out"
            ) from None
        file.truncate(0)
        file.write(f"{os.getpid()}\n")
        file.flush()
        self._file = file
        return self

    def __exit__(self, *exc) -> None:
        fcntl.flock(self._file, fcntl.LOCK_UN)
        self._file.close()
        self._file = None
