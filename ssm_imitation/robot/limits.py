"""The physical limits of the CRANE-X7's 8 axes, read from its MuJoCo model (not restated here)."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ssm_imitation.robot.leader import AXIS_ACTUATORS, AXIS_JOINTS, compile_bare_arm


@dataclass(frozen=True)
class AxisLimits:
    """Per axis (joints 1-7, then gripper finger A): joint range (rad) and servo torque limit (N*m)."""

    angle_low: np.ndarray  # [8] rad
    angle_high: np.ndarray  # [8] rad
    torque: np.ndarray  # [8] N*m, |torque| the servo can produce (the actuator's ctrlrange)


@functools.cache
def axis_limits() -> AxisLimits:
    """The limits of the arm model the simulation runs (the bare CRANE-X7 with its gripper)."""
    model = compile_bare_arm()
    ranges = np.array([model.joint(j).range for j in AXIS_JOINTS], dtype=np.float64)
    torque = np.array([model.actuator(a).ctrlrange[1] for a in AXIS_ACTUATORS], dtype=np.float64)
    for a in (ranges, torque):
        a.setflags(write=False)
    return AxisLimits(ranges[:, 0], ranges[:, 1], torque)


def reference_envelope() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) [16] of a reference the robot can follow: the leader angles within the joint
    ranges (rad), then the leader torques within the servo limits (N*m). What the bilateral
    controller holds a command to in process, and what the learning server holds a reply to."""
    lim = axis_limits()
    return np.concatenate([lim.angle_low, -lim.torque]), np.concatenate([lim.angle_high, lim.torque])
