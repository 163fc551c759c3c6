"""robosuite composite controller "BILATERAL": the follower side of four-channel bilateral control.

Its one part controller (`BilateralJointController`, body part "right") runs at every 2 ms substep
(robosuite calls `robot.control` once per substep) and drives the 8 axes by torque: joints 1-7 and
gripper finger A; finger B follows through the gripper's equality constraint.

    ctrl = env.robots[0].composite_controller
    ctrl.set_reference(LeaderReference(LeaderArm(), operator))   # teleoperation, or
    ctrl.set_reference(PolicyReference("hold"))                   # env.step(action[16]) feeds it
    ctrl.signals()    # {("follower"|"leader", "pos"|"vel"|"torque"): [8]} at the latest substep
    ctrl.saturated()  # any axis at its torque limit since the last call
    ctrl.held         # env actions held to the joint ranges and torque limits since the reset

robosuite finds composite-controller configs by name in its own package folder
(`load_composite_controller_config(controller="BILATERAL")` reads
`robosuite/controllers/config/default/composite/bilateral.json`, and `robot="CraneX7"` reads
`controllers/config/robots/default_cranex7.json`). Importing this module writes both files from
`controller_config()` (so from conf/bilateral/default.yaml, the one place of the defaults) when
they are missing or differ; a read-only robosuite install gets a warning instead.

The env action (16 values: leader angles rad [8], leader torques N*m [8]) goes to the reference's
`set` when it is a `PolicyReference` (the default one, in the config's `policy_reference` mode),
held to the joint ranges and servo torque limits (`action_limits`; each action that had to be
held is counted in `held`), and is ignored under teleoperation. The reference survives
env resets (robosuite rebuilds the controller on reset; the robot hands the reference over).
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np
from robosuite.controllers.composite.composite_controller import CompositeController, register_composite_controller

from ssm_imitation.control.bilateral import ArmBinding, BilateralLaw, BilateralParams
from ssm_imitation.control.reference import LeaderReference, PolicyReference
from ssm_imitation.keys import FOLLOWER, LEADER, N_AXES, POS, TORQUE, VEL
from ssm_imitation.mujoco_raw import addresses, raw_data, raw_model

NAME = "BILATERAL"
PART = "right"
ROBOT = "CraneX7"  # the robot whose default controller BILATERAL is
log = logging.getLogger(__name__)


def controller_config(bilateral_cfg: Mapping | None = None) -> dict:
    """robosuite composite-controller config for BILATERAL from the `bilateral` config subtree
    (None: the packaged default, `default_config("bilateral")`). Pass as
    `robosuite.make(..., controller_configs=...)`."""
    if bilateral_cfg is None:
        from ssm_imitation.config import default_config

        bilateral_cfg = default_config("bilateral")
    if hasattr(bilateral_cfg, "_get_node"):  # DictConfig
        from omegaconf import OmegaConf

        bilateral_cfg = OmegaConf.to_container(bilateral_cfg, resolve=True)
    params = dict(bilateral_cfg)
    BilateralParams.from_config(params)  # validate now, with a clear error
    return {
        "type": NAME,
        "composite_controller_specific_configs": params,
        "body_parts": {PART: {"type": NAME, "gripper": {"type": NAME}}},
    }


def config_files() -> list[Path]:
    """Where robosuite's `load_composite_controller_config` looks for BILATERAL by controller name
    and for the CraneX7's default controller by robot name."""
    import robosuite

    folder = Path(robosuite.__file__).parent / "controllers" / "config"
    return [folder / "default" / "composite" / f"{NAME.lower()}.json", folder / "robots" / f"default_{ROBOT.lower()}.json"]


def install_config_files() -> list[Path]:
    """Write robosuite's config files of BILATERAL (`config_files()`) with `controller_config()`
    where they are missing or differ (atomically); returns the files written. A folder that cannot
    be written is logged (then pass `controller_configs=controller_config()` to robosuite.make)."""
    text = json.dumps(controller_config(), indent=2) + "\n"
    written = []
    for path in config_files():
        try:
            if path.is_file() and path.read_text() == text:
                continue
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, path)
            written.append(path)
        except OSError as e:
            log.warning("cannot write %s (%s): load_composite_controller_config(controller=%r) will not find "
                        "it; pass controller_configs=ssm_imitation.control.controller_config()", path, e, NAME)
    return written


class BilateralJointController:
    """Part controller: the follower's 8 axes under the bilateral law against a reference source."""

    def __init__(self, sim, joint_ids, actuator_ids, mimic_joint_id, params: BilateralParams, policy_mode: str = "hold"):
        self.sim = sim
        self.model, self.data = raw_model(sim), raw_data(sim)
        self.dt = float(self.model.opt.timestep)
        self.params = params
        self.binding = ArmBinding.from_ids(self.model, self.data, joint_ids, actuator_ids, mimic_joint_id)
        self.qpos_index = self.binding.index[0].copy()
        self.reference: LeaderReference | PolicyReference = PolicyReference(policy_mode)
        self.law = self._make_law()
        self._substep = self._policy_substep
        self._steady = None  # the reference's `run_steady`, where it has one
        self._addresses = np.array(addresses(self.model, self.data), dtype=np.int64)  # for compiled runs
        self.step_count = 0
        self._synced = False

    @property
    def control_dim(self) -> int:
        return 2 * N_AXES

    @property
    def time(self) -> float:
        """Seconds since the last reset (substeps * timestep)."""
        return self.step_count * self.dt

    def _make_law(self) -> BilateralLaw:
        leader = None
        if isinstance(self.reference, LeaderReference):
            leader = self.reference.leader.binding()
        return BilateralLaw(self.params, self.binding, leader, self.dt)

    def set_reference(self, source: LeaderReference | PolicyReference) -> None:
        if not isinstance(source, (LeaderReference, PolicyReference)):
            raise TypeError(f"reference must be a LeaderReference or PolicyReference, got {type(source).__name__}")
        if isinstance(source, LeaderReference) and abs(source.leader.dt - self.dt) > 1e-12:
            raise ValueError(f"leader timestep {source.leader.dt} s differs from the follower's {self.dt} s")
        self.reference = source
        self.law = self._make_law()
        self._substep = source.step if isinstance(source, LeaderReference) else self._policy_substep
        self._steady = getattr(source, "run_steady", None)
        self._synced = False

    def sync(self) -> None:
        """Start the law and the reference at the follower's current state (the leader at rest at
        the follower's pose). Runs by itself at the first substep after a reset."""
        mujoco.mj_forward(self.model, self.data)  # mass matrix and bias forces at this state
        q0 = self.data.qpos[self.qpos_index]
        self.reference.reset(q0)
        self.law.reset()
        self._synced = True

    def reset_goal(self) -> None:
        self.step_count = 0
        self._synced = False

    def set_goal(self, action: np.ndarray) -> None:
        if isinstance(self.reference, PolicyReference):
            if not self._synced:
                self.sync()
            self.reference.set(action, self.time)

    def _policy_substep(self, t: float, law: BilateralLaw) -> None:
        ref = self.reference
        ref.sample(t)
        law.step_policy(ref.angles, ref.torques)

    def run_controller(self) -> None:
        """One substep: the sim's data must be at step1 (or forward) of the current state."""
        if not self._synced:
            self.sync()
        self._substep(self.time, self.law)  # the reference's kind, bound at set_reference
        self.step_count += 1

    def run_steady(self, limit: int) -> int:
        """Up to `limit` whole substeps (the sim's step1 and step2 included) in compiled code, where
        the reference can (`LeaderReference.run_steady`); returns how many ran (0: run the next one
        as robosuite does: step1, `run_controller`, step2)."""
        if not self._synced or self._steady is None:
            return 0
        k = self._steady(self.step_count, self.dt, self.law, self._addresses, limit)
        self.step_count += k
        return k

    @property
    def steady(self) -> bool:
        """Whether the reference can run substeps in compiled code (`run_steady`)."""
        return self._steady is not None


@register_composite_controller
class BilateralCompositeController(CompositeController):
    """Composite controller "BILATERAL" (see the module docstring)."""

    name = NAME

    def _init_controllers(self):
        arm_cfg = self.part_controller_config[PART]
        grip_cfg = self.part_controller_config.get(f"{PART}_gripper")
        if grip_cfg is None:
            raise ValueError("BILATERAL needs the CRANE-X7 gripper (axis 8 = finger A)")
        model = raw_model(self.sim)
        joints = list(arm_cfg["joint_indexes"]["joints"]) + [grip_cfg["joint_indexes"]["joints"][0]]
        arm_acts = [model.actuator(n).id for n in self.robot_model.arm_actuators]
        acts = arm_acts + [grip_cfg["joint_indexes"]["actuators"][0]]
        mimic = grip_cfg["joint_indexes"]["joints"][1]
        cfg = self.composite_controller_specific_config or {}
        params = BilateralParams.from_config(cfg)
        part = BilateralJointController(self.sim, joints, acts, mimic, params, cfg.get("policy_reference", "hold"))
        self.part_controllers[PART] = part
        jr = model.jnt_range[joints]
        lim = part.binding.torque_limit
        low, high = np.concatenate([jr[:, 0], -lim]), np.concatenate([jr[:, 1], lim])
        low.setflags(write=False)
        high.setflags(write=False)
        self._limits = (low, high)
        self.held = 0

    @property
    def part(self) -> BilateralJointController:
        return self.part_controllers[PART]

    def setup_action_split_idx(self):
        self._action_split_indexes[PART] = (0, 2 * N_AXES)

    def set_goal(self, all_action):
        """Policy reference, held to the joint ranges (rad) and servo torque limits (N*m); an action
        outside them as float32 tells (the env's float32 action spec: a command at a bound's
        float32 value is at the bound) counts in `held`."""
        goal = np.clip(all_action, *self._limits)
        if not np.array_equal(goal.astype(np.float32), np.asarray(all_action, dtype=np.float32)):
            self.held += 1
        self.part.set_goal(goal)

    def reset(self):
        self.part.reset_goal()
        self.held = 0

    def update_state(self):
        pass  # joint space: no end-effector origin to track

    def run_controller(self, enabled_parts=None):
        self.part.run_controller()
        return {}

    @property
    def action_limits(self):
        """Leader angles: the joint ranges (rad); leader torques: the actuator limits (N*m). Constant,
        computed once (robosuite reads it at every substep)."""
        return self._limits

    # --- the API the collector and the evaluation use ---
    @property
    def reference(self):
        return self.part.reference

    @property
    def time(self) -> float:
        return self.part.time

    def set_reference(self, source) -> None:
        """Attach a `LeaderReference` (teleoperation) or a `PolicyReference` (autonomous)."""
        self.part.set_reference(source)

    def sync(self) -> None:
        self.part.sync()

    def signals(self) -> dict[tuple[str, str], np.ndarray]:
        """Angles (rad), velocities (rad/s) and RFOB reaction torques (N*m) [8] of both sides at the
        latest substep (copies). Under a policy, the leader's are the reference's."""
        law = self.part.law
        th, om, re = law.theta, law.omega, law.reaction
        out = {}
        for row, side in ((0, FOLLOWER), (1, LEADER)):
            out[(side, POS)] = th[row].copy()
            out[(side, VEL)] = om[row].copy()
            out[(side, TORQUE)] = re[row].copy()
        return out

    def motor_torque(self) -> np.ndarray:
        """Follower motor torques (N*m) [8] applied at the latest substep."""
        return self.part.law.motor_torque[0].copy()

    def saturated(self) -> bool:
        """True if any axis hit its torque limit since the last call."""
        return self.part.law.pop_saturated()


install_config_files()
