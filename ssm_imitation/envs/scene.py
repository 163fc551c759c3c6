"""Per-trial scene variation: what the arm meets on contact varies, what only a camera sees stays small.

A scene config (conf/scene/*.yaml, one section per task; `task.scene` is the task's section) gives
half-ranges and ranges; `sample_scene(cfg, rng)` draws one trial's `Scene` from the env's seeded
generator, so the same seed gives the same scene. All draws are uniform.

    object_offset_m   [x, y] half-range (m) of the object's placement from its nominal place
    target_offset_m   [x, y] half-range (m) of the target's (tray, case) placement from nominal
    target_height_m   [lo, hi] (m) height of a pad under the target (met at touch-down)
    mass_scale        [lo, hi] factor on the object's mass (and inertia)
    friction_scale    [lo, hi] factor on the object's sliding friction
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

FIELDS = ("object_offset_m", "target_offset_m", "target_height_m", "mass_scale", "friction_scale")
NOMINAL = {"object_offset_m": [0.0, 0.0], "target_offset_m": [0.0, 0.0], "target_height_m": [0.0, 0.0],
           "mass_scale": [1.0, 1.0], "friction_scale": [1.0, 1.0]}


@dataclass(frozen=True)
class Scene:
    """One trial's draw: offsets (m, table plane x/y), pad height (m), mass and friction factors."""

    object_offset: tuple[float, float]
    target_offset: tuple[float, float]
    target_height: float
    mass_scale: float
    friction_scale: float

    def as_dict(self) -> dict:
        """Plain JSON data (episode info, trial records)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    def misalignment(self) -> float:
        """How far (m) the target lies from where a motion aimed at the nominal places brings the
        object, carried as it was grasped: the larger of |x| and |y| of the target's offset less the
        object's. Past the clearance (case loading: 5 mm a side) such a motion meets a wall or rim."""
        return float(max(abs(t - o) for t, o in zip(self.target_offset, self.object_offset)))


def scene_ranges(cfg: Mapping | None) -> dict:
    """The task's scene section with every field (missing ones nominal), checked: a ValueError names
    the field and what is allowed."""
    cfg = dict(cfg or {})
    unknown = set(cfg) - set(FIELDS) - {"target"}
    if unknown:
        raise ValueError(f"unknown scene keys {sorted(unknown)}; known: {list(FIELDS)} and target")
    out = {k: [float(x) for x in cfg.get(k, NOMINAL[k])] for k in FIELDS}
    for k, (a, b) in out.items():
        if len(out[k]) != 2:
            raise ValueError(f"scene.{k} must be 2 numbers, got {out[k]}")
        if k.endswith("offset_m") and (a < 0 or b < 0):
            raise ValueError(f"scene.{k} is a half-range [x, y] (m), each >= 0, got {out[k]}")
        if not k.endswith("offset_m") and not a <= b:
            raise ValueError(f"scene.{k} is a range [lo, hi] with lo <= hi, got {out[k]}")
        if k.endswith("scale") and a <= 0:
            raise ValueError(f"scene.{k} must be > 0, got {out[k]}")
    if out["target_height_m"][0] < 0:
        raise ValueError(f"scene.target_height_m must be >= 0 m (a pad under the target), got {out['target_height_m']}")
    return out


def sample_scene(cfg: Mapping | None, rng: np.random.Generator) -> Scene:
    """One trial's scene from the ranges of `cfg` (see `scene_ranges`), drawn from `rng`."""
    r = scene_ranges(cfg)

    def half(k):
        return tuple(float(rng.uniform(-h, h)) if h > 0 else 0.0 for h in r[k])

    def span(k):
        lo, hi = r[k]
        return float(rng.uniform(lo, hi)) if hi > lo else lo

    return Scene(object_offset=half("object_offset_m"), target_offset=half("target_offset_m"),
                 target_height=span("target_height_m"), mass_scale=span("mass_scale"),
                 friction_scale=span("friction_scale"))
