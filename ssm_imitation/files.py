"""Files written whole and folders held by one process: the writing helpers every package uses.

Atomic writes: write a temporary sibling, flush it to disk, then `os.replace` it. A reader never
sees a half-written file or folder: it sees the old one or the new one. A process killed
mid-write leaves only a hidden temporary named `.<name>.<pid>.<token>.tmp`; `remove_stale_tmp(folder)`
deletes those whose process is gone.

Exclusive locks (`fcntl.flock`): one process at a time holds a folder (a demonstration
set's writer, a run folder's app). A lock is released when its file is closed or its process ends,
however it ends (kill -9 included), so a stale lock file never blocks anyone.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import re
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import IO

log = logging.getLogger(__name__)

_TMP = re.compile(r"^\..+\.(\d+)\.[0-9a-f]+\.tmp$")


def tmp_sibling(path: str | os.PathLike) -> Path:
    """A fresh hidden temporary path in the folder of `path` (same file system, so replace is atomic)."""
    path = Path(path)
    return path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"


def _fsync_one(path: str | os.PathLike) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync(path: Path) -> None:
    """Flush a file, or every file and folder of a tree, to disk."""
    if not path.is_dir():
        _fsync_one(path)
        return
    for dirpath, _, filenames in os.walk(path):
        for name in filenames:
            _fsync_one(os.path.join(dirpath, name))
        _fsync_one(dirpath)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write a file *or a folder* at; on success it replaces `path`.

    For writers that take a file name (h5py, safetensors `save_file`, `savefig`, `memmap_`):
    `with atomic_path(p) as tmp: save_file(tensors, tmp)`. On an exception the temporary is removed
    and `path` is left as it was. A folder can only replace a missing or empty folder.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_sibling(path)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"nothing was written at the temporary {tmp} for {path}")
        _fsync(tmp)
        os.replace(tmp, path)
        _fsync_one(path.parent)
    except BaseException:
        _remove(tmp)
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically; returns `path`."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write `text` (UTF-8) to `path` atomically; returns `path`."""
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path: str | os.PathLike, obj, indent: int = 2) -> Path:
    """Write `obj` as JSON to `path` atomically (keys sorted, strict: no NaN); returns `path`."""
    return atomic_write_text(path, json.dumps(obj, indent=indent, sort_keys=True, allow_nan=False) + "\n")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_tmp(folder: str | os.PathLike, *, any_owner: bool = False) -> list[Path]:
    """Delete temporaries in `folder` left by processes that no longer run; returns what was removed.

    `any_owner`: delete every temporary, whatever process made it (for a caller holding a lock
    that excludes all other writers of `folder`; a killed, not yet reaped process still looks alive).
    """
    folder = Path(folder)
    removed = []
    if not folder.is_dir():
        return removed
    for entry in folder.iterdir():
        m = _TMP.match(entry.name)
        if m and (any_owner or (int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))))):
            _remove(entry)
            removed.append(entry)
    return removed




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
