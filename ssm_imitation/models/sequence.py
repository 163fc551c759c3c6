"""Running an encoder over whole sequences (sequence mode) and carrying its state between chunks."""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.modules import set_recurrent_mode

from ssm_imitation.keys import IS_INIT, OBSERVATION


def state_keys(model) -> list:
    """The encoder's recurrent state keys (its in_keys other than observation and is_init)."""
    return [k for k in model.in_keys if k not in (OBSERVATION, IS_INIT)]


def run_sequence(model, obs: torch.Tensor, is_init: torch.Tensor, state: dict | None = None) -> TensorDict:
    """One sequence-mode pass over [B, T] steps; `state` (state key -> [B, ...]) is read at t=0."""
    td = TensorDict({OBSERVATION: obs, IS_INIT: is_init}, batch_size=obs.shape[:2])
    for key, value in (state or {}).items():
        td[key] = value.unsqueeze(1).expand(value.shape[0], obs.shape[1], *value.shape[1:])
    with set_recurrent_mode(True):
        return model(td)


def last_state(traces: dict) -> dict:
    """The state after the last step of a pass (`Encoder.sequence`'s traces), detached, to carry
    into the next chunk."""
    return {k: v[:, -1].detach() for k, v in traces.items()}


def eval_pass(model, obs: torch.Tensor, is_init: torch.Tensor) -> TensorDict:
    """One whole-sequence pass in eval mode, no gradient (the model's mode is restored)."""
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            return run_sequence(model, obs, is_init)
    finally:
        model.train(was_training)
