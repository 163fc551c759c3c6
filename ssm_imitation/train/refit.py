"""The head refit (`objective.refit_head`): the last linear layer of an encoder's head set to the
least-squares solution of the teacher-forced loss, after training.

Dropout before a linear layer trains it as a ridge regression (Wager, Wang and Liang, "Dropout
training as adaptive regularization", 2013): the fitted outputs shrink toward the targets' mean.
In eval mode the dropout is off but the shrunk weights stay, and a policy whose outputs are its
motion moves slower than the demonstrations it learned from. The refit keeps every other weight
and solves for the last layer on the features the network computes in eval mode: the same
squared error the training minimised (normalised signals, the chunk's rows, the loss weights of
`LossPlan`), on the fitting demonstrations, teacher-forced (pass 1 of a `rollout`).

`outputs` (`objective.refit_head`): "all" refits every output, "arm_angles" only the arm's joint
angles of each chunk row, the motion the dropout damped; the gripper and the torques keep their
trained weights. Least squares solves each output on its own, so an output refit under either
gets the same weights.
"""

from __future__ import annotations

import torch
from torch import nn

from ssm_imitation.data.batching import EpisodeBatch
from ssm_imitation.models.sequence import eval_pass
from ssm_imitation.train.objective import ARM_ANGLES

OUTPUTS = {"all": slice(None), "arm_angles": ARM_ANGLES}  # refit_head's choices: the outputs of a chunk row it sets


def last_linear(model) -> nn.Linear:
    """The layer the refit sets: `model.head`, or its last module (a Sequential ending in a Linear)."""
    head = model.head
    layer = head[-1] if isinstance(head, nn.Sequential) else head
    if not isinstance(layer, nn.Linear):
        raise TypeError(f"{type(model).__name__}'s head does not end in a Linear layer: {type(layer).__name__}")
    return layer


def refit_head(model, batch: EpisodeBatch, weights: torch.Tensor | None = None, outputs: str = "all") -> None:
    """Set the last layer of `model`'s head to the weighted least-squares fit of the normalised
    targets of `batch` (whole episodes; `weights` [B, T, chunk] or None) on its inputs in eval
    mode; each chunk row on the steps that have it, its `outputs` (a key of OUTPUTS) only."""
    if outputs not in OUTPUTS:
        raise ValueError(f"refit outputs must be one of {', '.join(OUTPUTS)}, got {outputs!r}")
    layer = last_linear(model)
    inputs = []
    hook = layer.register_forward_hook(lambda _, args, __: inputs.append(args[0].detach()))
    try:
        eval_pass(model, batch.obs, batch.is_init)
    finally:
        hook.remove()
    with torch.no_grad():  # what the network's output must be: the target less the follower share, normalised
        goal = model.normalize_action(batch.targets - (batch.obs @ model.act_base.T).unsqueeze(-2))
    # solved on the CPU in float64 by SVD (gelsd): a final LayerNorm makes the inputs and the bias
    # column linearly dependent, which the SVD's minimum-norm solution handles
    cpu = torch.device("cpu")
    nb, nt = batch.obs.shape[:2]
    z = inputs[0].reshape(nb, nt, -1).to(cpu, torch.float64)
    z = torch.cat([z, torch.ones(nb, nt, 1, dtype=z.dtype)], dim=-1)  # the bias column
    goal, masks = goal.to(cpu, torch.float64), batch.masks.to(cpu)
    a, cols = model.act_dim, OUTPUTS[outputs]
    weight = layer.weight.detach().to(cpu, torch.float64, copy=True)
    bias = layer.bias.detach().to(cpu, torch.float64, copy=True)
    for j in range(model.chunk):
        rows = masks[:, :, j]
        w = torch.ones(int(rows.sum()), 1, dtype=z.dtype) if weights is None \
            else weights[:, :, j][rows].to(cpu, torch.float64)[:, None]
        sol = torch.linalg.lstsq(z[rows] * w.sqrt(), goal[:, :, j][rows][:, cols] * w.sqrt(), driver="gelsd").solution
        weight[j * a:(j + 1) * a][cols], bias[j * a:(j + 1) * a][cols] = sol[:-1].T, sol[-1]  # sol: [features + 1, outputs]
    with torch.no_grad():
        layer.weight.copy_(weight)
        layer.bias.copy_(bias)
