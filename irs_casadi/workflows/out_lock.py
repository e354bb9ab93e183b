"""An exclusive lock on an output folder: two solves never write the same folder.

``hold(folder)`` creates ``<folder>/.lock`` atomically (``O_CREAT | O_EXCL``) holding
this process's PID and removes it when the block ends. A lock whose PID no longer runs
(a killed solve) is stale and taken over; a live one is refused with a one-line
``ValueError`` naming the folder, the PID and how to clear it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK_NAME = ".lock"


class FolderInUseError(ValueError):
    """The folder is locked by a live process (bad input: exit status 2)."""


def _alive(pid: int) -> bool:
    """True when a process with this PID runs (or exists under another user)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _owner(path: Path) -> int | None:
    """The PID stored in a lock file (None: unreadable or not a PID)."""
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def acquire(folder: Path, option: str = "--out") -> Path:
    """Create ``folder`` (if needed) and its lock file; return the lock's path.

    Raises
    ------
    FolderInUseError (a ValueError) : ``"<option>: <folder> is in use by another run
        (PID p, ...)"`` when a live process holds the lock.
    """
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / LOCK_NAME
    for _ in range(2):   # once more after removing a stale lock
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            pid = _owner(path)
            if pid is not None and _alive(pid):
                raise FolderInUseError(f"{option}: {folder} is in use by another run (PID {pid}, "
                                 f"lock {path}); wait for it, choose another folder, or "
                                 f"remove the lock if that process is not a solve") from None
            path.unlink(missing_ok=True)   # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        return path
    raise FolderInUseError(f"{option}: cannot take the lock {path} (another run keeps taking it)")


def release(path: Path) -> None:
    """Remove the lock file if this process holds it."""
    if _owner(path) == os.getpid():
        path.unlink(missing_ok=True)


@contextmanager
def hold(folder: Path, option: str = "--out") -> Iterator[Path]:
    """Hold the lock of ``folder`` within the block (``acquire`` / ``release``); a folder
    the block created and left empty is removed."""
    created = not folder.exists()
    path = acquire(folder, option)
    try:
        yield path
    finally:
        release(path)
        if created:
            try:
                folder.rmdir()
            except OSError:   # not empty: it holds the result
                pass
