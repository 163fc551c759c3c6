"""Episodes to padded tensors with targets: what training and offline evaluation feed an encoder.

A batch of episodes of different lengths is padded to the longest, with a mask of the steps that
have a target: the target of step t is the stored ACTION (the leader's angles and torques,
`schema.action_from`) at t + horizon, so the last `horizon` steps of each episode have none; with
chunked prediction (`chunk` k) row j of step t's targets is ACTION at t + horizon + j, masked
where that lies past the episode's end. Padding sits after an episode's end only, and the
encoders are causal, so it never changes an output on a valid step.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase

from ssm_imitation.keys import ACTION, OBSERVATION


@dataclass
class EpisodeBatch:
    """Episodes padded to the longest: obs [B, T, 16], is_init [B, T, 1], targets [B, T, k, 16] and
    masks [B, T, k] (k = chunk; `target` and `mask` are their row 0, the next period's)."""

    obs: torch.Tensor
    is_init: torch.Tensor
    targets: torch.Tensor  # physical units; targets[:, t, j] is the leader at t + horizon + j
    masks: torch.Tensor  # True where step t has target row j (t + j < T_i - horizon)
    lengths: list[int]  # T_i, model steps

    @property
    def target(self) -> torch.Tensor:
        """[B, T, 16] the leader at t + horizon."""
        return self.targets[:, :, 0]

    @property
    def mask(self) -> torch.Tensor:
        """[B, T] True where step t has a target (t < T_i - horizon); a prefix of each row."""
        return self.masks[:, :, 0]

    def to(self, device: torch.device) -> EpisodeBatch:
        """The batch with its tensors on `device` (itself when they are there)."""
        if self.obs.device == torch.device(device):
            return self
        return EpisodeBatch(self.obs.to(device), self.is_init.to(device), self.targets.to(device),
                            self.masks.to(device), self.lengths)


def make_batch(episodes: list[TensorDictBase], horizon: int, chunk: int = 1) -> EpisodeBatch:
    """Pad `episodes` (each [T_i]) into one batch with the targets of the `chunk` periods from
    `horizon` model steps ahead."""
    if horizon < 1:
        raise ValueError(f"train.horizon must be >= 1 model step, got {horizon}")
    if chunk < 1:
        raise ValueError(f"the chunk must be >= 1 period, got {chunk}")
    lengths = [int(ep.batch_size[0]) for ep in episodes]
    b, t_max = len(episodes), max(lengths)
    obs_dim = episodes[0][OBSERVATION].shape[-1]
    obs = torch.zeros(b, t_max, obs_dim)
    targets = torch.zeros(b, t_max, chunk, episodes[0][ACTION].shape[-1])
    masks = torch.zeros(b, t_max, chunk, dtype=torch.bool)
    for i, (ep, n) in enumerate(zip(episodes, lengths)):
        obs[i, :n] = ep[OBSERVATION]
        for j in range(chunk):
            targets[i, : max(n - horizon - j, 0), j] = ep[ACTION][horizon + j:]
            masks[i, : max(n - horizon - j, 0), j] = True
    is_init = torch.zeros(b, t_max, 1, dtype=torch.bool)
    is_init[:, 0] = True
    return EpisodeBatch(obs, is_init, targets, masks, lengths)


class PaddedEpisodes:
    """Episodes padded once (`make_batch` of them all, on `device`): `take(rows)` is the batch that
    `make_batch` builds of those episodes, the same values, without padding them again (training
    takes a new mix of episodes every batch of every epoch)."""

    def __init__(self, episodes: list[TensorDictBase], horizon: int, chunk: int = 1, device=None):
        self.padded = make_batch(episodes, horizon, chunk)
        if device is not None:
            self.padded = self.padded.to(device)

    def __len__(self) -> int:
        return len(self.padded.lengths)

    def take(self, rows: list[int]) -> EpisodeBatch:
        """The batch of episodes `rows` (indices into the episodes given), padded to their longest."""
        p = self.padded
        lengths = [p.lengths[i] for i in rows]
        idx, t = torch.tensor(rows, device=p.obs.device), max(lengths)
        return EpisodeBatch(p.obs[idx, :t], p.is_init[idx, :t], p.targets[idx, :t], p.masks[idx, :t], lengths)
