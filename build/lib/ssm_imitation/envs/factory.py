"""The one factory of the simulation side: a task env from the task and bilateral configs."""

from __future__ import annotations

from collections.abc import Sequence

import robosuite
from omegaconf import DictConfig, OmegaConf

from ssm_imitation import keys


def _plain(cfg) -> dict:
    return OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)


def make_env(task_cfg, bilateral_cfg, *, seed: int, control_period: float | None = None, render: bool = False):
    """The robosuite env of `task_cfg.env_name`: robot "CraneX7", controller BILATERAL.

    Args:
        task_cfg: the `task` config subtree (conf/task/*.yaml).
        bilateral_cfg: the `bilateral` config subtree (gains, cut-offs, sensor options).
        seed: seed of the env's generator (object placement).
        control_period: model period (s) overriding task_cfg.control_period (e.g. 0.025).
        render: build an offscreen renderer (frames via env.sim.render; MUJOCO_GL=egl headless).
    """
    from ssm_imitation.control.composite import controller_config

    task = _plain(task_cfg)
    return robosuite.make(
        task["env_name"],
        robots="CraneX7",
        task_cfg=task,
        control_period=control_period,
        controller_configs=controller_config(_plain(bilateral_cfg)),
        seed=seed,
        has_offscreen_renderer=render,
    )


def make_torchrl_env(
    task_cfg,
    bilateral_cfg,
    *,
    seed: int,
    control_period: float | None = None,
    obs_signals: Sequence[str] = (keys.POS, keys.TORQUE),
):
    """The TorchRL env over `make_env(...)` (see ssm_imitation.envs.torchrl_env.TaskTorchRLEnv)."""
    from ssm_imitation.envs.torchrl_env import TaskTorchRLEnv

    env = make_env(task_cfg, bilateral_cfg, seed=seed, control_period=control_period)
    return TaskTorchRLEnv(env, obs_signals=obs_signals, seed=seed)
