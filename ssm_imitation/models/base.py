"""Common TensorDict plumbing of the encoders: keys, modes, state, normalisation, primer.

An encoder maps `observation` [16] (follower pos rad, torque N*m) to `action` [16] (leader pos
rad, torque N*m, `horizon` steps ahead) in physical units. It reads `is_init` and its state
keys and writes `action` and ("next", state key); with `chunk` k > 1 it predicts the next k
periods and also writes `action_chunk` [k, 16] (row 0 is `action`; `policy.TemporalEnsemble`
turns the chunks into the executed command).

What the network outputs is the normalised target of `objective.target` (`set_action_base`):
the absolute leader signals, or the leader's motion relative to the follower, to which the
observation's follower signals are added back (`act_base`, a fixed linear map of the physical
observation, stored in the state dict like the normalisation).

The modes:

- step mode (default): batch [B] or []; the state is read for this step, the next one written;
- sequence mode (under `torchrl.modules.set_recurrent_mode(True)`): batch [B, T] (or [T]); the
  state is read at t = 0, ("next", state) is written for every t, `is_init` resets the state at
  the step where it is True (also inside a row, so one row may hold several episodes).

A missing state key means zeros (start of an episode).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.modules import recurrent_mode

from ssm_imitation.keys import ACTION, ACTION_CHUNK, IS_INIT, NEXT, OBSERVATION


class Encoder(TensorDictModuleBase):
    """Base of `Mamba`, `LSTM`, `Transformer`.

    Subclasses define `carries_state`, `state_spec()` and `_sequence()`; they may override
    `_step()` (default: `_sequence` with T = 1).
    """

    carries_state: bool

    def __init__(self, obs_dim: int, act_dim: int, chunk: int = 1, ensemble_decay: float = 0.0):
        super().__init__()
        if int(chunk) < 1 or not math.isfinite(float(ensemble_decay)):
            raise ValueError(f"chunk must be >= 1 period and ensemble_decay finite, got {chunk}, {ensemble_decay}")
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.chunk = int(chunk)  # periods predicted per step (1: the next one only)
        self.ensemble_decay = float(ensemble_decay)  # temporal ensembling weight exp(-m i) of the executed command
        self.out_dim = self.act_dim * self.chunk  # the network's output width
        self.register_buffer("obs_mean", torch.zeros(self.obs_dim))
        self.register_buffer("obs_std", torch.ones(self.obs_dim))
        self.register_buffer("act_mean", torch.zeros(self.out_dim))  # of the target (chunk rows, then channels)
        self.register_buffer("act_std", torch.ones(self.out_dim))
        # physical action = denormalised output + act_base @ physical observation (zeros: absolute targets)
        self.register_buffer("act_base", torch.zeros(self.act_dim, self.obs_dim))
        # execution-time bound of each commanded channel (physical units; +-inf = unbounded), see bound_actions
        self.register_buffer("act_lo", torch.full((self.act_dim,), -torch.inf))
        self.register_buffer("act_hi", torch.full((self.act_dim,), torch.inf))
        self.register_buffer("obs_clip", torch.tensor(torch.inf))  # execution-time bound of the normalised inputs (stds)
        keys = list(self.state_spec())
        self.in_keys = [OBSERVATION, IS_INIT, *keys]
        self.out_keys = [ACTION, *([ACTION_CHUNK] if self.chunk > 1 else []), *[(NEXT, k) for k in keys]]

    # -- subclass interface -------------------------------------------------------------
    def state_spec(self) -> dict[str, tuple[tuple[int, ...], torch.dtype | None]]:
        """State key -> (shape per batch element, dtype; None = the model's float dtype)."""
        raise NotImplementedError

    def _sequence(self, x: torch.Tensor, reset: torch.Tensor, state: dict[str, torch.Tensor]):
        """x [B, T, obs] normalised, reset [B, T] bool, state at t = 0 ([B, ...]).

        Returns the normalised output [B, T, out_dim] and the next state of every step ([B, T, ...]).
        """
        raise NotImplementedError

    def _step(self, x: torch.Tensor, reset: torch.Tensor, state: dict[str, torch.Tensor]):
        """x [B, obs] normalised, reset [B] bool, state [B, ...] -> output [B, out_dim], next state."""
        y, nxt = self._sequence(x[:, None], reset[:, None], state)
        return y[:, 0], {k: v[:, 0] for k, v in nxt.items()}

    def export_step(self, x: torch.Tensor, reset: torch.Tensor, state: dict[str, torch.Tensor]):
        """`_step` in ops that `torch.export` traces (no data-dependent branch, no numba); the same
        numbers. Used by `ssm_imitation.policy.export`."""
        return self._step(x, reset, state)

    # buffers a checkpoint may lack (written before they existed): their defaults mean "unbounded"
    OPTIONAL_BUFFERS = ("act_lo", "act_hi", "obs_clip", "act_base")

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                              error_msgs):
        for name in self.OPTIONAL_BUFFERS:
            state_dict.setdefault(prefix + name, getattr(self, name).detach().clone())
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                                      error_msgs)

    # -- normalisation ------------------------------------------------------------------
    def set_normalization(self, obs_mean, obs_std, act_mean, act_std) -> None:
        """Store the per-signal statistics: of the observation [obs_dim] and of the target [out_dim]
        (chunk rows, then channels; the motion relative to the follower where `act_base` is set;
        physical units)."""
        for name, value, dim in (("obs_mean", obs_mean, self.obs_dim), ("obs_std", obs_std, self.obs_dim),
                                 ("act_mean", act_mean, self.out_dim), ("act_std", act_std, self.out_dim)):
            value = torch.as_tensor(value, dtype=getattr(self, name).dtype)
            if value.shape != (dim,):
                raise ValueError(f"{name} must have shape [{dim}], got {list(value.shape)}")
            if not torch.isfinite(value).all() or (name.endswith("std") and (value <= 0).any()):
                raise ValueError(f"{name} must be finite (and > 0 for a std): {value.tolist()}")
            getattr(self, name).copy_(value)

    def set_action_base(self, base: torch.Tensor) -> None:
        """The linear map [act_dim, obs_dim] from the physical observation that is added to every
        denormalised output row (zeros: absolute targets; `train.objective.action_base`)."""
        base = torch.as_tensor(base, dtype=self.act_base.dtype)
        if base.shape != self.act_base.shape or not bool(torch.isfinite(base).all()):
            raise ValueError(f"the action base must be finite with shape {list(self.act_base.shape)}, got "
                             f"{list(base.shape)}")
        self.act_base.copy_(base)

    def bound_actions(self, lo: torch.Tensor, hi: torch.Tensor) -> None:
        """Bound every commanded channel to [lo, hi] (physical units, [act_dim] each) in eval mode (execution
        and offline evaluation), so that a command can never run away; training sees the raw output."""
        lo, hi = (torch.as_tensor(v, dtype=self.act_lo.dtype) for v in (lo, hi))
        if lo.shape != (self.act_dim,) or hi.shape != (self.act_dim,) or not bool((lo <= hi).all()):
            raise ValueError(f"action bounds must be [{self.act_dim}] each with lo <= hi")
        self.act_lo.copy_(lo)
        self.act_hi.copy_(hi)

    def clip_inputs(self, stds: float) -> None:
        """Clip the normalised inputs to +- `stds` in eval mode (execution, offline evaluation)."""
        if not stds > 0:
            raise ValueError(f"the input clip must be > 0 (normalised units), got {stds}")
        self.obs_clip.fill_(float(stds))

    def normalize_action(self, action: torch.Tensor) -> torch.Tensor:
        """Physical action -> the normalised signals the loss compares: `action` [..., act_dim] (the
        next period: chunk row 0) or [..., chunk, act_dim]. Without the base: the loss compares
        differences, in which the follower's share cancels."""
        rows = 1 if action.ndim < 2 or action.shape[-2:] != (self.chunk, self.act_dim) else self.chunk
        mean, std = self.act_mean[:rows * self.act_dim], self.act_std[:rows * self.act_dim]
        if rows > 1:
            mean, std = mean.view(rows, self.act_dim), std.view(rows, self.act_dim)
        return (action - mean) / std

    def normalize_observation(self, obs: torch.Tensor) -> torch.Tensor:
        """Physical observation -> the network's input scale (within +- `clip_inputs` in eval mode)."""
        x = (obs - self.obs_mean) / self.obs_std
        return x if self.training else torch.maximum(torch.minimum(x, self.obs_clip), -self.obs_clip)

    def denormalize_action(self, y: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """The network's output [..., out_dim] and the physical observation [..., obs_dim] -> the
        physical action [..., chunk, act_dim] (rad, N*m), within `bound_actions` in eval mode."""
        a = (y * self.act_std + self.act_mean).unflatten(-1, (self.chunk, self.act_dim))
        a = a + (obs.to(a.dtype) @ self.act_base.T).unsqueeze(-2)  # exact zeros for absolute targets
        return a if self.training else torch.maximum(torch.minimum(a, self.act_hi), self.act_lo)

    # -- TorchRL plumbing ---------------------------------------------------------------
    @property
    def float_dtype(self) -> torch.dtype:
        """The dtype of the model's floats (follows `.double()` / `.float()`)."""
        return self.obs_mean.dtype

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """A `TensorDictPrimer` that adds the zero state keys to an env's reset/step specs."""
        specs = {k: Unbounded(shape=shape, dtype=dtype or self.float_dtype)
                 for k, (shape, dtype) in self.state_spec().items()}
        return TensorDictPrimer(Composite(specs), expand_specs=True)

    def _read_state(self, td: TensorDictBase, batch: int, first_step: bool) -> dict[str, torch.Tensor]:
        """State tensors [batch, ...] (zeros where a key is missing); `first_step`: of t = 0 only."""
        state = {}
        for k, (shape, dtype) in self.state_spec().items():
            value = td.get(k, None)
            dtype = dtype or self.float_dtype
            if value is None:
                state[k] = torch.zeros(batch, *shape, dtype=dtype, device=self.obs_mean.device)
                continue
            if tuple(value.shape[td.ndim:]) != tuple(shape):
                raise ValueError(f"state {k!r} has shape {list(value.shape)}, expected batch {list(td.shape)} + {list(shape)}")
            if first_step:
                value = value[:, 0] if td.ndim == 2 else value[:1]
            state[k] = value.reshape(batch, *shape).to(dtype)
        return state

    def sequence(self, obs: torch.Tensor, is_init: torch.Tensor, state: dict[str, torch.Tensor] | None = None
                 ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Sequence mode on plain tensors (the trainer's path: no tensordict per call): the physical
        observation [B, T, obs_dim], is_init [B, T] (or [B, T, 1]) and the state at t = 0 (key ->
        [B, ...]; missing: zeros) -> (the physical actions [B, T, chunk, act_dim], key -> the state
        after every step [B, T, ...]). The same numbers as `forward` in sequence mode."""
        if obs.ndim != 3 or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"sequence expects an observation [B, T, {self.obs_dim}], got {list(obs.shape)}")
        nb, nt = obs.shape[:2]
        init = {}
        for k, (shape, dtype) in self.state_spec().items():
            value = (state or {}).get(k)
            dtype = dtype or self.float_dtype
            if value is None:
                init[k] = torch.zeros(nb, *shape, dtype=dtype, device=self.obs_mean.device)
            elif tuple(value.shape) != (nb, *shape):
                raise ValueError(f"state {k!r} has shape {list(value.shape)}, expected {[nb, *shape]}")
            else:
                init[k] = value.to(dtype)
        return self._sequence_pass(obs, is_init.reshape(nb, nt).to(torch.bool), init)

    def _sequence_pass(self, obs, reset, state):
        """obs [B, T, obs_dim] physical, reset [B, T] bool, state at t = 0 -> (actions [B, T, chunk, act_dim], traces)."""
        y, nxt = self._sequence(self.normalize_observation(obs.to(self.float_dtype)), reset, state)
        return self.denormalize_action(y, obs), nxt

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        obs = td.get(OBSERVATION)
        is_init = td.get(IS_INIT, None)
        if obs.shape[-1] != self.obs_dim:
            raise ValueError(f"{OBSERVATION} has {obs.shape[-1]} values, the encoder expects {self.obs_dim}")
        if is_init is None:
            raise KeyError(f"the encoder needs {IS_INIT!r} (TorchRL's InitTracker adds it)")
        is_init = is_init.reshape(obs.shape[:-1]).to(torch.bool)
        if recurrent_mode():
            if td.ndim not in (1, 2):
                raise ValueError(f"sequence mode expects a tensordict of batch [B, T] or [T], got {list(td.shape)}")
            nb, nt = tuple(td.shape) if td.ndim == 2 else (1, td.shape[0])
            a, nxt = self._sequence_pass(obs.reshape(nb, nt, -1), is_init.reshape(nb, nt),
                                         self._read_state(td, nb, first_step=True))
        else:
            nb = td.numel()
            state = self._read_state(td, nb, first_step=False)
            x = self.normalize_observation(obs.to(self.float_dtype)).reshape(nb, -1)
            y, nxt = self._step(x, is_init.reshape(nb), state)
            a = self.denormalize_action(y, obs.reshape(nb, -1))
        a = a.reshape(*td.shape, self.chunk, self.act_dim)
        td.set(ACTION, a[..., 0, :])
        if self.chunk > 1:
            td.set(ACTION_CHUNK, a)
        for k, (shape, _) in self.state_spec().items():
            td.set((NEXT, k), nxt[k].reshape(*td.shape, *shape))
        return td

