"""Calibration baselines: a leader trajectory replayed by the clock, ignoring the follower.

They have the encoders' contract (`observation`, `is_init` and a state key in; `action` and
("next", state) out), so they run through the same training, offline and closed-loop stages:
a benchmark that needs feedback must fail them. `mode`:

- "demo": one training demonstration, the fitting demo of lowest index, as it was recorded;
- "mean": the time-normalised mean of the fitting demos (each resampled linearly onto the median
  length, then averaged step by step).

They have no parameters: the trainer fits them with `fit(targets)` from the fitting demos'
targets (the leader `horizon` steps ahead, [T_i, 16], physical units) instead of gradient steps.
State: `recurrent_state_step` [1] int64, the control periods since the episode started. After
the end of the trajectory the last command is held.
"""

from __future__ import annotations

import torch

from ssm_imitation.keys import REPLAY_STEP
from ssm_imitation.models.base import Encoder

MODES = ("demo", "mean")


class Replay(Encoder):
    """Blind replay (see the module docstring); kwargs are conf/model/replay*.yaml."""

    carries_state = True

    def __init__(self, obs_dim: int = 16, act_dim: int = 16, mode: str = "demo", max_len: int = 200):
        if mode not in MODES:
            raise ValueError(f"Replay mode must be one of {MODES}, got {mode!r}")
        if int(max_len) < 1:
            raise ValueError(f"Replay max_len must be >= 1 step, got {max_len}")
        super().__init__(obs_dim, act_dim)
        self.mode = mode
        self.register_buffer("trajectory", torch.zeros(int(max_len), self.act_dim))  # physical units
        self.register_buffer("length", torch.zeros((), dtype=torch.int64))  # steps of it in use

    def state_spec(self):
        return {REPLAY_STEP: ((1,), torch.int64)}

    def fit(self, targets: list[torch.Tensor]) -> None:
        """Set the replayed trajectory from the fitting demos' targets ([T_i, 16] each)."""
        if not targets:
            raise ValueError("Replay.fit needs at least one demonstration")
        if self.mode == "demo":
            traj = targets[0]
        else:
            n = int(torch.tensor([len(t) for t in targets]).median())
            traj = torch.stack([_resample(t.to(self.trajectory.dtype), n) for t in targets]).mean(0)
        n = min(len(traj), self.trajectory.shape[0])
        self.trajectory.zero_()
        self.trajectory[:n] = traj[:n]
        self.length.fill_(n)

    def _at(self, idx: torch.Tensor) -> torch.Tensor:
        """Normalised command at step indices `idx` (any shape) since the episode start."""
        last = max(int(self.length) - 1, 0)
        return self.normalize_action(self.trajectory[idx.clamp(0, last)])

    def _sequence(self, x, reset, state):
        nb, nt = reset.shape
        t = torch.arange(nt, device=x.device).expand(nb, nt)
        start = torch.where(reset, t, torch.full_like(t, -1)).cummax(dim=1).values  # last reset at or before t
        idx = torch.where(start >= 0, t - start, state[REPLAY_STEP][:, :1] + t)
        return self._at(idx), {REPLAY_STEP: (idx + 1)[..., None]}

    def _step(self, x, reset, state):
        idx = torch.where(reset, torch.zeros_like(state[REPLAY_STEP][:, 0]), state[REPLAY_STEP][:, 0])
        return self._at(idx), {REPLAY_STEP: (idx + 1)[:, None]}


def _resample(traj: torch.Tensor, n: int) -> torch.Tensor:
    """`traj` [T, D] linearly resampled onto `n` points over the same normalised time [0, 1]."""
    if len(traj) == 1 or n == 1:
        return traj[:1].expand(n, -1).clone()
    pos = torch.linspace(0, len(traj) - 1, n, dtype=traj.dtype)
    lo = pos.floor().long().clamp(max=len(traj) - 2)
    w = (pos - lo)[:, None]
    return traj[lo] * (1 - w) + traj[lo + 1] * w
