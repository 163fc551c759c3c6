"""Step-by-step trace of a trained run's closed-loop trials: which inputs leave the demonstrations'
scale, and what the policy commands then.

    python tools/trace_trials.py RUN_DIR [--trials 1] [--split validation] [--every 5]

Runs the run's first `--trials` trials of `--split` (the seeds `evaluate_online` uses, the executed
policy of the run's config) and prints, every `--every` control periods: the three normalised
inputs farthest from the fitting demonstrations' mean (in their standard deviations), the largest
|command - follower| over the 8 angles (rad), and the gripper's commanded and measured angle (rad)
and torque (N*m). A policy whose inputs pass the demonstrations' largest deviations shows where its
behaviour stops being learned from them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ssm_imitation.envs.factory import make_eval_env  # noqa: E402
from ssm_imitation.evaluate.envelope import channel_names  # noqa: E402
from ssm_imitation.evaluate.online import run_trials, trial_seeds  # noqa: E402
from ssm_imitation.keys import ACTION, N_AXES, OBSERVATION  # noqa: E402
from ssm_imitation.policy import execution_period, make_policy, policy_primers  # noqa: E402
from ssm_imitation.policy.checkpoint import load_policy  # noqa: E402
from ssm_imitation.teleop.operator import GRIPPER as GRIP  # noqa: E402  the gripper's angle channel; its torque GRIP + N_AXES


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", type=Path)
    p.add_argument("--trials", type=int, default=1)
    p.add_argument("--split", choices=["validation", "test"], default="validation")
    p.add_argument("--every", type=int, default=5, help="control periods between printed lines")
    args = p.parse_args()
    cfg = OmegaConf.load(args.run / "config.yaml")
    encoder = load_policy(args.run)
    period = execution_period(cfg.task.control_period, cfg.evaluate.control_period)
    policy = make_policy(encoder, cfg.evaluate.lpf_tau, period)
    signals = list(cfg.collect.obs_signals)
    names = channel_names(signals)
    seen: list = []
    encoder.register_forward_hook(lambda m, a, out: seen.append((out.get(OBSERVATION).clone(), out.get(ACTION).clone())))
    seeds = trial_seeds(int(cfg.seed), cfg.task.name, args.trials, args.split)
    env, subs = make_eval_env(cfg.task, cfg.bilateral, period, signals, primers=policy_primers(policy), seed=seeds[0])
    for i, seed in enumerate(seeds):
        seen.clear()
        trial = run_trials(env, subs, policy, [seed], first_index=i)[0]
        obs = torch.stack([o.reshape(-1) for o, _ in seen]).double()
        cmd = torch.stack([a.reshape(-1) for _, a in seen]).double()
        z = ((obs - encoder.obs_mean.double()) / encoder.obs_std.double()).numpy()
        print(f"trial {i} (seed {seed}): success {trial.success}, {trial.failure_kind or '-'}, {len(obs)} periods")
        for t in range(0, len(obs), args.every):
            far = " ".join(f"{names[j]}={z[t, j]:+.1f}" for j in np.argsort(-np.abs(z[t]))[:3])
            off = float((cmd[t, :N_AXES] - obs[t, :N_AXES]).abs().max())
            grip = (f"grip cmd {cmd[t, GRIP]:+.3f} rad {cmd[t, GRIP + N_AXES]:+.3f} N*m, follower {obs[t, GRIP]:+.3f} rad"
                    + (f" {obs[t, GRIP + N_AXES]:+.3f} N*m" if obs.shape[1] > GRIP + N_AXES else ""))
            print(f"  t={t * period:5.1f} s  {far:48s} max|cmd - follower| {off:7.3f}  {grip}")


if __name__ == "__main__":
    main()
