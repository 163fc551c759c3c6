"""Temporal ensembling of chunked predictions (ACT, Zhao et al. 2023; Bi-ACT, Buamanee et al. 2024).

An encoder with `chunk` k > 1 predicts, at every control period t, the leader over the periods
t, ..., t + k - 1 (`action_chunk` [k, 16], physical units). The command executed at period t is
the weighted mean of every prediction made for it, by the chunks of steps t - k + 1, ..., t,
with weights w_i = exp(-m i), i = 0 for the oldest prediction (ACT's convention; m =
`ensemble_decay`: 0 the plain mean, m > 0 trusts the oldest predictions more, m < 0 the newest).

The state carried between periods (per batch element) is the running weighted mean of the
earlier chunks' predictions for the next k - 1 periods (`recurrent_state_ensemble` [k - 1, 16])
and the periods since the episode started, capped at k - 1 (`recurrent_state_ensemble_count`
[1] int64). At `is_init` the state restarts: the first command is the first chunk's row 0.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import TensorDictPrimer

from ssm_imitation.config_schema.groups import MAX_ENSEMBLE_EXPONENT
from ssm_imitation.keys import ACTION, ACTION_CHUNK, ENSEMBLE_COUNT, ENSEMBLE_STATE, IS_INIT, NEXT


def ensemble_weights(chunk: int, decay: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(w [chunk], W [chunk + 1]) float64: w_i = exp(-decay i) and their cumulative sums W_n = sum_{i < n} w_i."""
    w = torch.tensor([math.exp(-float(decay) * i) for i in range(int(chunk))], dtype=torch.float64)
    return w, torch.cat([torch.zeros(1, dtype=torch.float64), w.cumsum(0)])


def ensemble_step(chunk: torch.Tensor, reset: torch.Tensor, pending: torch.Tensor, count: torch.Tensor,
                  w: torch.Tensor, cum: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One period: chunk [B, k, A] (this step's predictions), reset [B] bool, pending [B, k - 1, A]
    and count [B, 1] int64 (the state) -> (command [B, A], next pending, next count).

    Row j of this chunk is the (n_j + 1)-th prediction for period t + j, n_j = min(count, k - 1 - j)
    the earlier ones (their weighted mean is pending[j]); it joins them with weight w[n_j]."""
    k = chunk.shape[1]
    n = torch.where(reset[:, None], torch.zeros_like(count), count)  # [B, 1]
    j = torch.arange(k, device=chunk.device)
    n_j = torch.minimum(n, (k - 1 - j)[None])  # [B, k] earlier predictions for period t + j
    w, cum = w.to(chunk.dtype), cum.to(chunk.dtype)
    earlier = torch.cat([pending, torch.zeros_like(chunk[:, :1])], dim=1)  # [B, k, A]: none yet for t + k - 1
    mean = (earlier * cum[n_j][..., None] + chunk * w[n_j][..., None]) / cum[n_j + 1][..., None]
    return mean[:, 0], mean[:, 1:], torch.clamp(n + 1, max=k - 1)


class TemporalEnsemble(TensorDictModuleBase):
    """The executed command `action` [16] from `action_chunk` [k, 16] (see the module docstring).

    in_keys [ACTION_CHUNK, IS_INIT, ENSEMBLE_STATE, ENSEMBLE_COUNT]; out_keys [ACTION, ("next",
    ENSEMBLE_STATE), ("next", ENSEMBLE_COUNT)]. A missing state (no primer) is an episode start.
    """

    def __init__(self, chunk: int, decay: float, size: int = 16):
        super().__init__()
        if int(chunk) < 2 or not abs(float(decay)) * (int(chunk) - 1) <= MAX_ENSEMBLE_EXPONENT:
            raise ValueError(f"TemporalEnsemble needs a chunk >= 2 and |decay| * (chunk - 1) <= "
                             f"{MAX_ENSEMBLE_EXPONENT:g} (finite weights), got {chunk}, {decay}")
        self.chunk, self.decay, self.size = int(chunk), float(decay), int(size)
        self.w, self.cum = ensemble_weights(self.chunk, self.decay)
        self.in_keys = [ACTION_CHUNK, IS_INIT, ENSEMBLE_STATE, ENSEMBLE_COUNT]
        self.out_keys = [ACTION, (NEXT, ENSEMBLE_STATE), (NEXT, ENSEMBLE_COUNT)]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        c = td.get(ACTION_CHUNK)
        lead = c.shape[:-2]
        c = c.reshape(-1, self.chunk, self.size)
        nb = c.shape[0]
        pending = td.get(ENSEMBLE_STATE, None)
        count = td.get(ENSEMBLE_COUNT, None)
        init = td.get(IS_INIT, None)
        reset = torch.ones(nb, dtype=torch.bool) if init is None or pending is None else init.reshape(nb).bool()
        pending = c.new_zeros(nb, self.chunk - 1, self.size) if pending is None else pending.reshape(nb, -1, self.size)
        count = torch.zeros(nb, 1, dtype=torch.int64) if count is None else count.reshape(nb, 1)
        action, pending, count = ensemble_step(c, reset, pending.to(c.dtype), count, self.w, self.cum)
        td.set(ACTION, action.reshape(*lead, self.size))
        td.set((NEXT, ENSEMBLE_STATE), pending.reshape(*lead, self.chunk - 1, self.size))
        td.set((NEXT, ENSEMBLE_COUNT), count.reshape(*lead, 1))
        return td

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """Primer of the ensemble's state (zeros; the count 0 makes the first step exact)."""
        return TensorDictPrimer(Composite({ENSEMBLE_STATE: Unbounded(shape=(self.chunk - 1, self.size)),
                                           ENSEMBLE_COUNT: Unbounded(shape=(1,), dtype=torch.int64)}),
                                expand_specs=True)
