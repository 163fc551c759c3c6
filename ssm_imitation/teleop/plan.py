"""Operator task plans: `tasks/<task>/plan.yaml`, loaded and validated into a `Plan`.

A plan is what the person at the leader arm means to do, as data: a list of segments, each a
minimum-jerk move of the gripper site to a Cartesian target (an offset in the robot base frame
from a named anchor: "base" or a nominal place the task env reports, e.g. "cup", "case") with an
orientation (roll, pitch, yaw of the site in the base frame, deg), and a gripper command (finger-A
angle in deg, or "grip": squeeze with the trial's grip moment). A `repeat` item repeats a list of
segments. Per segment, `jitter_m` bounds the per-trial random offset of the target (m; one number for all
axes or [x, y, z]); `on_contact` says what the operator does when it feels an obstacle during
the segment: `yield` (stop pushing, pause, retry from where the arm is) or `realign` (placing into a
tray or case: landing on its floor ends the segment; meeting a wall or rim makes the operator back
off and shift away from it, first by `step_m` (m), then retry). Without it the operator pushes through (e.g. the weight of a
lifted cup).

    rpy_deg: [0, 180, 0]           # default site orientation
    segments:
      - {name: approach, duration_s: 2.0, to: {anchor: cup, offset_m: [-0.1, 0, 0.05]}, gripper: 60}
      - {name: grasp, duration_s: 0.6, gripper: grip}
      - repeat: 2
        segments: [...]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import yaml

from ssm_imitation.task_files import tasks_dir

GRIP = "grip"
ON_CONTACT = ("yield", "realign")
_SEGMENT_KEYS = {"name", "duration_s", "to", "rpy_deg", "gripper", "jitter_m", "on_contact", "step_m"}
_TARGET_KEYS = {"anchor", "offset_m"}


class PlanError(ValueError):
    """A plan file is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class Segment:
    """One minimum-jerk move (or hold, when `anchor` is None) of duration `duration_s` (s)."""

    name: str
    duration_s: float
    anchor: str | None  # target = anchor + offset_m (m, base-frame axes); None: keep the pose
    offset_m: tuple[float, float, float]
    rpy_deg: tuple[float, float, float] | None  # site orientation at the end (deg); None: keep
    gripper: float | str | None  # finger-A target (deg), "grip", or None: keep
    jitter_m: tuple[float, float, float]  # per-trial random target offset bound (m), per axis
    on_contact: str | None  # "yield", "realign" or None (push through)
    step_m: float = 0.0  # m, the first realignment shift ("realign")


@dataclass(frozen=True)
class Plan:
    task: str
    rpy_deg: tuple[float, float, float]
    segments: tuple[Segment, ...]

    @property
    def duration_s(self) -> float:
        """Nominal duration (s), without per-trial scaling or corrections."""
        return float(sum(s.duration_s for s in self.segments))

    def anchors(self) -> set[str]:
        """Anchor names the plan refers to (besides "base")."""
        return {s.anchor for s in self.segments if s.anchor not in (None, "base")}


def plan_path(task: str) -> Path:
    return tasks_dir() / task / "plan.yaml"


def load_plan(task_or_path: str | Path) -> Plan:
    """Load and validate a plan: a task name (`tasks/<task>/plan.yaml`) or a yaml path."""
    path = Path(task_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = plan_path(str(task_or_path))
    if not path.is_file():
        raise PlanError(f"no operator plan at {path}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise PlanError(f"{path}: not valid YAML: {e}") from e
    return parse_plan(raw, task=path.parent.name, where=str(path))


def parse_plan(raw: object, task: str, where: str = "plan") -> Plan:
    """Validate a plan given as plain data (the parsed YAML)."""
    if not isinstance(raw, dict) or "segments" not in raw:
        raise PlanError(f"{where}: a plan is a mapping with a 'segments' list")
    unknown = set(raw) - {"rpy_deg", "segments"}
    if unknown:
        raise PlanError(f"{where}: unknown top-level keys {sorted(unknown)}")
    rpy = _vec3(raw.get("rpy_deg"), f"{where}: rpy_deg")
    segments = tuple(_segments(raw["segments"], where))
    if not segments:
        raise PlanError(f"{where}: no segments")
    if segments[0].rpy_deg is None:
        segments = (Segment(**{**segments[0].__dict__, "rpy_deg": rpy}),) + segments[1:]
    return Plan(task=task, rpy_deg=rpy, segments=segments)


def _segments(items: object, where: str):
    if not isinstance(items, list):
        raise PlanError(f"{where}: 'segments' must be a list")
    for i, item in enumerate(items):
        at = f"{where}: segment {i}"
        if not isinstance(item, dict):
            raise PlanError(f"{at}: must be a mapping")
        if "repeat" in item:
            n = item["repeat"]
            if not isinstance(n, int) or n < 1 or set(item) != {"repeat", "segments"}:
                raise PlanError(f"{at}: a repeat item is {{repeat: N >= 1, segments: [...]}}")
            inner = list(_segments(item["segments"], at))
            for _ in range(n):
                yield from inner
            continue
        yield _segment(item, at)


def _segment(item: dict, at: str) -> Segment:
    unknown = set(item) - _SEGMENT_KEYS
    if unknown:
        raise PlanError(f"{at}: unknown keys {sorted(unknown)} (known: {sorted(_SEGMENT_KEYS)})")
    name = item.get("name")
    if not isinstance(name, str) or not name:
        raise PlanError(f"{at}: needs a 'name'")
    at = f"{at} ({name})"
    dur = item.get("duration_s")
    if not isinstance(dur, (int, float)) or not dur > 0:
        raise PlanError(f"{at}: duration_s must be a number > 0 (s), got {dur!r}")
    anchor, offset = None, (0.0, 0.0, 0.0)
    if "to" in item:
        to = item["to"]
        if not isinstance(to, dict) or not isinstance(to.get("anchor"), str) or set(to) - _TARGET_KEYS:
            raise PlanError(f"{at}: 'to' is {{anchor: NAME, offset_m: [x, y, z]}}")
        anchor, offset = to["anchor"], _vec3(to.get("offset_m", [0, 0, 0]), f"{at}: offset_m")
    rpy = _vec3(item["rpy_deg"], f"{at}: rpy_deg") if "rpy_deg" in item else None
    grip = item.get("gripper")
    if grip is not None and grip != GRIP and not isinstance(grip, (int, float)):
        raise PlanError(f"{at}: gripper is an angle (deg) or {GRIP!r}, got {grip!r}")
    jitter = item.get("jitter_m", 0.0)
    jitter = (jitter,) * 3 if isinstance(jitter, (int, float)) else _vec3(jitter, f"{at}: jitter_m")
    if min(jitter) < 0:
        raise PlanError(f"{at}: jitter_m must be >= 0 (m)")
    on_contact, step = item.get("on_contact"), item.get("step_m", 0.0)
    if on_contact not in (None, *ON_CONTACT):
        raise PlanError(f"{at}: on_contact must be one of {ON_CONTACT}, got {on_contact!r}")
    if on_contact is not None and anchor is None:
        raise PlanError(f"{at}: on_contact needs a 'to' target (a move)")
    if on_contact == "realign" and not (isinstance(step, (int, float)) and step > 0):
        raise PlanError(f"{at}: on_contact: realign needs step_m > 0 (m, the first shift away from a wall), got {step!r}")
    if on_contact != "realign" and "step_m" in item:
        raise PlanError(f"{at}: 'step_m' given without on_contact: realign")
    return Segment(name, float(dur), anchor, offset, rpy, float(grip) if isinstance(grip, (int, float)) else grip,
                   tuple(float(j) for j in jitter), on_contact, float(step))


def _vec3(v: object, at: str) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3 or not all(isinstance(x, (int, float)) for x in v):
        raise PlanError(f"{at}: expected 3 numbers, got {v!r}")
    return tuple(float(x) for x in v)
