"""Closed-loop stability of a policy with the bilateral controller: loop gains and spectral radius.

Under autonomous execution the policy's command (leader angles and torques) comes back one control
period later as the follower's observation: the 4-channel controller makes the follower's angle
follow the commanded angle (theta_f -> theta_l) and, in contact, its reaction torque oppose the
commanded torque (tau_f -> -tau_l). Linearised over one period, with P = diag(+1 on the 8 angles,
-1 on the 8 torques) standing for the controller and the follower:

- channel gains: (P J)_ii with J = d action / d observation (physical units) at the step: through
  the angle channel of axis i d theta_l,i / d theta_f,i, through the torque channel
  -d tau_l,i / d tau_f,i: how much of a disturbance the policy passes on at once;
- the closed loop: x_{t+1} = F(x_t) with x = (the policy's state, the observation); its Jacobian's
  spectral radius above 1 means a disturbance grows from period to period (commands that run
  away, a grasp that shakes open), below 1 that it dies out (the memory included: a policy that
  extrapolates the follower's velocity has channel gains above 1 and may still be stable).

Both are taken by central finite differences (+- `eps` of each input's std, +- `state_eps` of each
state value) along the test demonstrations, the policy's state carried over the recorded inputs
(the executed policy: an LPF, if any, is part of it). Needs the default observation [pos, torque].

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


def step_jacobians(policy, encoder, observations: np.ndarray, eps: float = EPS, every: int = 1) -> np.ndarray:
    """J_t [T', 16, 16] (d action / d observation, physical units) at every `every`-th step of one
    demo's inputs [T, 16] (the state carried over every step)."""
    n_in = observations.shape[1]
    step = eps * encoder.obs_std.double().numpy()
    keys = state_keys(policy)
    state: dict = {}
    jac = []
    with torch.no_grad():
        for t, o in enumerate(observations):
            probe = t % every == 0
            rows = np.repeat(o[None], 2 * n_in + 1 if probe else 1, 0)
            for i in range(n_in if probe else 0):
                rows[1 + i, i] += step[i]
                rows[1 + n_in + i, i] -= step[i]
            b = rows.shape[0]
            td = TensorDict({OBSERVATION: torch.as_tensor(rows, dtype=encoder.float_dtype),
                             IS_INIT: torch.full((b, 1), t == 0)}, [b])
            for k, v in state.items():
                td[k] = v.expand(b, *v.shape[1:])
            out = policy(td)
            if probe:
                a = out[ACTION].double().numpy()
                jac.append(((a[1:1 + n_in] - a[1 + n_in:]) / (2 * step[:, None])).T)
            state = {k: out[NEXT, k][:1].clone() for k in keys}
    return np.array(jac)


def _flat_state(td, keys) -> tuple[list, np.ndarray]:
    """The float state tensors of row 0 as one vector, and their (key, shape) layout."""
    layout, parts = [], []
    for k in keys:
        v = td[k][0]
        if v.is_floating_point():
            layout.append((k, tuple(v.shape)))
            parts.append(v.double().reshape(-1).numpy())
    return layout, np.concatenate(parts) if parts else np.zeros(0)


RADIUS_POINTS = 8  # at most this many radius probes per demo, spread over its every-th steps (a
                   # whole-episode Transformer's probe costs ~700 policy calls)


def radius_steps(n_steps: int, every: int, points: int = RADIUS_POINTS) -> set[int]:
    """The steps t > 0 of a demo of `n_steps` where the radius is probed: multiples of `every`, at
    most `points` of them spread evenly."""
    steps = list(range(every, n_steps, every))
    if len(steps) > points:
        steps = [steps[round(i * (len(steps) - 1) / (points - 1))] for i in range(points)]
    return set(steps)


def closed_loop_radius(policy, encoder, observations: np.ndarray, every: int = 10, eps: float = EPS,
                       state_eps: float = 1e-3) -> list[float]:
    """Spectral radius of the linearised closed loop x_{t+1} = F(x_t), x = (float state, observation),
    at the `radius_steps` of one demo's inputs [T, 16] (see the module docstring)."""
    keys = state_keys(policy)
    h_obs = eps * encoder.obs_std.double().numpy()
    state: dict = {}
    radii = []
    probe = radius_steps(len(observations), every)
    with torch.no_grad():
        for t, o in enumerate(observations):
            base = TensorDict({OBSERVATION: torch.as_tensor(o[None], dtype=encoder.float_dtype),
                               IS_INIT: torch.full((1, 1), t == 0)}, [1])
            for k, v in state.items():
                base[k] = v
            if t in probe:
                radii.append(_radius_at(policy, encoder, base, keys, h_obs, state_eps))
            out = policy(base.clone())
            state = {k: out[NEXT, k].clone() for k in keys}
    return radii


DENSE_MAX = 256  # loop states up to this size get the whole Jacobian and its eigenvalues; larger, Arnoldi (ARPACK)
ARNOLDI_NCV, ARNOLDI_TOL, ARNOLDI_RESTARTS = 30, 1e-2, 8  # Krylov basis size, relative tolerance, restarts
POWER_STEPS = 40  # where Arnoldi does not converge: products of the power iteration (growth over the last half)


def _set_x(td, x: np.ndarray, layout, n_s: int, dtype) -> None:
    """Write loop points x [rows, n] (flat state, then observation) into `td` [rows]."""
    td[OBSERVATION] = torch.as_tensor(x[:, n_s:], dtype=dtype)
    at = 0
    for k, shape in layout:
        size = int(np.prod(shape))
        td[k] = torch.as_tensor(x[:, at:at + size].reshape(len(x), *shape), dtype=td[k].dtype)
        at += size


def _radius_at(policy, encoder, base, keys, h_obs, state_eps, dense_max: int = DENSE_MAX) -> float:
    """Spectral radius of d F / d x at the point `base`, by central differences of step size `steps`
    per coordinate. Up to `dense_max` coordinates the whole Jacobian and its eigenvalues; above
    (a Transformer's context buffer: thousands), the largest-magnitude eigenvalue by ARPACK's
    Arnoldi iteration on Jacobian-vector products in coordinates scaled by the steps (the same
    eigenvalues), one difference pair per product; where it does not converge, the growth rate
    of power iteration."""
    layout, s0 = _flat_state(base, keys)
    o0 = base[OBSERVATION][0].double().numpy()
    n_s = len(s0)
    x0 = np.concatenate([s0, o0])
    n = len(x0)
    steps = np.concatenate([np.full(n_s, state_eps) * np.maximum(1.0, np.abs(s0)), h_obs])

    def step(dx: np.ndarray) -> np.ndarray:
        """(F(x0 + dx_j) for each row j of dx [rows, n]) as [rows, n]."""
        td = base.expand(len(dx)).clone()
        _set_x(td, x0 + dx, layout, n_s, encoder.float_dtype)
        out = policy(td)
        return np.concatenate([out[NEXT, k].double().reshape(len(dx), -1).numpy() for k, _ in layout] +
                              [PLANT * out[ACTION].double().numpy()], axis=1)

    if n <= dense_max:
        d = np.diag(steps)
        nxt = step(np.concatenate([d, -d]))
        jac = ((nxt[:n] - nxt[n:]) / (2 * steps)).T  # [n, n]: d F_i / d x_j
        return float(torch.linalg.eigvals(torch.from_numpy(jac)).abs().max())
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs

    def jvp(v: np.ndarray) -> np.ndarray:  # D^-1 J D v, D = diag(steps)
        v = np.real(np.asarray(v, dtype=np.complex128).ravel())
        a, b = step(np.stack([steps * v, -steps * v]))
        return (a - b) / (2 * steps)

    v0 = np.random.default_rng(0).standard_normal(n)
    try:
        top = eigs(LinearOperator((n, n), matvec=jvp, dtype=np.float64), k=1, which="LM", v0=v0, ncv=ARNOLDI_NCV,
                   tol=ARNOLDI_TOL, maxiter=ARNOLDI_RESTARTS, return_eigenvectors=False)
        return float(np.abs(top).max())
    except ArpackNoConvergence:  # float32 differences, a shift buffer's defective part: the growth rate
        logs, v = [], v0 / np.linalg.norm(v0)
        for _ in range(POWER_STEPS):
            w = jvp(v)
            norm = float(np.linalg.norm(w))
            if norm == 0.0:
                return 0.0
            logs.append(np.log(norm))
            v = w / norm
        return float(np.exp(np.mean(logs[POWER_STEPS // 2:])))


def loop_gains(policy, encoder, episodes: list[np.ndarray], eps: float = EPS, every: int = 10) -> dict:
    """The loop gains along `episodes` (test-demo inputs [T_i, 16]): the median channel gains of the
    angle and torque channels at every `every`-th step, and the closed loop's spectral radius at
    `radius_steps` of them (median, 90th percentile, share of probed steps above 1, None where no step
    was probed: demos shorter than `every`; the trace over the first demo)."""
    if encoder.obs_dim != 2 * N_AXES or encoder.act_dim != 2 * N_AXES:
        raise ValueError("the loop gains need the default observation [pos, torque] and action [pos, torque]")
    diag = np.array([np.diag(PLANT[:, None] * j) for obs in episodes
                     for j in step_jacobians(policy, encoder, obs, eps, every)])
    traces = [closed_loop_radius(policy, encoder, obs, every, eps) for obs in episodes]
    rho = np.concatenate(traces)
    med = np.median(diag, axis=0)
    some = len(rho) > 0
    return {"spectral_radius_median": float(np.median(rho)) if some else None,
            "spectral_radius_p90": float(np.percentile(rho, 90)) if some else None,
            "share_unstable": float(np.mean(rho > 1.0)) if some else None,
            "angle_gain_median": med[:N_AXES].tolist(), "torque_gain_median": med[N_AXES:].tolist(),
            "angle_gain_max_axis": float(np.abs(med[:N_AXES]).max()),
            "torque_gain_max_axis": float(np.abs(med[N_AXES:]).max()), "points": int(len(rho)),
            "trace_radius": traces[0], "trace_steps": sorted(radius_steps(len(episodes[0]), every)),
            "every": int(every)}


def plot_loop_gains(path, runs: dict[str, dict]) -> None:
    """PNG: the spectral radius over the first test demo, and the median channel gains per axis, per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ssm_imitation.files import atomic_path

    fig, axes = plt.subplots(1, 3, figsize=(15, 3.8))
    for (label, g), colour in zip(runs.items(), plt.cm.tab10.colors):
        every = g.get("every", 10)  # (runs recorded before the probe spacing was a key: 10, every step of it)
        steps = g.get("trace_steps") or (np.arange(len(g["trace_radius"])) + 1) * every
        axes[0].plot(steps, g["trace_radius"], "o-", ms=3, color=colour,
                     lw=1.0, label=label)
        axes[1].plot(range(1, N_AXES + 1), g["angle_gain_median"], "o-", color=colour, label=label)
        axes[2].plot(range(1, N_AXES + 1), g["torque_gain_median"], "o-", color=colour, label=label)
    axes[0].axhline(1.0, color="k", ls=":", lw=1)
    axes[0].set(xlabel="step of the first test demo (model periods)", ylabel="spectral radius", yscale="log",
                title="closed loop (policy state + observation)")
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

    from ssm_imitation.policy.checkpoint import load_policy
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
        radius = "– | –" if g["spectral_radius_median"] is None else \
            f"{g['spectral_radius_median']:.2f} / {g['spectral_radius_p90']:.2f} | {g['share_unstable']:.0%}"
        print(f"| {name} | {radius} "
              f"| {g['angle_gain_max_axis']:.2f} | {g['torque_gain_max_axis']:.2f} |")
    plot_loop_gains(args.out, results)
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
