"""Cost of the BILATERAL controller: one control period (100 ms = 50 substeps of 2 ms) against 50 raw
`mujoco.mj_step` calls on the same compiled model, in the same process.

    python tools/bench_controller.py [--periods 200] [--repeats 7] [--before a3ac728|none]

With --before (default: main before issue 16) the same bench of that commit runs first, in its own
process, so one run prints the before and after tables.

Rows (per control period; median over `repeats` interleaved rounds, ratio per round):
  raw mj_step x50            the follower's compiled model alone (reference)
  raw mj_step x50, both arms the follower's and the leader's models: the physics a teleop period holds
  teleop control period      50 x (step1, robot.control [law + operator + leader step], step2): the
                             path robosuite's env.step runs per substep, without its observables
  policy control period      same with a PolicyReference (no leader arm)
  teleop, inlined            the teleop period written as one flat Python loop (both arms' step1 /
                             step2, the law's kernel, the operator, the leader's torque copy): the
                             floor of any controller that returns to Python at every substep
  teleop, inlined, no operator  the same without the operator's call
  teleop env.step            robosuite's whole env.step (Lift): adds robosuite's per-substep
                             observable updates and the reward
  teleop, compiled substeps  the period as `TaskEnv.step` runs it without its bookkeeping: the
                             first substep as above, the other 49 in one compiled run
                             (`control.lockstep`; the sine operator as a joint impedance whose
                             reference rows it fills for each run, `take_steady`)
robosuite's own env.step calls the controller once per substep, so only the project's
`TaskEnv.step` (collection, evaluation) takes the compiled path. Writes
benchmarks/controller.json (`_records.py`): every row's ratio to the raw follower steps, the
target (<= 2x) on the compiled substeps, the path collection and evaluation run.
"""

from __future__ import annotations

import argparse
import math
import time

import mujoco
import numpy as np
from _before import BEFORE, run_script
from _records import row, write_record

import ssm_imitation.robot  # noqa: F401  registers CraneX7 and BILATERAL
from ssm_imitation.control import LeaderReference, PolicyReference
from ssm_imitation.robot import LeaderArm

PERIOD = 0.1  # s
SUBSTEPS = 50
TARGET = "<= 2"  # a teleoperation period against the follower's raw mj_step calls, on the compiled path


class SineOperator:
    """Joint impedance (5 N*m/rad, 0.5 N*m*s/rad) toward a 0.25 Hz, 0.3 rad sine on axes 1, 2, 4:
    the bench's operator, allocation-free (a few microseconds per call)."""

    def __init__(self, q0):
        self.q0 = np.array(q0, dtype=float)
        self.amp = np.zeros_like(self.q0)
        self.amp[[0, 1, 3]] = 0.3
        self.target = self.q0.copy()
        self.tau = np.zeros_like(self.q0)
        self._d = np.zeros_like(self.q0)
        # `take_steady`'s impedance: reference rows, zero rates and feedforward, no integral, gains
        self._rows, self._still = np.zeros((SUBSTEPS, 8)), np.zeros((SUBSTEPS, 8))
        self._integral = np.zeros(8)
        self._gains = np.zeros((5, 8))  # K, D, ki_dt, i_max, tau_max
        self._gains[0], self._gains[1], self._gains[4] = 5.0, 0.5, np.inf

    def torque(self, t, q, qd):
        np.multiply(self.amp, math.sin(2 * math.pi * 0.25 * t), out=self.target)
        self.target += self.q0
        np.subtract(self.target, q, out=self.tau)
        self.tau *= 5.0
        np.multiply(qd, 0.5, out=self._d)
        self.tau -= self._d
        return self.tau

    def take_steady(self, step0, dt, limit):
        """The next `limit` calls as a joint impedance (`control.lockstep.impedance`: K 5, D 0.5,
        no integral, no clip) toward the sine sampled at their times, one row per call."""
        t = (step0 + np.arange(limit)) * dt
        np.multiply(np.sin(2 * math.pi * 0.25 * t)[:, None], self.amp, out=self._rows[:limit])
        self._rows[:limit] += self.q0
        k, d, ki_dt, i_max, tau_max = self._gains
        return limit, (0.0, step0 * dt, dt, limit, np.inf,
                       (self.tau, self._integral, self._rows, self._still, self._still, k, d, ki_dt, i_max, tau_max))


def timed(fn, periods):
    t0 = time.perf_counter()
    for _ in range(periods):
        fn()
    return (time.perf_counter() - t0) / periods


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--periods", type=int, default=200, help="control periods per timing")
    ap.add_argument("--repeats", type=int, default=7, help="interleaved timing rounds (median is printed)")
    ap.add_argument("--before", default=BEFORE,
                    help="git ref whose version of this bench runs first, in its own process (none = skip)")
    args = ap.parse_args()
    if args.before != "none":
        run_script(args.before, "bench_controller.py", ["--periods", str(args.periods), "--repeats", str(args.repeats)])

    import robosuite

    env = robosuite.make(
        "Lift", robots="CraneX7", has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False,
        control_freq=1.0 / PERIOD, horizon=10**9, ignore_done=True,
    )
    env.reset()
    sim, robot = env.sim, env.robots[0]
    model, data = sim.model._model, sim.data._data
    assert round(env.control_timestep / env.model_timestep) == SUBSTEPS
    ctrl = robot.composite_controller
    q0 = data.qpos[ctrl.part.qpos_index].copy()
    action = np.concatenate([q0, np.zeros(8)])

    raw = mujoco.MjData(model)

    def raw_period():
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, raw)

    bare = LeaderArm(like=model)  # a second arm of the leader's model for the both-arms reference
    bare.reset(q0)

    def raw_both_period():
        for _ in range(SUBSTEPS):
            mujoco.mj_step(model, raw)
            mujoco.mj_step(bare.model, bare.data)

    def control_period():
        for i in range(SUBSTEPS):
            sim.step1()
            robot.control(action, policy_step=i == 0)
            sim.step2()

    def env_period():
        env.step(action)

    teleop = LeaderReference(LeaderArm(like=model), SineOperator(q0))
    policy = PolicyReference("interpolate")

    def inlined_period(operator=True):
        law, arm, op = ctrl.part.law, teleop.leader, teleop.operator
        lm, ld, push = arm.model, arm.data, arm.data.qfrc_applied[:8]
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        for i in range(SUBSTEPS):
            step1(model, data)
            step1(lm, ld)
            law.step_teleop()
            if operator:
                push[:] = op.torque(i * 0.002, arm.q, arm.qd)
            step2(lm, ld)
            step2(model, data)

    def compiled_period():
        sim.step1()
        robot.control(action, policy_step=True)
        sim.step2()
        assert ctrl.part.run_steady(SUBSTEPS - 1) == SUBSTEPS - 1

    rows = {"raw mj_step x50": [], "raw mj_step x50, both arms": [], "teleop control period": [], "policy control period": [],
            "teleop env.step (robosuite)": [], "teleop, inlined": [], "teleop, inlined, no operator": [],
            "teleop, compiled substeps": []}
    for ref in (teleop, policy):  # compile / warm up
        ctrl.set_reference(ref)
        control_period()
    # Interleaved rounds: the machine is shared, so each ratio compares timings taken moments apart.
    for _ in range(args.repeats):
        # raw steps start from the controlled arm's current state and hold its last torques
        mujoco.mj_copyData(raw, model, data)
        rows["raw mj_step x50"].append(timed(raw_period, args.periods))
        mujoco.mj_copyData(raw, model, data)
        rows["raw mj_step x50, both arms"].append(timed(raw_both_period, args.periods))
        ctrl.set_reference(teleop)
        rows["teleop control period"].append(timed(control_period, args.periods))
        rows["teleop env.step (robosuite)"].append(timed(env_period, max(args.periods // 4, 1)))
        rows["teleop, inlined"].append(timed(inlined_period, args.periods))
        rows["teleop, inlined, no operator"].append(timed(lambda: inlined_period(False), args.periods))
        rows["teleop, compiled substeps"].append(timed(compiled_period, args.periods))
        ctrl.set_reference(policy)
        rows["policy control period"].append(timed(control_period, args.periods))
    raw_t = np.array(rows["raw mj_step x50"])

    print(f"one control period = {SUBSTEPS} substeps of {model.opt.timestep * 1e3:.1f} ms (Lift, CraneX7, BILATERAL)")
    print(f"{'':30s}{'ms/period':>11s}{'us/substep':>12s}{'ratio':>8s}   (median of {args.repeats} interleaved rounds)")
    for name, ts in rows.items():
        ts = np.array(ts)
        t = float(np.median(ts))
        print(f"{name:30s}{t * 1e3:11.3f}{t / SUBSTEPS * 1e6:12.1f}{float(np.median(ts / raw_t)):8.2f}x")
    teleop = np.array(rows["teleop control period"])
    ratio = float(np.median(teleop / raw_t))
    both = float(np.median(teleop / np.array(rows["raw mj_step x50, both arms"])))
    compiled = float(np.median(np.array(rows["teleop, compiled substeps"]) / raw_t))
    print(f"teleop control period / raw follower mj_step: {ratio:.2f}x, compiled substeps {compiled:.2f}x (target <= 2x); "
          f"/ raw mj_step of both arms: {both:.2f}x")
    records = [row(f"{name} (one 100 ms period, 50 substeps)", float(np.median(np.array(ts) / raw_t)), "x",
                   "raw mj_step x50 of the follower's model, same process",
                   TARGET if name == "teleop, compiled substeps" else None,
                   f"{float(np.median(ts)) / SUBSTEPS * 1e6:.1f} us per substep")
               for name, ts in rows.items() if name != "raw mj_step x50"]
    records.append(row("teleop control period / both arms' raw mj_step", both, "x",
                       "raw mj_step x50 of the follower's and the leader's models"))
    write_record("controller", records)


if __name__ == "__main__":
    main()
