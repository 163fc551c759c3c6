"""Benchmark the closed loop: wall time of one trial, share in the model vs the simulation.

    python tools/bench_online.py [--task cup_placing] [--models mamba lstm transformer]
                                 [--checkpoint RUN_OR_FILE] [--seconds 4]

For each encoder (untrained weights unless --checkpoint: the time does not depend on them) it
times trials of `--seconds` simulated seconds at 100 ms and at 25 ms, alternating with the same
trial driven by a zero-cost policy that replays the model's own commands (the same simulation
without the model: the reference, same process). It prints medians: the trial wall time, its ratio to the reference trial, the
share of the trial spent in the policy, and the policy's step time (batch 1, state carried) as a
fraction of the control period. The machine's load shows in the numbers: compare rows of one run.
Writes benchmarks/online.json (`_records.py`) with the same figures (no targets).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch
from hydra.utils import instantiate
from tensordict.nn import TensorDictModuleBase

from _records import row, write_record

from ssm_imitation.config import compose
from ssm_imitation.envs.factory import make_eval_env
from ssm_imitation.evaluate.online import run_trials, trial_seeds
from ssm_imitation.keys import ACTION, IS_INIT, OBSERVATION
from ssm_imitation.policy import execution_period, make_policy, policy_primers


class ReplayActions(TensorDictModuleBase):
    """Zero-cost policy: replays recorded actions [T, 16], from the start at every new trial."""

    in_keys = [IS_INIT]
    out_keys = [ACTION]
    act_dim = 16

    def __init__(self, actions: torch.Tensor):
        super().__init__()
        self.actions, self.k = actions, 0

    def forward(self, td):
        self.k = 0 if bool(td.get(IS_INIT).all()) else self.k + 1
        td.set(ACTION, self.actions[min(self.k, len(self.actions) - 1)].clone())
        return td


def step_time(policy, n: int = 200, blocks: int = 5) -> float:
    """Median over `blocks` of the mean wall time (s) of one step-mode call at batch 1, state carried."""
    from tensordict import TensorDict

    from ssm_imitation.keys import NEXT

    def fresh(nxt):
        return TensorDict({OBSERVATION: torch.randn(1, 16), IS_INIT: torch.zeros(1, 1, dtype=torch.bool),
                           **({} if nxt is None else nxt.to_dict())}, [1])

    td = fresh(None)
    td[IS_INIT] = torch.ones(1, 1, dtype=torch.bool)
    means = []
    with torch.no_grad():
        for _ in range(20):  # warm-up
            td = fresh(policy(td).get(NEXT, None))
        for _ in range(blocks):
            t0 = time.perf_counter()
            for _ in range(n):
                td = fresh(policy(td).get(NEXT, None))
            means.append((time.perf_counter() - t0) / n)
    return statistics.median(means)


class Bench:
    """One env per policy; trials timed after a warm-up trial, alternating between policies."""

    def __init__(self, cfg, policy):
        self.period = execution_period(cfg.task.control_period, cfg.evaluate.control_period)
        self.seed = trial_seeds(cfg.seed, cfg.task.name, 1)[0]
        self.actor = make_policy(policy, cfg.evaluate.lpf_tau, self.period)
        self.env, self.subs = make_eval_env(cfg.task, cfg.bilateral, self.period, cfg.collect.obs_signals,
                                            primers=policy_primers(self.actor), seed=self.seed)
        self.actions = self.trial()[3]  # warm-up; its commands drive the reference trials

    def trial(self) -> tuple[float, float, int, torch.Tensor]:
        """(wall s, policy s, steps, commands [T, 16]) of one trial."""
        self.actor.seconds = 0.0
        t0 = time.perf_counter()
        (trial,) = run_trials(self.env, self.subs, self.actor, [self.seed])
        wall = time.perf_counter() - t0
        return wall, self.actor.seconds, len(trial.reference), torch.as_tensor(trial.reference, dtype=torch.float32)


def timed(model: Bench, reference: Bench, repeats: int) -> tuple[float, float, float, int]:
    """Medians over `repeats` alternating trials: (model trial s, reference trial s, policy share, steps)."""
    rows = []
    for _ in range(repeats):
        ref_wall = reference.trial()[0]
        wall, pol_s, steps, _ = model.trial()
        rows.append((wall, ref_wall, pol_s / wall))
    med = [statistics.median(c) for c in zip(*rows)]
    return med[0], med[1], med[2], steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="cup_placing")
    ap.add_argument("--models", nargs="+", default=["mamba", "lstm", "transformer"])
    ap.add_argument("--checkpoint", default=None, help="a trained run folder or checkpoint (one model)")
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per trial")
    ap.add_argument("--repeats", type=int, default=5, help="timed trials per policy (medians)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"task {args.task}, {args.seconds:g} s simulated per trial, torch threads 1")
    print(f"{'policy':<22}{'period':>8}{'steps':>7}{'trial s':>9}{'x sim-only':>11}{'policy share':>14}"
          f"{'step ms':>9}{'step/period':>13}")
    records = []
    for name in ([None] if args.checkpoint else args.models):
        for period in (0.1, 0.025):
            over = [f"task={args.task}", f"task.max_duration={args.seconds}", f"evaluate.control_period={period}"]
            cfg = compose(over + ([f"+model={name}"] if name else []))
            if args.checkpoint:
                from ssm_imitation import load_policy

                policy = load_policy(args.checkpoint)
            else:
                policy = instantiate(cfg.model).eval()
            model = Bench(cfg, policy)
            reference = Bench(cfg, ReplayActions(model.actions))
            wall, ref_wall, share, steps = timed(model, reference, args.repeats)
            model.env.close()
            reference.env.close()
            st = step_time(model.actor.encoder)
            label = type(policy).__name__
            print(f"{label:<22}{period * 1e3:>6.0f}ms{steps:>7}{wall:>9.2f}{wall / ref_wall:>11.2f}"
                  f"{share:>14.1%}{st * 1e3:>9.3f}{st / period:>13.4f}")
            at = f"{label} at {period * 1e3:.0f} ms"
            records += [
                row(f"{at}: one trial ({args.seconds:g} s simulated, {steps} steps)", wall, "s", "-"),
                row(f"{at}: the trial against the same trial without the model", wall / ref_wall, "x",
                    "the trial replaying the model's commands (same process)"),
                row(f"{at}: share of the trial's wall time in the policy", share, "", "the trial's wall time"),
                row(f"{at}: policy step (batch 1, state carried)", st * 1e3, "ms", "-"),
                row(f"{at}: policy step / control period", st / period, "", "the control period"),
            ]
    argv = [Path(a).name if a == args.checkpoint else a for a in sys.argv[1:]]  # a run folder by its name only
    write_record("online", records, argv)


if __name__ == "__main__":
    main()
