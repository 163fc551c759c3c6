"""The leader arm: a second, bare CRANE-X7 (own MjModel/MjData, no scene), stepped in lockstep with
the follower at the follower's timestep."""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from ssm_imitation.control.bilateral import ArmBinding
from ssm_imitation.keys import N_AXES
from ssm_imitation.robot.crane_x7 import CraneX7, CraneX7Gripper

ARM_JOINTS = [f"robot0_joint{i}" for i in range(1, 8)]
ARM_ACTUATORS = [f"robot0_torq_j{i}" for i in range(1, 8)]
FINGER_A, FINGER_B, FINGER_ACTUATOR = "gripper0_right_finger_a", "gripper0_right_finger_b", "gripper0_right_torq_finger"
AXIS_JOINTS = ARM_JOINTS + [FINGER_A]
AXIS_ACTUATORS = ARM_ACTUATORS + [FINGER_ACTUATOR]


def compile_bare_arm() -> mujoco.MjModel:
    """The MuJoCo model of a bare CRANE-X7 with its gripper (robot 0's names, no scene)."""
    arm = CraneX7(idn=0)
    arm.add_gripper(CraneX7Gripper(idn="0_right"))  # the names robosuite gives robot 0
    return mujoco.MjModel.from_xml_string(arm.get_xml())


class LeaderArm:
    """Bare CRANE-X7 on a fixed base. `q`, `qd`: the 8 axes (rad, rad/s; axis 8 = finger A).

    One 2 ms step = `begin_step()` (positions-dependent quantities: mass matrix, bias forces, for
    the controller), the bilateral torque written to `data.ctrl`, then `step(tau_ext)`.
    `step` alone also works (it begins the step itself)."""

    _MODEL: mujoco.MjModel | None = None  # compiled once per process, copied per instance

    def __init__(self, like: mujoco.MjModel | None = None, contacts: bool = False):
        """`like`: copy the follower's physics options (timestep, integrator, solver cone, gravity,
        fluid) so both arms are integrated the same way. `contacts`: self-collision of the leader's
        links; off by default (a bare arm moved by hand in free space; joint limits still hold),
        which takes about 40% off the leader's step."""
        if LeaderArm._MODEL is None:
            LeaderArm._MODEL = compile_bare_arm()
        self.model = copy.copy(LeaderArm._MODEL)
        if like is not None:
            o, lo = self.model.opt, like.opt
            o.timestep, o.integrator, o.cone, o.impratio = lo.timestep, lo.integrator, lo.cone, lo.impratio
            o.gravity[:], o.density, o.viscosity = lo.gravity, lo.density, lo.viscosity
        if not contacts:
            self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        self.data = mujoco.MjData(self.model)
        qadr = [self.model.joint(j).qposadr[0] for j in AXIS_JOINTS]
        dadr = [self.model.joint(j).dofadr[0] for j in AXIS_JOINTS]
        if qadr != list(range(N_AXES)) or dadr != list(range(N_AXES)):
            raise RuntimeError(f"leader axes are expected first in qpos/qvel, got {qadr} / {dadr}")
        self._mimic_q = self.model.joint(FINGER_B).qposadr[0]
        self.tau_ext = self.data.qfrc_applied[:N_AXES]  # N*m, the external torque on the axes (a view)
        self.q = self.data.qpos[:N_AXES]  # views into the data
        self.qd = self.data.qvel[:N_AXES]
        self._begun = False

    def binding(self) -> ArmBinding:
        """The 8 axes' indexes in this arm's model, for `BilateralLaw`."""
        return ArmBinding.from_names(self.model, self.data, AXIS_JOINTS, AXIS_ACTUATORS, FINGER_B)

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def reset(self, q0: np.ndarray) -> None:
        """Rest at `q0` (rad, [8]; finger B follows finger A)."""
        q0 = np.asarray(q0, dtype=np.float64)
        if q0.shape != (N_AXES,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"leader reset needs {N_AXES} finite angles (rad), got {q0!r}")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:N_AXES] = q0
        self.data.qpos[self._mimic_q] = q0[N_AXES - 1]
        mujoco.mj_forward(self.model, self.data)
        self._begun = True  # mj_forward computed what begin_step would

    def begin_step(self) -> None:
        """mj_step1: mass matrix and bias forces at the current state, for the controller."""
        if not self._begun:
            mujoco.mj_step1(self.model, self.data)
            self._begun = True

    @property
    def begun(self) -> bool:
        """Whether the current step's step1 has run (`begin_step`, or `reset`'s forward pass)."""
        return self._begun

    def step(self, tau_ext: np.ndarray) -> None:
        """Advance one timestep with the bilateral torque in `data.ctrl` plus `tau_ext` (N*m, [8])."""
        self.begin_step()
        self.tau_ext[:] = tau_ext
        mujoco.mj_step2(self.model, self.data)
        self._begun = False

