"""The teleoperation session: a task env (follower + scene) and a bare leader arm, pushed by the
simulated operator, recorded every control period.

Recording: leader, bilateral controller and follower run in lockstep at 2 ms; after every
control period (task.control_period) the controller's signals (angle, velocity, RFOB torque of
the 8 axes of both arms), the object poses and the time are kept. Per demonstration index i,
attempt a uses the seed `derive_seed(seed, "collect", i, a)` for both the scene (object placement)
and the operator's variation, so the same seeds give the same demos whatever the order or
interruptions. A failed attempt (the env's `outcome()` not ok) is not kept: the index is retried
with the next attempt's seed, up to `collect.max_attempts`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from omegaconf import DictConfig
from tensordict import TensorDict

from ssm_imitation.config import SIM_DT_S
from ssm_imitation.keys import (
    ACTION,
    DONE,
    EPISODE,
    FOLLOWER,
    IS_INIT,
    LEADER,
    N_AXES,
    NEXT,
    OBJECTS,
    OBSERVATION,
    SIGNALS,
    SIM_STATE,
    TIME,
    TRUNCATED,
)
from ssm_imitation.seeding import derive_seed, numpy_rng
from ssm_imitation.mujoco_raw import raw_model

log = logging.getLogger("ssm_imitation.collect")
SIM_DT = SIM_DT_S  # s, MuJoCo step = controller period (checked against the env's model)
BASE_BODY = "robot0_base"  # the arm's root body, in the env and in the bare leader model
SITE = "gripper0_right_grip_site"  # the gripper site the plans place (between the pads)
CORRECTIONS = ("yield", "realign")  # operator events that correct a felt contact


@dataclass
class Attempt:
    """One teleoperated trial: the recorded episode and what happened."""

    td: TensorDict  # batch [T]
    success: bool  # the env's outcome is ok (for the motion-only tasks: no failure)
    failure_kind: str | None
    truncated: bool
    info: dict  # operator variation and corrections, JSON data


class Teleoperation:
    """A task env (follower + scene) and a leader arm, reused for every trial of one collection.

    Args: the `task`, `collect` and `bilateral` config subtrees, and the root `seed` (demo seeds
    derive from it).
    """

    def __init__(self, task_cfg: DictConfig, collect_cfg: DictConfig, bilateral_cfg: DictConfig, *, seed: int):
        from ssm_imitation.control.reference import LeaderReference
        from ssm_imitation.envs.factory import make_env
        from ssm_imitation.robot.leader import AXIS_JOINTS, LeaderArm
        from ssm_imitation.teleop.operator import OperatorSettings
        from ssm_imitation.teleop.plan import load_plan

        self.task_name, self.seed = str(task_cfg.name), int(seed)
        self.max_attempts = int(collect_cfg.max_attempts)
        self.force_gain = float(bilateral_cfg.kf)
        self.env = make_env(task_cfg, bilateral_cfg, seed=self.seed)
        if abs(self.env.sim.model.opt.timestep - SIM_DT) > 1e-12:
            raise ValueError(f"the env steps {self.env.sim.model.opt.timestep} s, the collector records at {SIM_DT} s")
        self.leader = LeaderArm(like=raw_model(self.env.sim))
        self._axis_qpos = np.array([self.env.sim.model.get_joint_qpos_addr(j) for j in AXIS_JOINTS])
        self._axis_dofs = np.array([self.env.sim.model.get_joint_qvel_addr(j) for j in AXIS_JOINTS])
        self._leader_axis_qpos = np.array([self.leader.model.joint(j).qposadr[0] for j in AXIS_JOINTS])
        self._leader_base = self.leader.model.body(BASE_BODY).id
        self._reference_cls = LeaderReference
        self.plan = load_plan(self.task_name)
        self.settings = OperatorSettings.from_cfg(collect_cfg.operator)
        self.obs_signals = list(collect_cfg.obs_signals)
        self.period = float(self.env.control_period)
        self.max_steps = int(self.env.horizon)
        self.settle_steps = int(round(float(collect_cfg.settle_s) / self.period))
        self.zero_action = np.zeros(2 * N_AXES)

    # leader frame (the bare arm's world) <- env world: both arms' bases coincide
    def _to_leader(self, p_world: np.ndarray) -> np.ndarray:
        return self._r_lw @ np.asarray(p_world, float) + self._t_lw

    def _frames(self) -> None:
        env, ld = self.env, self.leader.data
        fb = env.sim.model.body_name2id(BASE_BODY)
        r_fb, x_fb = env.sim.data.body_xmat[fb].reshape(3, 3), env.sim.data.body_xpos[fb]
        mujoco.mj_kinematics(self.leader.model, ld)
        r_lb, x_lb = ld.xmat[self._leader_base].reshape(3, 3), ld.xpos[self._leader_base]
        self._r_lw = r_lb @ r_fb.T
        self._t_lw = x_lb - self._r_lw @ x_fb

    def _touch(self, env) -> tuple[np.ndarray, bool]:
        """The env's `touch()` (sides of the target the held object touches, on its floor) in the
        leader's frame: all the operator learns of the true scene, at a felt contact."""
        sides, floor = env.touch()
        return (self._r_lw @ np.array([*sides, 0.0]))[:2], floor

    def run(self, seed: int, on_period=None) -> Attempt:
        """One trial with `seed` (scene and operator variation); `on_period(k, operator)` after each period."""
        from ssm_imitation.data import action_from, observation_from
        from ssm_imitation.teleop.operator import Operator

        env = self.env
        env.reset(seed=seed)
        q0 = env.sim.data.qpos[self._axis_qpos].copy()  # the controller starts the leader here
        self.leader.reset(q0)
        self._frames()
        operator = Operator(
            self.plan, self.leader.model, numpy_rng(seed, "operator"), settings=self.settings,
            site=SITE, axis_qpos=self._leader_axis_qpos, q0=q0,
            anchors={k: self._to_leader(v) for k, v in env.anchors().items()}, touch=lambda: self._touch(env),
            dt=SIM_DT, force_gain=self.force_gain,
        )
        ctrl = env.robots[0].composite_controller
        external = (env.sim.data.qfrc_applied, self._axis_dofs) if self.settings.perturbation_target == "follower" else None
        ctrl.set_reference(self._reference_cls(self.leader, operator, follower_external=external))
        ctrl.sync()  # the new law starts at the reset state: signals valid at t = 0
        n = self.max_steps + 1
        rec = {(side, s): np.zeros((n, N_AXES), np.float32) for side in (FOLLOWER, LEADER) for s in SIGNALS}
        objs = {name: np.zeros((n, 7), np.float32) for name in env.object_poses()}
        states = np.zeros((n, env.sim.get_state().flatten().shape[0]))  # MuJoCo state (time, qpos, qvel)
        segment_starts: dict[str, float] = {}  # plan segment -> first control period it was under way (s)

        def record(k: int) -> None:  # the recording, not the operator, reads the object poses
            sig = env.robots[0].composite_controller.signals()
            for key, arr in rec.items():
                arr[k] = sig[key]
            poses = env.object_poses()
            for name, arr in objs.items():
                arr[k] = poses[name]
            states[k] = env.sim.get_state().flatten()
            segment_starts.setdefault(operator.segment, round(k * self.period, 6))

        record(0)
        k, settle = 0, self.settle_steps
        while k < self.max_steps:
            env.step(self.zero_action)
            k += 1
            record(k)
            if on_period is not None:
                on_period(k, operator)
            if operator.finished:
                if settle <= 0:
                    break
                settle -= 1
        truncated = not (operator.finished and settle <= 0)
        t = k + 1
        td = TensorDict(
            {
                EPISODE: torch.full((t,), -1, dtype=torch.int64),
                TIME: (torch.arange(t, dtype=torch.float64) * self.period).float().unsqueeze(-1),
                IS_INIT: (torch.arange(t) == 0).unsqueeze(-1),
                NEXT: {DONE: (torch.arange(t) == t - 1).unsqueeze(-1),
                       TRUNCATED: ((torch.arange(t) == t - 1) & truncated).unsqueeze(-1)},
                **{key: torch.from_numpy(arr[:t].copy()) for key, arr in rec.items()},
                OBJECTS: {name: torch.from_numpy(arr[:t].copy()) for name, arr in objs.items()},
                SIM_STATE: torch.from_numpy(states[:t].copy()),
            },
            batch_size=[t],
        )
        td.set(OBSERVATION, observation_from(td, self.obs_signals))
        td.set(ACTION, action_from(td))
        info = {
            "time_scale": operator.time_scale,
            "grip_moment": operator.grip_moment,
            "duration_s": k * self.period,
            "scene": env.scene.as_dict(),
            "segment_starts": segment_starts,
            "corrections": [e.__dict__ for e in operator.events if e.kind in CORRECTIONS],
            "touchdowns": sum(e.kind == "touchdown" for e in operator.events),
            "perturbations": sum(e.kind == "perturbation" for e in operator.events),
        }
        outcome = env.outcome()
        return Attempt(td, outcome.ok, outcome.failure_kind, truncated, info)

    def demo(self, index: int) -> tuple[TensorDict, dict]:
        """Demonstration `index`: attempts with seeds ("collect", index, a) until one succeeds."""
        max_attempts = self.max_attempts
        failed = []
        for a in range(max_attempts):
            seed = derive_seed(self.seed, "collect", index, a)
            at = self.run(seed)
            if at.success:
                at.td.set(EPISODE, torch.full((at.td.batch_size[0],), index, dtype=torch.int64))
                info = {"seed": seed, "success": True, "failure_kind": None, "attempts": a + 1,
                        "failed_attempts": failed, "truncated": at.truncated, **at.info}
                return at.td, info
            failed.append({"seed": seed, "failure_kind": at.failure_kind, "corrections": len(at.info["corrections"])})
            log.info("demo %d attempt %d failed (%s)", index, a + 1, at.failure_kind)
        raise RuntimeError(
            f"{self.task_name}: demonstration {index} failed {max_attempts} times "
            f"(failure kinds {[f['failure_kind'] for f in failed]}); the operator plan or settings do not work"
        )


