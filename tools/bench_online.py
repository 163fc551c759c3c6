"""Benchmark the closed loop: wall time of one trial, share in the model vs the simulation.

    python tools/bench_online.py [--task cup_placing] [--models mamba lstm transformer]
                                 [--checkpoint RUN_OR_FILE] [--seconds 4]

For each encoder (untrained weights unless --checkpoint: the time does not depend on them) it
runs one trial of `--seconds` simulated seconds at 100 ms and at 25 ms, and, as the reference in
the same process, the same trial driven by a zero-cost constant policy (simulation only). It
prints the trial wall time, the share of it spent in the policy, the ratio to the reference
trial, and the policy's step time as a fraction of the control period (100 ms and 25 ms).
"""

from __future__ import annotations

import argparse
import time

import torch
from hydra.utils import instantiate
from tensordict.nn import TensorDictModuleBase

from ssm_imitation.config import compose
from ssm_imitation.evaluate.online import execution_period, make_actor, make_eval_env, run_trials, trial_seeds
from ssm_imitation.keys import ACTION, FOLLOWER, OBSERVATION, POS


class HoldPose(TensorDictModuleBase):
    """Zero-cost policy: command the follower's current angles, zero torque."""

    in_keys = [(FOLLOWER, POS)]
    out_keys = [ACTION]

    def forward(self, td):
        q = td.get((FOLLOWER, POS))
        td.set(ACTION, torch.cat([q, torch.zeros_like(q)], -1))
        return td


def step_time(policy, n: int = 300) -> float:
    """Mean wall time (s) of one step-mode call at batch 1, state carried as in the closed loop."""
    from tensordict import TensorDict

    from ssm_imitation.keys import IS_INIT, NEXT

    td = TensorDict({OBSERVATION: torch.randn(1, 16), IS_INIT: torch.ones(1, 1, dtype=torch.bool)}, [1])
    with torch.no_grad():
        for i in range(n + 20):
            if i == 20:
                t0 = time.perf_counter()
            td = policy(td)
            nxt = td.get(NEXT, None)
            td = TensorDict({OBSERVATION: torch.randn(1, 16), IS_INIT: torch.zeros(1, 1, dtype=torch.bool),
                             **({} if nxt is None else nxt.to_dict())}, [1])
    return (time.perf_counter() - t0) / n


def one_trial(cfg, policy) -> tuple[float, float, int]:
    """(wall s, policy s, steps) of one trial of cfg.task.max_duration simulated seconds."""
    period = execution_period(cfg)
    actor = make_actor(policy, cfg.evaluate.lpf_tau, period)
    seed = trial_seeds(cfg, 1)[0]
    env = make_eval_env(cfg, actor, period, seed=seed)
    try:
        t0 = time.perf_counter()
        (trial,) = run_trials(env, actor, [seed], max_steps=round(cfg.task.max_duration / period))
        wall = time.perf_counter() - t0
    finally:
        env.close()
    return wall, actor.seconds, len(trial.reference)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="cup_placing")
    ap.add_argument("--models", nargs="+", default=["mamba", "lstm", "transformer"])
    ap.add_argument("--checkpoint", default=None, help="a trained run folder or checkpoint (one model)")
    ap.add_argument("--seconds", type=float, default=4.0, help="simulated seconds per trial")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"task {args.task}, {args.seconds:g} s simulated per trial, torch threads 1")
    print(f"{'policy':<22}{'period':>8}{'steps':>7}{'trial s':>9}{'x sim-only':>11}{'policy share':>14}"
          f"{'step ms':>9}{'step/period':>13}")
    for name in ([None] if args.checkpoint else args.models):
        for period in (0.1, 0.025):
            over = [f"task={args.task}", f"task.max_duration={args.seconds}", f"evaluate.control_period={period}"]
            cfg = compose(over + ([f"+model={name}"] if name else []))
            if args.checkpoint:
                from ssm_imitation import load_policy

                policy = load_policy(args.checkpoint)
            else:
                policy = instantiate(cfg.model).eval()
            ref_wall, _, _ = one_trial(cfg, HoldPose())
            wall, pol_s, steps = one_trial(cfg, policy)
            st = step_time(make_actor(policy, cfg.evaluate.lpf_tau, period).module)
            label = type(policy).__name__
            print(f"{label:<22}{period * 1e3:>6.0f}ms{steps:>7}{wall:>9.2f}{wall / ref_wall:>11.2f}"
                  f"{pol_s / wall:>14.1%}{st * 1e3:>9.3f}{st / period:>13.4f}")


if __name__ == "__main__":
    main()
