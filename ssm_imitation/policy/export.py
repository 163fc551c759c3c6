"""A trained encoder's step as a `torch.export` program: the policy on a control PC with torch only.

    program = export_step(load_policy(run))            # torch.export.ExportedProgram
    torch.export.save(program, "policy.pt2")
    # on the control PC (torch only, no ssm_imitation, TorchRL or tensordict):
    step = torch.export.load("policy.pt2").module()
    state = [torch.zeros(s) for s in step.meta["state_shapes"]]   # or read policy.json
    action, *state = step(observation, is_init, *state)

The program takes plain tensors, batch B (`batch`, 1 by default): `observation` [B, 16] float32
(follower angles rad, then torques N*m), `is_init` [B, 1] bool (an episode starts: the state
restarts) and the encoder's state tensors in `state_keys` order, each [B, *shape] (zeros at the
start); it returns `action` [B, 16] (leader angles rad, torques N*m, physical units: the
normalisation is inside) and the next state, in the same order. With chunked prediction the
state ends with the temporal ensemble's (`recurrent_state_ensemble`, `..._count`) and the action
is the ensembled command, as in `ssm_imitation.policy.make_policy`. The numbers are those of the
encoder's step mode (tests compare the actions of whole episodes).

    python -m ssm_imitation.serve RUN_FOLDER --export OUT.pt2 [--batch B]

writes the program and `OUT.json` (`program_info`: state keys, shapes and dtypes, the run's
control period) instead of serving.
"""

from __future__ import annotations

import torch
from torch import nn

from ssm_imitation.keys import ENSEMBLE_COUNT, ENSEMBLE_STATE
from ssm_imitation.models.base import Encoder
from ssm_imitation.policy.ensemble import ensemble_step, ensemble_weights


def step_state_spec(encoder) -> dict:
    """The program's state: the encoder's, then, with chunked prediction, the temporal ensemble's
    (state key -> (shape per batch element, dtype; None = the model's float dtype))."""
    spec = dict(encoder.state_spec())
    if encoder.chunk > 1:
        spec[ENSEMBLE_STATE] = ((encoder.chunk - 1, encoder.act_dim), None)
        spec[ENSEMBLE_COUNT] = ((1,), torch.int64)
    return spec


class StepModule(nn.Module):
    """The executed step on plain tensors: (observation, is_init, *state) -> (action, *next state);
    an encoder with chunked prediction runs its temporal ensembling inside (`policy.ensemble`)."""

    def __init__(self, encoder):
        super().__init__()
        self.encoder = encoder.eval()
        self.state_keys = list(encoder.state_spec())
        w, cum = ensemble_weights(encoder.chunk, encoder.ensemble_decay)
        self.register_buffer("ensemble_w", w.to(encoder.float_dtype), persistent=False)
        self.register_buffer("ensemble_cum", cum.to(encoder.float_dtype), persistent=False)

    def forward(self, observation: torch.Tensor, is_init: torch.Tensor, *state: torch.Tensor):
        enc = self.encoder
        obs = observation.to(enc.float_dtype)
        reset = is_init.reshape(-1).to(torch.bool)
        n = len(self.state_keys)
        y, nxt = enc.export_step(enc.normalize_observation(obs), reset, dict(zip(self.state_keys, state[:n])))
        chunk = enc.denormalize_action(y, obs)
        rest = (nxt[k] for k in self.state_keys)
        if enc.chunk == 1:
            return (chunk[:, 0], *rest)
        action, pending, count = ensemble_step(chunk, reset, state[n], state[n + 1], self.ensemble_w, self.ensemble_cum)
        return (action, *rest, pending, count)


def example_inputs(encoder, batch: int = 1) -> tuple[torch.Tensor, ...]:
    """Zero inputs of the step program: observation [B, obs], is_init [B, 1] (True), the zero state."""
    state = [torch.zeros(batch, *shape, dtype=dtype or encoder.float_dtype)
             for shape, dtype in step_state_spec(encoder).values()]
    return (torch.zeros(batch, encoder.obs_dim, dtype=encoder.float_dtype), torch.ones(batch, 1, dtype=torch.bool),
            *state)


def export_step(encoder, batch: int = 1) -> torch.export.ExportedProgram:
    """The encoder's step mode as a `torch.export` program for batch `batch` (eval semantics: no dropout)."""
    if int(batch) < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    if not isinstance(encoder, Encoder):
        raise ValueError(f"only an encoder's step exports, not a {type(encoder).__name__} (a seed ensemble, "
                         "train.members > 1, does not yet)")
    with torch.no_grad():
        return torch.export.export(StepModule(encoder), example_inputs(encoder, int(batch)))


def program_info(encoder, batch: int = 1, control_period_s: float | None = None) -> dict:
    """What a control loop needs to drive the program: state keys, shapes and dtypes, and the period (s)."""
    spec = step_state_spec(encoder)
    return {"inputs": ["observation", "is_init", *spec], "outputs": ["action", *spec], "batch": int(batch),
            "obs_dim": encoder.obs_dim, "act_dim": encoder.act_dim,
            "state_shapes": {k: [int(batch), *shape] for k, (shape, _) in spec.items()},
            "state_dtypes": {k: str(dtype or encoder.float_dtype).removeprefix("torch.") for k, (_, dtype) in spec.items()},
            "control_period_s": control_period_s, "encoder": type(encoder).__name__}
