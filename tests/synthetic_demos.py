"""Synthetic demonstration sets in the dataset's on-disk layout, for trainer and app tests.

The leader moves along smooth per-episode sinusoids about the middle of each joint range (so the
angles are ones the robot can take); the follower tracks it one step late, and the torques follow
the position error (action-reaction), so predicting the leader one step ahead from the follower
is learnable. Written with the dataset's own EpisodeWriter and finalize.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict import TensorDict

from ssm_imitation.data import (EpisodeWriter, action_from, collection_meta, demo_folder, finalize, load_demos,
                                observation_from)
from ssm_imitation.keys import (ACTION, DONE, EPISODE, FOLLOWER, IS_INIT, LEADER, N_AXES, NEXT, OBSERVATION, POS,
                                SIM_STATE, TIME, TORQUE, TRUNCATED, VEL)
from ssm_imitation.robot.limits import axis_limits


def synthetic_episode(index: int, length: int, period_s: float, obs_signals, rng: np.random.Generator) -> TensorDict:
    """One [length] episode with index `index`."""
    t = np.arange(length + 1) * period_s
    freq = rng.uniform(0.15, 0.35, N_AXES)  # Hz
    phase = rng.uniform(0, 2 * np.pi, N_AXES)
    amp = rng.uniform(0.2, 0.6, N_AXES)  # rad
    lim = axis_limits()
    leader = (lim.angle_low + lim.angle_high) / 2 + amp * np.sin(2 * np.pi * freq * t[:, None] + phase)
    follower = np.concatenate([leader[:1], leader[:-1]])  # one step late
    tau = 2.0 * (leader - follower)  # N*m, leader feels the follower's lag
    steps = slice(0, length)
    f = lambda a: torch.as_tensor(a[steps], dtype=torch.float32)  # noqa: E731
    vel_l, vel_f = np.gradient(leader, period_s, axis=0), np.gradient(follower, period_s, axis=0)
    done = torch.zeros(length, 1, dtype=torch.bool)
    done[-1] = True
    is_init = torch.zeros(length, 1, dtype=torch.bool)
    is_init[0] = True
    td = TensorDict({
        EPISODE: torch.full((length,), index, dtype=torch.int64),
        TIME: torch.arange(length, dtype=torch.float32)[:, None] * period_s,
        LEADER: {POS: f(leader), VEL: f(vel_l), TORQUE: f(tau)},
        FOLLOWER: {POS: f(follower), VEL: f(vel_f), TORQUE: f(-tau)},
        IS_INIT: is_init,
        NEXT: {DONE: done, TRUNCATED: torch.zeros(length, 1, dtype=torch.bool)},
    }, batch_size=[length])
    td[OBSERVATION] = observation_from(td, obs_signals)
    td[ACTION] = action_from(td)
    td[SIM_STATE] = torch.zeros(length, 19, dtype=torch.float64)  # a motion task's width: time, qpos [9], qvel [9]
    return td


def write_synthetic_demos(cfg: DictConfig, lengths: list[int]):
    """Write and load a finalized set for `cfg` (collect.n_demos = len(lengths)) at demo_folder()."""
    assert cfg.collect.n_demos == len(lengths)
    folder: Path = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=cfg.seed)
    writer = EpisodeWriter(folder, collection_meta(cfg.task, cfg.collect, cfg.bilateral, seed=cfg.seed, sim_dt=0.002))
    rng = np.random.default_rng(1234)
    for i, n in enumerate(lengths):
        writer.write(i, synthetic_episode(i, n, cfg.task.control_period, list(cfg.collect.obs_signals), rng),
                     {"seed": i, "success": True, "failure_kind": None, "attempts": 1})
    return load_demos(finalize(folder))
