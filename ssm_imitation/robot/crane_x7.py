"""CRANE-X7 robot and gripper as robosuite models (MJCF in `assets/`; numbers from the published
link/servo table of rt-net/crane_x7_ros and the ROBOTIS datasheets).

Axes: joints 1-7 of the arm (`CraneX7`) and axis 8 = gripper finger A (`CraneX7Gripper`; finger B
follows A through an equality constraint). Angles in rad, torques in N*m.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from robosuite.models.grippers.gripper_model import GripperModel
from robosuite.models.robots.manipulators.manipulator_model import ManipulatorModel

ASSETS = Path(__file__).resolve().parent / "assets"
ARM_XML = ASSETS / "crane_x7.xml"
GRIPPER_XML = ASSETS / "crane_x7_gripper.xml"

# A working pose above the table: shoulder leaned forward, elbow bent, hand pointing down (rad).
INIT_ARM_QPOS = np.array([0.0, -0.3, 0.0, -2.0, 0.0, -0.84, 0.0])
INIT_FINGER = 0.5236  # rad, 30 deg open (fingertip gap about 58 mm)
TABLE_HEIGHT = 0.8  # m, robosuite's default table top (Lift: table_offset z)


class CraneX7(ManipulatorModel):
    """CRANE-X7 arm (7 joints, torque-driven) with its one-motor gripper by default."""

    arms = ["right"]

    def __init__(self, idn=0):
        super().__init__(str(ARM_XML), idn=idn)

    @property
    def default_base(self):
        return "NullMount"  # the arm stands on the table top on its 5 mm plate

    @property
    def default_gripper(self):
        return {"right": "CraneX7Gripper"}

    @property
    def default_controller_config(self):
        return {"right": "default_cranex7"}

    @property
    def init_qpos(self):
        return INIT_ARM_QPOS.copy()

    @property
    def base_xpos_offset(self):
        # Base on the table top, 0.1 m in from the table's near edge (robosuite's "table" convention:
        # a function of the table length, m).
        return {
            "bins": (-0.35, -0.1, TABLE_HEIGHT),
            "empty": (-0.3, 0, 0),
            "table": lambda table_length: (-table_length / 2 + 0.1, 0, TABLE_HEIGHT),
        }

    @property
    def top_offset(self):
        return np.array((0, 0, 0.70))

    @property
    def _horizontal_radius(self):
        return 0.65

    @property
    def arm_type(self):
        return "single"


class CraneX7Gripper(GripperModel):
    """CRANE-X7 gripper: finger A on axis 8 (torque motor), finger B a mimic of A.

    The robosuite action (one value in [-1, 1]) maps linearly onto the motor's torque range
    (+-4.1 N*m); positive opens. The BILATERAL controller drives the motor torque directly.
    """

    def __init__(self, idn=0):
        super().__init__(str(GRIPPER_XML), idn=idn)

    def format_action(self, action):
        if len(action) != self.dof:
            raise ValueError(f"CraneX7Gripper takes {self.dof} action value, got {len(action)}")
        self.current_action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        return self.current_action

    @property
    def init_qpos(self):
        return np.array([INIT_FINGER, INIT_FINGER])  # finger A, finger B (mimic)

    @property
    def _important_geoms(self):
        return {
            "left_finger": ["finger_a_link", "finger_a_pad"],
            "right_finger": ["finger_b_link", "finger_b_pad"],
            "left_fingerpad": ["finger_a_pad"],
            "right_fingerpad": ["finger_b_pad"],
        }
