"""Cost of one task-env control period (TaskEnv.step: BILATERAL controller, contact bookkeeping,
observables once per period) against references in the same process, per task.

    python tools/bench_task_env.py [--periods 40] [--repeats 3] [--tasks cup_placing case_loading] [--before a3ac728|none]

With --before (default: main before issue 16) the same bench of that commit runs first, in its own
process, so one run prints the before and after tables.

Rows (best of `repeats`, rows interleaved, per 100 ms control period = 50 substeps):
  raw mj_step x50         the task's compiled model alone, arm unpowered (reference)
  robosuite step loop     robosuite's MujocoEnv.step on the same env: observables updated at
                          every substep (what TaskEnv.step replaces)
  TaskEnv.step policy     PolicyReference("hold"): the closed-loop evaluation path (substeps
                          after the first in compiled code, `control.lockstep`)
  TaskEnv.step teleop     LeaderReference (bare leader arm, operator holding still by a zero
                          joint impedance): collection, substeps in compiled code between the
                          trial bookkeeping (every 10 ms in the object tasks)
  ..., Python substeps    the same with `compiled_substeps=False`: every substep through Python
Real-time factor = 0.1 s / time per period (collection needs >= 10x). Writes
benchmarks/task_env.json (`_records.py`): per task every row's ratio to the raw steps (target
<= 2x for `TaskEnv.step` under teleoperation, the collection path) and the real-time factor of
`TaskEnv.step` under teleoperation (target >= 10x).
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from _before import BEFORE, run_script
from _records import row, write_record

from ssm_imitation.config import compose
from ssm_imitation.control import LeaderReference, PolicyReference
from ssm_imitation.envs import make_env
from ssm_imitation.envs.task_env import TaskEnv
from ssm_imitation.robot import LeaderArm


class StillOperator:
    """An operator who holds the leader still (zero torque, N*m): in compiled runs, a joint
    impedance with zero gains (`take_steady`, as `ssm_imitation.teleop.operator.Operator` has)."""

    def __init__(self):
        self.tau = np.zeros(8)
        zero = np.zeros((1, 8))
        self._hand = (0.0, 0.0, 0.002, 1, np.inf, (self.tau, np.zeros(8), zero, zero, zero, *np.zeros((5, 8))))

    def torque(self, t, q, qd):
        return self.tau

    def take_steady(self, step0, dt, limit):
        return limit, self._hand


def timed(fn, periods: int) -> float:
    t0 = time.perf_counter()
    for _ in range(periods):
        fn()
    return (time.perf_counter() - t0) / periods


def bench(task: str, periods: int, repeats: int) -> list[tuple[str, float]]:
    """Best time per control period (s) of each row; the rows alternate within every repeat, so
    a burst of load from elsewhere hits them alike."""
    cfg = compose([f"task={task}", "task.max_duration=1000"])
    env = make_env(cfg.task, cfg.bilateral, seed=0)
    env.reset()
    model, data = env.sim.model._model, env.sim.data._data
    ctrl = env.robots[0].composite_controller
    hold = np.concatenate([ctrl.signals()[("follower", "pos")], np.zeros(8)])
    substeps = env.substeps(0)
    raw = mujoco.MjData(model)
    mujoco.mj_copyData(raw, model, data)

    def raw_period():
        for _ in range(substeps):
            mujoco.mj_step(model, raw)

    policy = PolicyReference("hold")
    teleop = LeaderReference(LeaderArm(like=model), StillOperator())
    names = ("raw mj_step x50", "robosuite step loop", "TaskEnv.step policy", "..., Python substeps",
             "TaskEnv.step teleop", "..., Python substeps ")
    best = dict.fromkeys(names, float("inf"))
    for r in range(repeats + 1):  # the first round compiles and warms up, untimed
        ctrl.set_reference(policy)
        rows = [
            (names[0], raw_period),
            (names[1], lambda: super(TaskEnv, env).step(hold)),
        ]
        times = {name: timed(fn, periods) for name, fn in rows}
        for ref, fast, slow in ((policy, names[2], names[3]), (teleop, names[4], names[5])):
            ctrl.set_reference(ref)
            for name, compiled in ((fast, True), (slow, False)):
                env.compiled_substeps = compiled
                times[name] = timed(lambda: env.step(hold), periods)
        env.compiled_substeps = True
        if r:
            best = {k: min(best[k], times[k]) for k in names}
    return list(best.items())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--periods", type=int, default=40, help="control periods per timing")
    ap.add_argument("--repeats", type=int, default=3, help="timings per row (best is kept)")
    ap.add_argument("--tasks", nargs="+", default=["up_down_repetitive", "cup_placing", "case_loading"])
    ap.add_argument("--before", default=BEFORE,
                    help="git ref whose version of this bench runs first, in its own process (none = skip)")
    args = ap.parse_args()
    if args.before != "none":
        run_script(args.before, "bench_task_env.py", ["--periods", str(args.periods), "--repeats", str(args.repeats), "--tasks", *args.tasks])
    period = 0.1
    records = []
    for task in args.tasks:
        rows = bench(task, args.periods, args.repeats)
        t_raw = rows[0][1]
        print(f"\n{task}: one control period = 100 ms = 50 substeps")
        print(f"{'':24s}{'ms/period':>11s}{'us/substep':>12s}{'vs raw':>8s}{'x real time':>13s}")
        previous = None
        for name, t in rows:
            print(f"{name:24s}{t * 1e3:11.3f}{t / 50 * 1e6:12.1f}{t / t_raw:7.2f}x{period / t:12.1f}x")
            label = f"{previous}, Python substeps" if name.startswith("...") else name
            previous = name if not name.startswith("...") else previous
            if name != rows[0][0]:
                records.append(row(f"{task}: {label}", t / t_raw, "x", "raw mj_step x50 of the task's model",
                                   "<= 2" if name == "TaskEnv.step teleop" else None, f"{t / 50 * 1e6:.1f} us per substep"))
            if name == "TaskEnv.step teleop":
                records.append(row(f"{task}: {label}, real-time factor", period / t, "x real time",
                                   "the simulated 100 ms", ">= 10"))
    write_record("task_env", records)


if __name__ == "__main__":
    main()
