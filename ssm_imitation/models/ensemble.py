"""A seed ensemble: encoders of one config trained from other seeds, executed as their mean.

`train.members` k > 1 trains k encoders (member i from training seed s * k + i, s the run's
training seed; the same demonstrations, split and normalisation) and executes them as one policy
(bagging, Breiman 1996): every member runs on the observation with its own state, under the
nested keys ("member<i>", <state key>), and the command is the mean of the members' commands
(their `action_chunk` too, which the temporal ensemble then weighs as for one model). Step and
sequence mode are the members'. The normalisation (identical in every member) is member 0's.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite
from torchrl.envs import TensorDictPrimer

from ssm_imitation.keys import ACTION, ACTION_CHUNK, IS_INIT, NEXT, OBSERVATION
from ssm_imitation.models.base import Encoder


def member_key(i: int) -> str:
    """The tensordict key under which member i keeps its state."""
    return f"member{i}"


class SeedEnsemble(TensorDictModuleBase):
    """The mean `action` (and `action_chunk`) of `members`, encoders of one class and shape."""

    def __init__(self, members: Sequence[Encoder]):
        super().__init__()
        if len(members) < 2 or any(type(m) is not type(members[0]) for m in members):
            raise ValueError("a seed ensemble needs at least 2 encoders of one class")
        first = members[0]
        if any((m.chunk, m.obs_dim, m.act_dim) != (first.chunk, first.obs_dim, first.act_dim) for m in members):
            raise ValueError("the members of a seed ensemble must share chunk, obs_dim and act_dim")
        self.members = torch.nn.ModuleList(members)
        self.chunk, self.ensemble_decay = first.chunk, first.ensemble_decay
        self.obs_dim, self.act_dim, self.carries_state = first.obs_dim, first.act_dim, first.carries_state
        self._keys = [list(m.state_spec()) for m in members]
        nested = [(member_key(i), k) for i, keys in enumerate(self._keys) for k in keys]
        self.in_keys = [OBSERVATION, IS_INIT, *nested]
        self.out_keys = [ACTION, *([ACTION_CHUNK] if self.chunk > 1 else []), *[(NEXT, *k) for k in nested]]

    @property
    def label(self) -> str:
        """The name of a report's row: e.g. "Mamba x3"."""
        return f"{type(self.members[0]).__name__} x{len(self.members)}"

    # what the evaluations read of an encoder: member 0's normalisation (every member's)
    @property
    def obs_mean(self) -> torch.Tensor:
        return self.members[0].obs_mean

    @property
    def obs_std(self) -> torch.Tensor:
        return self.members[0].obs_std

    @property
    def float_dtype(self) -> torch.dtype:
        return self.members[0].float_dtype

    def normalize_action(self, action: torch.Tensor) -> torch.Tensor:
        return self.members[0].normalize_action(action)

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """Every member's zero state (its own primer's specs) under its key, for a TorchRL env
        (`policy.policy_primers`)."""
        specs = {member_key(i): m.make_tensordict_primer().primers for i, m in enumerate(self.members)}
        return TensorDictPrimer(Composite(specs), expand_specs=True)

    def sequence(self, obs: torch.Tensor, is_init: torch.Tensor, state: dict | None = None) -> tuple[torch.Tensor, dict]:
        """`Encoder.sequence` of every member (its state at t = 0 under `member_key(i)`): the mean of
        their physical actions [B, T, chunk, act_dim], and member_key(i) -> member i's traces."""
        preds, traces = [], {}
        for i, member in enumerate(self.members):
            pred, traces[member_key(i)] = member.sequence(obs, is_init, (state or {}).get(member_key(i)))
            preds.append(pred)
        return torch.stack(preds).mean(0), traces

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        actions, chunks = [], []
        for i, (member, keys) in enumerate(zip(self.members, self._keys)):
            sub = TensorDict({OBSERVATION: td.get(OBSERVATION), IS_INIT: td.get(IS_INIT)}, td.batch_size)
            for k in keys:
                value = td.get((member_key(i), k), None)
                if value is not None:
                    sub.set(k, value)
            out = member(sub)
            actions.append(out.get(ACTION))
            if self.chunk > 1:
                chunks.append(out.get(ACTION_CHUNK))
            for k in keys:
                td.set((NEXT, member_key(i), k), out.get((NEXT, k)))
        td.set(ACTION, torch.stack(actions).mean(0))
        if self.chunk > 1:
            td.set(ACTION_CHUNK, torch.stack(chunks).mean(0))
        return td
