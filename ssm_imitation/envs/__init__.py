"""Simulation side: importing this package registers with robosuite the CRANE-X7 robot and
gripper (ssm_imitation.robot), the BILATERAL controller (ssm_imitation.control) and the task
environments UpDownRepetitive, UpDownTwice, CupPlacing, CaseLoading.

    from ssm_imitation.envs import make_env, make_torchrl_env
"""

import ssm_imitation.robot  # noqa: F401, I001  (registers robot "CraneX7" and its gripper; first)
import ssm_imitation.control  # noqa: F401  (registers the BILATERAL composite controller)
from ssm_imitation.envs.factory import make_env, make_torchrl_env
from ssm_imitation.envs.tasks import CaseLoading, CupPlacing, UpDownRepetitive, UpDownTwice

__all__ = [
    "make_env",
    "make_torchrl_env",
    "CaseLoading",
    "CupPlacing",
    "UpDownRepetitive",
    "UpDownTwice",
]
