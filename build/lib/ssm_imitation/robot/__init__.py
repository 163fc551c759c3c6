"""CRANE-X7 for robosuite: importing this package registers the robot "CraneX7", the gripper
"CraneX7Gripper" and the composite controller "BILATERAL" (the robot's default controller).

After `import ssm_imitation.robot`:
    robosuite.make("Lift", robots="CraneX7", has_renderer=False, has_offscreen_renderer=False,
                   use_camera_obs=False)
"""

from __future__ import annotations

from robosuite.models.grippers import register_gripper
from robosuite.robots import ROBOT_CLASS_MAPPING

from ssm_imitation.robot.crane_x7 import ARM_XML, GRIPPER_XML, CraneX7, CraneX7Gripper
from ssm_imitation.robot.leader import LeaderArm
from ssm_imitation.robot.robot import CraneX7Robot  # also registers the BILATERAL controller

register_gripper(CraneX7Gripper)  # CraneX7 itself registers through robosuite's model metaclass
ROBOT_CLASS_MAPPING["CraneX7"] = CraneX7Robot

__all__ = ["ARM_XML", "GRIPPER_XML", "CraneX7", "CraneX7Gripper", "CraneX7Robot", "LeaderArm"]
