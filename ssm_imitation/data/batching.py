"""Episodes to padded tensors with targets: what training and offline evaluation feed an encoder.

A batch of episodes of different lengths is padded to the longest, with a mask of the steps that
have a target: the target of step t is the stored ACTION (the leader's angles and torques,
`schema.action_from`) at t + horizon, so the last `horizon` steps of each episode have none. Padding sits after an episode's end only, and the
encoders are causal, so it never changes an output on a valid step.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from ssm_imitation.keys import ACTION, OBSERVATION


@dataclass
class EpisodeBatch:
    """Episodes padded to the longest: obs/target [B, T, 16], is_init [B, T, 1], mask [B, T]."""

    obs: torch.Tensor
    is_init: torch.Tensor
    target: torch.Tensor  # physical units; target[:, t] is the leader at t + horizon
    mask: torch.Tensor  # True where step t has a target (t < T_i - horizon)
    lengths: list[int]  # T_i, model steps

    def to(self, device: torch.device) -> EpisodeBatch:
        """The batch with its tensors on `device` (itself when they are there)."""
        if self.obs.device == torch.device(device):
            return self
        return EpisodeBatch(self.obs.to(device), self.is_init.to(device), self.target.to(device),
                            self.mask.to(device), self.lengths)


def make_batch(episodes: list[TensorDictBase], horizon: int) -> EpisodeBatch:
    """Pad `episodes` (each [T_i]) into one batch with targets `horizon` model steps ahead."""
    if horizon < 1:
        raise ValueError(f"train.horizon must be >= 1 model step, got {horizon}")
    lengths = [int(ep.batch_size[0]) for ep in episodes]
    b, t_max = len(episodes), max(lengths)
    obs_dim = episodes[0][OBSERVATION].shape[-1]
    obs = torch.zeros(b, t_max, obs_dim)
    target = torch.zeros(b, t_max, episodes[0][ACTION].shape[-1])
    mask = torch.zeros(b, t_max, dtype=torch.bool)
    for i, (ep, n) in enumerate(zip(episodes, lengths)):
        obs[i, :n] = ep[OBSERVATION]
        target[i, : n - horizon] = ep[ACTION][horizon:]
        mask[i, : n - horizon] = True
    is_init = torch.zeros(b, t_max, 1, dtype=torch.bool)
    is_init[:, 0] = True
    return EpisodeBatch(obs, is_init, target, mask, lengths)
