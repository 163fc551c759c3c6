"""The per-task data folder `tasks/` (object MJCFs, operator plans): where it lives, and a digest of
one task's files (part of a demonstration set's identity: a changed asset or plan is a new set)."""

from __future__ import annotations

import hashlib
from pathlib import Path

REPO_TASKS_DIR = Path(__file__).resolve().parents[1] / "tasks"  # source checkout / editable install
PACKAGE_TASKS_DIR = Path(__file__).resolve().parent / "tasks"  # copy installed with the package
_MARKER = Path("cup_placing") / "cup.xml"


def tasks_dir() -> Path:
    """The `tasks/` folder: the repo's, or the copy installed as package data `ssm_imitation/tasks`."""
    for d in (REPO_TASKS_DIR, PACKAGE_TASKS_DIR):
        if (d / _MARKER).is_file():  # a bare `tasks/` of some other package is not ours
            return d
    raise FileNotFoundError(f"no tasks folder found at {REPO_TASKS_DIR} or {PACKAGE_TASKS_DIR}")


def task_asset(task: str, filename: str) -> Path:
    """Path of one asset file of a task, e.g. task_asset("cup_placing", "cup.xml")."""
    path = tasks_dir() / task / filename
    if not path.is_file():
        raise FileNotFoundError(f"task asset {filename!r} of task {task!r} not found at {path}")
    return path


def task_digest(task: str) -> str:
    """SHA-256 (hex, 16 digits) of every file of `tasks/<task>/` (names and contents); "" for a task
    without a folder."""
    folder = tasks_dir() / task
    if not folder.is_dir():
        return ""
    h = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        h.update(path.relative_to(folder).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()[:16]
