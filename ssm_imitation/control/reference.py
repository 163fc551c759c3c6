"""Reference sources for the follower: the leader arm (teleoperation) or a policy's action."""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np

from ssm_imitation.control.bilateral import ArmBinding, BilateralLaw
from ssm_imitation.control.lockstep import policy_substeps, teleop_substeps
from ssm_imitation.keys import N_AXES
from ssm_imitation.mujoco_raw import addresses, step_functions


class Leader(Protocol):
    """The leader arm as the controller sees it (ssm_imitation.robot.LeaderArm is one): 8 axes,
    stepped in lockstep with the follower."""

    model: mujoco.MjModel
    data: mujoco.MjData
    q: np.ndarray  # [8] rad, view of the arm's angles
    qd: np.ndarray  # [8] rad/s, view of its rates
    tau_ext: np.ndarray  # [8] N*m, view of the external torque on its axes
    dt: float  # s, its timestep (the follower's)
    begun: bool  # the current step's step1 has run

    def binding(self) -> ArmBinding:
        """The 8 axes' indexes in the arm's model, for `BilateralLaw`."""

    def reset(self, q0: np.ndarray) -> None:
        """At rest at `q0` (rad, [8])."""

    def begin_step(self) -> None:
        """Position-dependent quantities (mass matrix, bias forces) at the current state."""

    def step(self, tau_ext: np.ndarray) -> None:
        """Advance one timestep with the bilateral torque in its actuators plus `tau_ext` (N*m, [8])."""


class Operator(Protocol):
    """The person at the leader. An operator may also have `take_steady(step0, dt, limit) -> (k,
    hand)`, as ssm_imitation.teleop.operator.Operator has: then the runs of calls that are its
    joint impedance alone run in compiled code (`LeaderReference.run_steady`)."""

    def torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Torque (N*m, [8]) the person applies to the leader's axes at time t (s), given its state
        (q rad, qd rad/s: views into the leader's data, copy them to keep them)."""


class LeaderReference:
    """Teleoperation: every 2 ms the operator's torque plus the bilateral torque drive the leader,
    which is stepped in lockstep with the follower.

    Args: `follower_external`, optional (array, index): every 2 ms `array[index] =
    operator.follower_push` (N*m, [8]), an external torque on the follower's axes (the follower
    data's `qfrc_applied` at its axes' dofs), for pushes on the follower arm.
    """

    def __init__(self, leader: Leader, operator: Operator, follower_external: tuple[np.ndarray, np.ndarray] | None = None):
        if not callable(getattr(operator, "torque", None)):
            raise TypeError(f"operator must have torque(t, q, qd) -> [8] N*m, got {type(operator).__name__}")
        if follower_external is not None and not hasattr(operator, "follower_push"):
            raise TypeError(f"follower_external needs an operator with follower_push ([8] N*m), got {type(operator).__name__}")
        self.leader = leader
        self.operator = operator
        self.operator_torque = np.zeros(N_AXES)  # N*m, the last torque applied by the operator (its array)
        self._follower_external = follower_external
        self._take_steady = getattr(operator, "take_steady", None)  # for `run_steady`, found once

    def reset(self, q0: np.ndarray) -> None:
        """Leader at rest at the follower's pose `q0` (rad, [8])."""
        self.leader.reset(q0)
        self.operator_torque = np.zeros(N_AXES)

    def step(self, t: float, law: BilateralLaw) -> None:
        """One 2 ms step at time t (s), the follower's data at step1: the leader's mass matrix and
        bias forces at its current state, `law.step_teleop()` (both arms' bilateral torques), then
        `advance(t)`."""
        self.leader.begin_step()
        law.step_teleop()
        self.advance(t)

    def run_steady(self, step0: int, dt: float, law: BilateralLaw, follower: np.ndarray, limit: int) -> int:
        """Up to `limit` whole 2 ms steps of both arms (the follower's step1 to its step2) in
        compiled code (`control.lockstep`), bit-identical to `step` between the follower's steps,
        while the operator claims them (`take_steady`); returns how many ran (0: none could).
        step0: the controller's substep count (the first runs at t = step0 dt, s); follower: the
        addresses of its model and data (int64 [2], `simulation.addresses`)."""
        steps = step_functions()
        leader = self.leader
        if self._take_steady is None or steps is None or leader.begun:
            return 0
        k, hand = self._take_steady(step0, dt, limit)
        if k == 0:
            return 0
        arms = np.array((follower[0], follower[1], *addresses(leader.model, leader.data)), dtype=np.int64)
        law.note_saturated(teleop_substeps(steps, arms, k, step0, dt, law.teleop_args, law.noise_block(k),
                                           leader.q, leader.qd, leader.tau_ext, hand))
        self.operator_torque = hand[-1][0]  # the operator's torque array, where the kernel wrote it
        return k

    def advance(self, t: float) -> None:
        """After the law wrote the leader's bilateral torque: apply the operator's torque and step."""
        leader = self.leader
        tau = self.operator.torque(t, leader.q, leader.qd)
        leader.step(tau)
        self.operator_torque = tau
        if self._follower_external is not None:
            array, index = self._follower_external
            array[index] = self.operator.follower_push


class PolicyReference:
    """Autonomous execution: the policy's action (leader angles rad [8], leader torques N*m [8]) once
    per control period, held ("hold") or linearly interpolated ("interpolate") in between.

    Interpolation runs from the reference value at the time of `set` to the new action over one
    control period (`period` s, or the time between the last two `set` calls when None)."""

    MODES = ("hold", "interpolate")

    def __init__(self, mode: str = "hold", period: float | None = None):
        if mode not in self.MODES:
            raise ValueError(f"PolicyReference mode must be one of {self.MODES}, got {mode!r}")
        if period is not None and not period > 0:
            raise ValueError(f"period must be positive (s), got {period!r}")
        self.mode = mode
        self.period = period
        self._start = np.zeros(2 * N_AXES)
        self._target = np.zeros(2 * N_AXES)
        self._now = np.zeros(2 * N_AXES)
        self.angles, self.torques = self._now[:N_AXES], self._now[N_AXES:]  # views of the latest `sample`
        self._t_last: float | None = None
        self._span = 0.0

    def reset(self, q0: np.ndarray) -> None:
        """Hold the follower's pose `q0` (rad, [8]) with zero torque until the first action."""
        self._target[:N_AXES] = q0
        self._target[N_AXES:] = 0.0
        self._start[:] = self._target
        self._now[:] = self._target
        self._t_last = None
        self._span = 0.0

    def set(self, action: np.ndarray, t: float) -> None:
        """New action at time t (s): leader angles (rad) [8] then leader torques (N*m) [8]."""
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2 * N_AXES,) or not np.all(np.isfinite(a)):
            raise ValueError(f"policy action must be {2 * N_AXES} finite values (angles rad, torques N*m), got shape {a.shape}")
        if self.mode == "interpolate":
            self._start[:] = self._value(t)
            period = self.period if self.period is not None else (t - self._t_last if self._t_last is not None else 0.0)
            self._span = max(period, 0.0)
        self._target[:] = a
        self._t_last = t

    def _value(self, t: float) -> np.ndarray:
        if self.mode == "hold" or self._span <= 0.0:
            self._now[:] = self._target
        else:
            s = min(max((t - self._t_last) / self._span, 0.0), 1.0)
            np.subtract(self._target, self._start, out=self._now)
            self._now *= s
            self._now += self._start
        return self._now

    def run_steady(self, step0: int, dt: float, law: BilateralLaw, follower: np.ndarray, limit: int) -> int:
        """`limit` whole 2 ms steps of the follower (step1 to step2) in compiled code
        (`control.lockstep`), bit-identical to `sample` and `law.step_policy` between its steps;
        returns `limit` (0 where MuJoCo's C functions are not found). Arguments as
        `LeaderReference.run_steady`."""
        steps = step_functions()
        if steps is None:
            return 0
        interpolate = self.mode == "interpolate" and self._span > 0.0
        t_last = self._t_last if self._t_last is not None else 0.0
        law.note_saturated(policy_substeps(steps, follower, limit, step0, dt, law.policy_args, law.noise_block(limit), law.index,
                                           interpolate, self._start, self._target, self._now, t_last, self._span))
        return limit

    def sample(self, t: float) -> np.ndarray:
        """Leader response at time t (s): a [16] view (angles rad, torques N*m), valid until the next
        call; `angles` and `torques` are views of its halves."""
        return self._value(t)
