"""TorchRL `EnvBase` over a task env: structured observations, success -> terminated,
horizon (task.max_duration) -> truncated.

Per step (one model control period), float32:
  ("follower" | "leader", "pos" | "vel" | "torque")  [8]  rad, rad/s, N*m (controller signals)
  "observation"  [8 * len(obs_signals)]  follower signals named by `obs_signals`, concatenated
                 ([16] for the default (pos, torque))
  ("objects", name)  [7]  object pose: centre (m) + quaternion (w, x, y, z) (object tasks only)
  "time"  [1]  s since the trial began
  ("pixels", camera)  [H, W, 3] uint8  camera images, when the task env has `use_camera_obs`
  "reward"  [1]  the task env's reward (sparse: 1.0 on success, else 0.0; or shaped)
Action [16]: leader angles (rad, bounded by the joint ranges) and leader torques (N*m, bounded by
the servo torque limits) of the 8 axes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from ssm_imitation import keys
from ssm_imitation.envs.task_env import TaskEnv, pose_obs_name, signal_obs_name


class TaskTorchRLEnv(EnvBase):
    """TorchRL env over a `TaskEnv` (batch size [], CPU).

    Args:
        env: the task env (from `make_env`).
        obs_signals: follower signals concatenated into `observation` (from keys.SIGNALS).
        seed: seed of the env's generator (object placement), as `set_seed(seed)`.
    """

    def __init__(self, env: TaskEnv, *, obs_signals: Sequence[str] = (keys.POS, keys.TORQUE), seed: int | None = None):
        super().__init__(device="cpu", batch_size=torch.Size([]))
        unknown = [s for s in obs_signals if s not in keys.SIGNALS]
        if unknown or not obs_signals:
            raise ValueError(f"obs_signals must be a non-empty list from {keys.SIGNALS}, got {list(obs_signals)}")
        self.task_env = env
        self.obs_signals = tuple(obs_signals)
        self._object_names = tuple(env.object_poses()) if env.use_object_obs else ()
        self._cameras = tuple(env.camera_names) if env.use_camera_obs else ()
        n, f32 = keys.N_AXES, torch.float32
        sides = {
            side: Composite({s: Unbounded(shape=(n,), dtype=f32) for s in keys.SIGNALS})
            for side in (keys.FOLLOWER, keys.LEADER)
        }
        obs = {
            keys.OBSERVATION: Unbounded(shape=(n * len(self.obs_signals),), dtype=f32),
            keys.TIME: Unbounded(shape=(1,), dtype=f32),
            **sides,
        }
        if self._object_names:
            obs[keys.OBJECTS] = Composite({name: Unbounded(shape=(7,), dtype=f32) for name in self._object_names})
        if self._cameras:
            obs[keys.PIXELS] = Composite({
                cam: Bounded(low=0, high=255, shape=(h, w, 3), dtype=torch.uint8)
                for cam, h, w in zip(self._cameras, env.camera_heights, env.camera_widths)})
        self.observation_spec = Composite(obs)
        low, high = env.robots[0].composite_controller.action_limits  # joint ranges, torque limits
        self.action_spec = Bounded(
            low=torch.tensor(low, dtype=f32), high=torch.tensor(high, dtype=f32), shape=(2 * n,), dtype=f32
        )
        self.reward_spec = Unbounded(shape=(1,), dtype=f32)
        self.done_spec = Composite(
            {k: Categorical(2, shape=(1,), dtype=torch.bool) for k in (keys.DONE, keys.TERMINATED, keys.TRUNCATED)}
        )
        if seed is not None:
            self.set_seed(seed)

    def _observation(self, obs: dict) -> TensorDict:
        def t(x):
            return torch.as_tensor(np.asarray(x), dtype=torch.float32)

        sides = (keys.FOLLOWER, keys.LEADER)
        out = {side: {s: t(obs[signal_obs_name(side, s)]) for s in keys.SIGNALS} for side in sides}
        out[keys.OBSERVATION] = torch.cat([out[keys.FOLLOWER][s] for s in self.obs_signals])
        out[keys.TIME] = t([self.task_env.cur_time])
        if self._object_names:
            out[keys.OBJECTS] = {name: t(obs[pose_obs_name(name)]) for name in self._object_names}
        if self._cameras:
            out[keys.PIXELS] = {cam: torch.from_numpy(np.ascontiguousarray(obs[f"{cam}_image"]))
                                for cam in self._cameras}
        return TensorDict(out, batch_size=[])

    @staticmethod
    def _flags(terminated: bool, truncated: bool) -> dict:
        flag = {keys.DONE: terminated or truncated, keys.TERMINATED: terminated, keys.TRUNCATED: truncated}
        return {k: torch.tensor([bool(v)]) for k, v in flag.items()}

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        td = self._observation(self.task_env.reset())
        td.update(self._flags(False, False))
        return td

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(keys.ACTION).detach().cpu().numpy().astype(np.float64)
        obs, reward, _, info = self.task_env.step(action)
        td = self._observation(obs)
        terminated = bool(info["success"])
        truncated = self.task_env.timestep >= self.task_env.horizon
        td.update(self._flags(terminated, truncated))
        td.set(keys.REWARD, torch.tensor([reward], dtype=torch.float32))
        return td

    def _set_seed(self, seed: int | None) -> None:
        self.task_env.set_seed(seed)
