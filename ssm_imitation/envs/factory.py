"""The factories of the simulation side: a task env, its TorchRL wrapper, and the env that a policy
drives, each from the `task` and `bilateral` config subtrees (TorchRL's `make_environment` style).
"""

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
    render: bool = False,
):
    """The TorchRL env over `make_env(...)` (see ssm_imitation.envs.torchrl_env.TaskTorchRLEnv)."""
    from ssm_imitation.envs.torchrl_env import TaskTorchRLEnv

    env = make_env(task_cfg, bilateral_cfg, seed=seed, control_period=control_period, render=render)
    return TaskTorchRLEnv(env, obs_signals=obs_signals, seed=seed)


def make_policy_env(task_cfg, bilateral_cfg, period_s: float, obs_signals: Sequence[str], *, seed: int = 0,
                    render: bool = False):
    """One TorchRL task env whose BILATERAL controller follows the policy's `action` every `period_s` s.

    The controller's reference is a `PolicyReference(bilateral.policy_reference, period_s)`: the
    action is held ("hold") or interpolated ("interpolate") over the period. `render` builds the
    offscreen renderer (for a video).
    """
    env = make_torchrl_env(task_cfg, bilateral_cfg, seed=seed, control_period=period_s, obs_signals=obs_signals,
                           render=render)
    from ssm_imitation.control.reference import PolicyReference

    reference = PolicyReference(str(_plain(bilateral_cfg)["policy_reference"]), period_s)
    env.task_env.robots[0].composite_controller.set_reference(reference)  # kept across resets
    return env


def with_transforms(base, primers: Sequence = ()):
    """`base` (one env or a SerialEnv) + TorchRL's InitTracker (`is_init`) + the policy's state primers
    (cloned: a transform belongs to one env)."""
    from torchrl.envs import Compose, InitTracker, TransformedEnv

    return TransformedEnv(base, Compose(InitTracker(), *(p.clone() for p in primers)))


def make_eval_env(task_cfg, bilateral_cfg, period_s: float, obs_signals: Sequence[str], *, primers: Sequence = (),
                  batch: int = 1, seed: int = 0, render: bool = False):
    """The env of closed-loop trials: one policy env, or `batch` of them side by side in a `SerialEnv`
    (each its own trial and state), with `with_transforms`. Returns (env, task envs), the task envs
    (robosuite, one per trial slot) for seeding and reading each trial's outcome."""
    from torchrl.envs import SerialEnv

    if batch < 1:
        raise ValueError(f"evaluate.batch must be >= 1 (trials side by side), got {batch}")
    envs = [make_policy_env(task_cfg, bilateral_cfg, period_s, obs_signals, seed=seed, render=render and i == 0)
            for i in range(batch)]
    base = envs[0] if batch == 1 else SerialEnv(batch, [lambda e=e: e for e in envs])
    return with_transforms(base, primers), [e.task_env for e in envs]
