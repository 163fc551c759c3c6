"""The four task environments (paper, section IV), registered with robosuite on import.

Object geometry comes from the MJCFs under tasks/<task>/ (read back from the compiled model);
positions and detection bounds from conf/task/<task>.yaml.
"""

from __future__ import annotations

import numpy as np
from robosuite.models.objects import MujocoXMLObject
from robosuite.utils.mjcf_utils import array_to_string

from ssm_imitation.envs.task_env import RESTING_TOLERANCE, TaskEnv
from ssm_imitation.task_files import task_asset

OBJECT_KEYS = (*TaskEnv.required_keys, "object_pos", "tilt_limit", "release_angle")  # object tasks' config


def _free_object(task: str, filename: str, name: str) -> MujocoXMLObject:
    return MujocoXMLObject(str(task_asset(task, filename)), name=name, joints="default", obj_type="all")


def _fixture(task: str, filename: str, name: str, world_pos: np.ndarray, obj_type: str = "all") -> MujocoXMLObject:
    """A body fixed to the table (no joint) with its origin at `world_pos` (m)."""
    obj = MujocoXMLObject(str(task_asset(task, filename)), name=name, joints=None, obj_type=obj_type)
    obj.get_obj().set("pos", array_to_string(world_pos))
    return obj


class UpDownRepetitive(TaskEnv):
    """Up-and-down motion repeated for 10 s. No objects, no success criterion (ends by the horizon)."""

    task_name = "up_down_repetitive"


class UpDownTwice(TaskEnv):
    """Up-and-down twice, then stop (needs long memory). No objects, no success criterion."""

    task_name = "up_down_twice"


class CupPlacing(TaskEnv):
    """Grasp the empty cup (7 cm x 9 cm) and place it upright in the 12 cm target square.

    The square is a flat visual marker (`task.scene.target: square`, the fixed scene) or a tray with a
    3 cm rim the cup meets on contact (`tray`, the varied scene), moved and lifted per trial.
    Success: the cup's centre over the square and the cup resting on its surface, tilt at most
    task.tilt_limit, released (no gripper contact, finger A >= task.release_angle).
    """

    task_name = "cup_placing"
    required_keys = (*OBJECT_KEYS, "target_pos")
    TARGETS = {"square": ("target.xml", "visual"), "tray": ("tray.xml", "all")}

    def _load_objects(self):
        kind = self.task_cfg["scene"].get("target", "square")
        if kind not in self.TARGETS:
            raise ValueError(f"scene.target must be one of {sorted(self.TARGETS)}, got {kind!r}")
        filename, obj_type = self.TARGETS[kind]
        self.item_name = "cup"
        self.item = _free_object(self.task_name, "cup.xml", "cup")
        self.target = _fixture(self.task_name, filename, "target", self.world(self.task_cfg["target_pos"]),
                               obj_type=obj_type)
        self.fixture = self.target if kind == "tray" else None
        return [self.item, self.target]

    def _setup_references(self):
        super()._setup_references()
        m, p = self.sim.model, self.target.naming_prefix
        surface = m.geom_name2id(p + ("floor" if self.fixture is not None else "square"))
        self.target_half_side = float(m.geom_size[surface][0]) - (0.005 if self.fixture is not None else 0.0)  # (m)
        self._surface = float(m.geom_pos[surface][2] + m.geom_size[surface][2])  # its top above the origin (m)
        self._nominal_target = self.world(self.task_cfg["target_pos"])  # centre of the square on the table (m)

    @property
    def target_pos(self) -> np.ndarray:
        """Centre of this trial's target surface (m, world)."""
        origin = self.target_origin if self.fixture is not None else self._nominal_target
        return origin + np.array([0.0, 0.0, self._surface if self.fixture is not None else 0.0])

    def target_centre(self):
        return self.target_pos - self.item_bottom  # upright resting centre

    def _target_boxes(self):
        half = self.target_half_side
        return (self.target_pos[:2], [half, half]), (self.target_centre(), [half, half, RESTING_TOLERANCE])

    def anchors(self):
        """Nominal places (m, world): the cup's underside, the target surface's centre."""
        surface = self._surface if self.fixture is not None else 0.0
        return {"cup": self.item_home.copy(), "target": self._nominal_target + np.array([0.0, 0.0, surface])}


class CaseLoading(TaskEnv):
    """Grasp the paper box (21 x 3 x 8 cm) and stand it in the case (22 cm inside, 1 cm clearance).

    The case is moved along its length and lifted per trial (task.scene). Success: the box's centre
    inside the case's inner footprint and the box resting on the case floor (not on the rim), tilt
    at most task.tilt_limit, released.
    """

    task_name = "case_loading"
    required_keys = (*OBJECT_KEYS, "case_pos")

    def _load_objects(self):
        self.item_name = "box"
        self.item = _free_object(self.task_name, "box.xml", "box")
        self.case = _fixture(self.task_name, "case.xml", "case", self.world(self.task_cfg["case_pos"]))
        self.fixture = self.case
        return [self.item, self.case]

    def _setup_references(self):
        super()._setup_references()
        m, p = self.sim.model, self.case.naming_prefix
        floor, side, end = (m.geom_name2id(p + g) for g in ("floor", "wall_left", "wall_front"))
        # inner cavity from the compiled geoms: floor top above the origin, inner half-length (x), half-width (y) (m)
        self._floor_top = np.array([0.0, 0.0, m.geom_pos[floor][2] + m.geom_size[floor][2]])
        self.case_inner_half = np.array(
            [m.geom_pos[end][0] - m.geom_size[end][0], m.geom_pos[side][1] - m.geom_size[side][1]]
        )

    @property
    def case_floor_top(self) -> np.ndarray:
        """Centre of this trial's inner floor surface (m, world)."""
        return self.target_origin + self._floor_top

    def target_centre(self):
        return self.case_floor_top - self.item_bottom  # upright resting centre on the floor

    def _target_boxes(self):
        return (self.case_floor_top[:2], self.case_inner_half), (self.target_centre(), [*self.case_inner_half, RESTING_TOLERANCE])

    def anchors(self):
        """Nominal places (m, world): the box's underside, the case's inner floor centre."""
        return {"box": self.item_home.copy(), "case": self.world(self.task_cfg["case_pos"]) + self._floor_top}
