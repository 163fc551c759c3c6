"""Exclusive file locks (`fcntl.flock`): one process at a time holds a folder (a demonstration
set's writer, a run folder's app). A lock is released when its file is closed or its process ends,
however it ends (kill -9 included), so a stale lock file never blocks anyone."""

from __future__ import annotations

import fcntl
import logging
import os
from pathlib import Path
from typing import IO

log = logging.getLogger(__name__)


class LockHeld(RuntimeError):
    """The lock at `path` is held by process `holder` (its pid as it wrote it, "?" if unknown);
    `mine`: by this process."""

    def __init__(self, path: Path, holder: str, mine: bool):
        self.path, self.holder, self.mine = path, holder, mine
        super().__init__(f"{path} is held by {'this process' if mine else f'process {holder}'}")


def hold_lock(path: str | os.PathLike, *, wait: bool) -> IO[str]:
    """An open file holding an exclusive lock on `path` (created if missing), with this process's
    pid written in it; close it to release.

    Held by another process: with `wait`, block until it is released (a warning names the holder);
    without, raise LockHeld. Held by this process already: LockHeld (a wait would never end).
    """
    path = Path(path)
    f = open(path, "a+")
    try:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read().strip() or "?"
            mine = holder == str(os.getpid())
            if mine or not wait:
                raise LockHeld(path, holder, mine) from None
            log.warning("%s: waiting for process %s to release %s", path.parent, holder, path.name)
            fcntl.flock(f, fcntl.LOCK_EX)
        f.truncate(0)
        f.write(str(os.getpid()))
        f.flush()
    except BaseException:
        f.close()
        raise
    return f


def lock_holder(path: str | os.PathLike) -> str | None:
    """The pid (as written) of the process holding the lock at `path`, or None when it is free or
    there is no lock file; creates and changes nothing (a check before the work of taking it)."""
    try:
        f = open(path)
    except FileNotFoundError:
        return None
    with f:
        try:
            fcntl.flock(f, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return f.read().strip() or "?"
        fcntl.flock(f, fcntl.LOCK_UN)
    return None
