"""Where the per-task data folder `tasks/` lives (object MJCFs, operator plans)."""

from __future__ import annotations

from pathlib import Path

REPO_TASKS_DIR = Path(__file__).resolve().parents[2] / "tasks"  # source checkout / editable install
PACKAGE_TASKS_DIR = Path(__file__).resolve().parents[1] / "tasks"  # copy installed with the package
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
