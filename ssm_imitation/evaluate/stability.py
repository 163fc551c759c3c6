"""Closed-loop stability of a policy with the bilateral controller: the loop gains per channel.

Under autonomous execution the policy's command (leader angles and torques) comes back one control
period later as the follower's observation: the 4-channel controller makes the follower's angle
follow the commanded angle (theta_f -> theta_l) and, in contact, its reaction torque oppose the
commanded torque (tau_f -> -tau_l). Linearised, the loop over one period is

    o_{t+1} = P J_t o_t,    J_t = d action_t / d observation_t (the policy, physical units),
    P = diag(+1 on the 8 angles, -1 on the 8 torques) (the controller and the follower)

so the gain through the angle channel of axis i is (P J)_ii = d theta_l,i / d theta_f,i and through
the torque channel -d tau_l,i / d tau_f,i; a loop whose matrix P J has a spectral radius above 1
amplifies a disturbance from period to period (commands that run away, a grasp that shakes open).
J_t is taken by central finite differences (+- `eps` of each input's std) at every step of the
test demonstrations, the policy's state carried along the recorded inputs (the executed policy:
an LPF, if any, is part of it). Needs the default observation [pos, torque].

    python -m ssm_imitation.evaluate.stability RUN_FOLDER [RUN_FOLDER ...] [--out stability.png]
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from ssm_imitation.keys import ACTION, IS_INIT, N_AXES, NEXT, OBSERVATION
from ssm_imitation.models.sequence import state_keys

PLANT = np.concatenate([np.ones(N_AXES), -np.ones(N_AXES)])  # follower response to the command, per channel
EPS = 0.01  # finite-difference step, share of each input's std


def step_jacobians(policy, encoder, observations: np.ndarray, eps: float = EPS) -> np.ndarray:
    """J_t [T, 16, 16] (d action / d observation, physical units) along one demo's inputs [T, 16]."""
    n_in = observations.shape[1]
    step = eps * encoder.obs_std.double().numpy()
    keys = state_keys(policy)
    state: dict = {}
    jac = np.empty((len(observations), encoder.act_dim, n_in))
    with torch.no_grad():
        for t, o in enumerate(observations):
            rows = np.repeat(o[None], 2 * n_in + 1, 0)
            for i in range(n_in):
                rows[1 + i, i] += step[i]
                rows[1 + n_in + i, i] -= step[i]
            b = rows.shape[0]
            td = TensorDict({OBSERVATION: torch.as_tensor(rows, dtype=encoder.float_dtype),
                             IS_INIT: torch.full((b, 1), t == 0)}, [b])
            for k, v in state.items():
                td[k] = v.expand(b, *v.shape[1:])
            out = policy(td)
            a = out[ACTION].double().numpy()
            jac[t] = ((a[1:1 + n_in] - a[1 + n_in:]) / (2 * step[:, None])).T
            state = {k: out[NEXT, k][:1].clone() for k in keys}
    return jac


def loop_gains(policy, encoder, episodes: list[np.ndarray], eps: float = EPS) -> dict:
    """The loop gains along `episodes` (test-demo inputs [T_i, 16]): per step the spectral radius of
    P J and the diagonal gains of the angle and torque channels; summarised as medians (over all
    steps), the 90th percentile of the radius and the share of steps whose radius exceeds 1."""
    if encoder.obs_dim != 2 * N_AXES or encoder.act_dim != 2 * N_AXES:
        raise ValueError("the loop gains need the default observation [pos, torque] and action [pos, torque]")
    rho, diag = [], []
    for obs in episodes:
        for j in step_jacobians(policy, encoder, obs, eps):
            m = PLANT[:, None] * j
            rho.append(float(np.abs(np.linalg.eigvals(m)).max()))
            diag.append(np.diag(m))
    rho, diag = np.array(rho), np.array(diag)
    med = np.median(diag, axis=0)
    return {"spectral_radius_median": float(np.median(rho)), "spectral_radius_p90": float(np.percentile(rho, 90)),
            "share_unstable": float(np.mean(rho > 1.0)),
            "angle_gain_median": med[:N_AXES].tolist(), "torque_gain_median": med[N_AXES:].tolist(),
            "angle_gain_max_axis": float(np.abs(med[:N_AXES]).max()),
            "torque_gain_max_axis": float(np.abs(med[N_AXES:]).max()), "steps": int(len(rho)),
            "trace_radius": rho[: len(episodes[0])].tolist()}


def plot_loop_gains(path, runs: dict[str, dict]) -> None:
    """PNG: the spectral radius over the first test demo, and the median channel gains per axis, per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ssm_imitation.data.atomic import atomic_path

    fig, axes = plt.subplots(1, 3, figsize=(15, 3.8))
    for (label, g), colour in zip(runs.items(), plt.cm.tab10.colors):
        axes[0].plot(np.arange(len(g["trace_radius"])) * 0.1, g["trace_radius"], color=colour, lw=1.0, label=label)
        axes[1].plot(range(1, N_AXES + 1), g["angle_gain_median"], "o-", color=colour, label=label)
        axes[2].plot(range(1, N_AXES + 1), g["torque_gain_median"], "o-", color=colour, label=label)
    axes[0].axhline(1.0, color="k", ls=":", lw=1)
    axes[0].set(xlabel="time in the first test demo (s)", ylabel="spectral radius of P J", yscale="log",
                title="loop gain per control period")
    for ax, what in ((axes[1], "angle"), (axes[2], "torque")):
        ax.axhline(1.0, color="k", ls=":", lw=1)
        ax.axhline(-1.0, color="k", ls=":", lw=1)
        ax.set(xlabel="axis (8 = gripper)", ylabel=f"{what} loop gain (median)", title=f"through the {what} channel")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """Loop gains of trained runs on their test demonstrations: a table on stdout and a figure."""
    import argparse
    from pathlib import Path

    from omegaconf import OmegaConf

    from ssm_imitation import load_policy
    from ssm_imitation.data import demo_folder, load_demos
    from ssm_imitation.policy import execution_period, make_policy

    p = argparse.ArgumentParser(prog="python -m ssm_imitation.evaluate.stability", description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="run folders (trained, with their demonstrations cached)")
    p.add_argument("--out", type=Path, default=Path("stability.png"), help="figure to write (PNG)")
    args = p.parse_args(argv)
    results = {}
    for run in args.runs:
        config = OmegaConf.to_container(OmegaConf.load(run / "config.yaml"), resolve=True)
        encoder = load_policy(run)
        period = execution_period(config["task"]["control_period"], config["evaluate"]["control_period"])
        policy = make_policy(encoder, config["evaluate"]["lpf_tau"], period)
        demos = load_demos(demo_folder(config["data"]["root"], config["task"], config["collect"], config["bilateral"],
                                       seed=config["seed"]))
        obs = [e[OBSERVATION].double().numpy() for e in demos.episodes("test")]
        results[f"{run.name}"] = loop_gains(policy, encoder, obs)
    print("| run | spectral radius, median / p90 | share of steps > 1 | max angle gain | max torque gain |")
    print("|---|---|---|---|---|")
    for name, g in results.items():
        print(f"| {name} | {g['spectral_radius_median']:.2f} / {g['spectral_radius_p90']:.2f} | {g['share_unstable']:.0%} "
              f"| {g['angle_gain_max_axis']:.2f} | {g['torque_gain_max_axis']:.2f} |")
    plot_loop_gains(args.out, results)
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
