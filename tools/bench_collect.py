"""Collection speed: real-time factor (simulated s per wall s) of teleoperated demos on one core.

    python tools/bench_collect.py [--tasks cup_placing case_loading] [--trials 2] [--before a3ac728|none]

With --before (default: main before issue 16) the same bench of that commit runs first, in its own
process, so one run prints the before and after tables.

For each task, in the same process, on one CPU core (sched_setaffinity, one thread):
  teleop     a full collection trial: operator + leader + four-channel bilateral + follower and
             scene at 2 ms, recording every control period (what `collect` runs per attempt,
             including the operator's IK), substeps between the operator's events in compiled
             code (`control.lockstep`)
  python     the same trials with every substep through Python (`compiled_substeps=False`),
             alternating with the compiled ones
  follower   the same env stepped for the same simulated time with a held PolicyReference
             (follower + scene + controller, no leader, no operator): the reference run
  mj_step    bare mj_step of the env's model and the leader's model, both arms held by applying
             their bias torques (no controller, no Python per step; the arm at rest, no contact)
  physics    the trials' own time inside mj_step1 / mj_step2 (both arms, contacts as they came),
             clocked on the Python path (the compiled one runs the same physics, bit-identical):
             the floor of this collection, what no controller speed-up can beat
and prints their real-time factors side by side with the ratios. Target: teleop >= 20x.
"physics share" (physics time / wall time of the clocked run) and "rest us/substep" (everything
else: operator, law, leader and env layers, IK, bookkeeping, recording; per 2 ms substep) come
from the same timed runs of the Python path, so load from other processes that changes between
runs does not enter them; "rest compiled" subtracts that physics time from the compiled trials'.
Writes benchmarks/collect.json (`_records.py`): per task the real-time factors (target: teleop
>= 20x), the physics share and the rest per substep.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import time  # noqa: E402

from _before import BEFORE, run_script  # noqa: E402
from _records import row, write_record  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402


def _one_core() -> int:
    core = sorted(os.sched_getaffinity(0))[-1]
    os.sched_setaffinity(0, {core})
    import torch

    torch.set_num_threads(1)
    return core


class PhysicsClock:
    """Wraps `mujoco.mj_step1` / `mj_step2` (robosuite's sim and the leader call them through the
    module) and sums the wall time spent inside them (s)."""

    def __init__(self):
        self.seconds = 0.0
        self._orig = (mujoco.mj_step1, mujoco.mj_step2)

    def _timed(self, fn):
        def call(model, data):
            t0 = time.perf_counter()
            fn(model, data)
            self.seconds += time.perf_counter() - t0
        return call

    def __enter__(self):
        mujoco.mj_step1, mujoco.mj_step2 = (self._timed(f) for f in self._orig)
        return self

    def __exit__(self, *exc):
        mujoco.mj_step1, mujoco.mj_step2 = self._orig


def bench(task: str, trials: int) -> dict:
    from ssm_imitation.config import compose
    from ssm_imitation.control.reference import PolicyReference
    from ssm_imitation.robot.leader import AXIS_JOINTS, FINGER_B
    from ssm_imitation.seeding import derive_seed
    from ssm_imitation.teleop.session import Teleoperation

    cfg = compose([f"task={task}", "data.root=/tmp/ssm_imitation_bench"])
    session = Teleoperation(cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    env = session.env
    session.run(derive_seed(0, "bench", 0))  # warm-up (numba caches, first allocations)
    sim, wall = 0.0, {True: 0.0, False: 0.0}
    for k in range(trials):
        for compiled in (True, False):
            env.compiled_substeps = compiled
            t0 = time.perf_counter()
            at = session.run(derive_seed(0, "bench", k + 1))
            wall[compiled] += time.perf_counter() - t0
        sim += (at.td.batch_size[0] - 1) * session.period
    with PhysicsClock() as clock:  # the same trials again, their physics timed (the wrappers cost ~1 %)
        t0 = time.perf_counter()
        for k in range(trials):
            session.run(derive_seed(0, "bench", k + 1))
        clocked_wall = time.perf_counter() - t0
    env.compiled_substeps = True
    env.reset(seed=0)
    env.robots[0].composite_controller.set_reference(PolicyReference("hold"))
    steps = int(round(sim / trials / session.period))
    action = np.zeros(16)
    t0 = time.perf_counter()
    for _ in range(min(steps, session.max_steps)):
        env.step(action)
    follower_wall = time.perf_counter() - t0
    follower_sim = min(steps, session.max_steps) * session.period
    model, data = env.sim.model._model, env.sim.data._data
    leader = session.leader
    env.reset(seed=0)
    arm = [model.joint(j).dofadr[0] for j in (*AXIS_JOINTS, FINGER_B)]  # held by gravity compensation
    n = 2500
    t0 = time.perf_counter()
    for _ in range(n):
        data.qfrc_applied[arm] = data.qfrc_bias[arm]
        mujoco.mj_step(model, data)
        leader.data.qfrc_applied[:] = leader.data.qfrc_bias
        mujoco.mj_step(leader.model, leader.data)
    step_rtf = n * model.opt.timestep / (time.perf_counter() - t0)
    substeps = sim / model.opt.timestep
    return {"task": task, "sim_s": sim, "teleop": sim / wall[True], "python": sim / wall[False],
            "follower": follower_sim / follower_wall, "mj_step": step_rtf,
            "physics": sim / clock.seconds, "physics_share": clock.seconds / clocked_wall,
            "rest_us": (clocked_wall - clock.seconds) / substeps * 1e6,
            "rest_compiled_us": (wall[True] - clock.seconds) / substeps * 1e6}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["up_down_repetitive", "up_down_twice", "cup_placing", "case_loading"])
    p.add_argument("--trials", type=int, default=2, help="measured trials per task (after one warm-up)")
    p.add_argument("--before", default=BEFORE,
                    help="git ref whose version of this bench runs first, in its own process (none = skip)")
    args = p.parse_args()
    if args.before != "none":
        run_script(args.before, "bench_collect.py", ["--tasks", *args.tasks, "--trials", str(args.trials)])
    core = _one_core()
    rows = [bench(t, args.trials) for t in args.tasks]
    print(f"real-time factor (simulated s / wall s), one core (cpu {core}), two arms at 2 ms")
    print(f"{'task':20s} {'sim s':>7s} {'teleop':>8s} {'python':>8s} {'follower':>9s} {'mj_step':>8s} {'physics':>8s} "
          f"{'teleop/python':>14s} {'teleop/mj_step':>15s} {'physics share':>14s} {'rest us/substep':>16s} {'rest compiled':>14s}")
    for r in rows:
        print(f"{r['task']:20s} {r['sim_s']:7.1f} {r['teleop']:7.1f}x {r['python']:7.1f}x {r['follower']:8.1f}x {r['mj_step']:7.1f}x "
              f"{r['physics']:7.1f}x {r['teleop'] / r['python']:14.2f} {r['teleop'] / r['mj_step']:15.2f} "
              f"{r['physics_share']:14.2f} {r['rest_us']:16.1f} {r['rest_compiled_us']:14.1f}")
    worst = min(rows, key=lambda r: r["teleop"])
    verdict = "ok" if worst["teleop"] >= 20 else (
        "BELOW TARGET" + (f"; its physics alone runs at {worst['physics']:.1f}x" if worst["physics"] < 20 else ""))
    print(f"slowest teleop: {worst['task']} {worst['teleop']:.1f}x real time (target >= 20x): {verdict}")
    records = []
    for r in rows:
        sim = f"{r['sim_s']:.1f} s simulated"
        records += [
            row(f"{r['task']}: collection trial (teleop, compiled substeps)", r["teleop"], "x real time",
                "simulated time", ">= 20", f"{sim}, one core"),
            row(f"{r['task']}: the same trials, Python substeps", r["python"], "x real time", "simulated time", None, sim),
            row(f"{r['task']}: follower alone under a held policy", r["follower"], "x real time", "simulated time"),
            row(f"{r['task']}: bare mj_step of both arms", r["mj_step"], "x real time", "simulated time"),
            row(f"{r['task']}: the trials' physics (mj_step1 / mj_step2)", r["physics"], "x real time",
                "simulated time", None, "the floor of this collection"),
            row(f"{r['task']}: physics share of the trial's wall time", r["physics_share"], "",
                "wall time of the Python-path trials"),
            row(f"{r['task']}: everything but physics, per substep (Python path)", r["rest_us"], "us",
                "-", None, "operator, law, leader and env layers, IK, bookkeeping, recording"),
            row(f"{r['task']}: everything but physics, per substep (compiled)", r["rest_compiled_us"], "us", "-"),
        ]
    write_record("collect", records)


if __name__ == "__main__":
    main()
