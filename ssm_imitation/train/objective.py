"""What an encoder is trained to predict, and on which loop (config group `objective`).

- `target`: "absolute" (the paper's: the leader's angles and torques `horizon` periods ahead),
  "motion": the leader relative to the follower now, leader(t + h) - follower(t) for the angles
  and leader(t + h) + follower(t) for the torques (the action-reaction channel drives
  tau_l + tau_f to 0), or "motion_angles": the angles so and the torques absolute (a commanded
  torque relative to the one felt makes the force channel hold whatever force it feels, an
  integrator of the grip). Each normalised by the statistics of that difference. The executed
  command adds the follower back: the model holds the map as `act_base`
  (`Encoder.set_action_base`), so a checkpoint is self-contained and every executor gives the
  same command.
- `chunk` (a model argument, interpolated from `objective.chunk`): the next k periods predicted at
  once, executed through temporal ensembling (`ssm_imitation.policy.ensemble`).
- `rollout` R: the loss through the closed loop (the autoregressive learning of Sasagawa, Sakaino
  and Tsuji, 2021). The sequence pass runs R times; in pass r + 1 the follower's arm angles at
  t + h are the command of pass r at t (the bilateral controller makes the follower follow its
  command; the gripper, held by the object when grasping, and the torques stay as recorded). So
  pass r sees, at every step, a chain of r of its own commands since the recorded state, the
  gradient runs through the chain, and the loss weighs every pass alike. R = 1 is teacher forcing.
- `keyframe_weight` w: the loss of a step is weighted 1 + w * s_t, s_t the change of the leader's
  arm velocity at the target (|a_t| over its mean over the fitting demos, capped at 4): the steps
  where the motion changes (a grasp, a stop, a reversal), which a policy that copies the follower
  cannot predict, count more (after Wen et al., keyframe-focused imitation, 2021). 0 = off.
- `refit_head` (none, all, arm_angles; absent: none): after training, the head's last layer
  refit by least squares (`train/refit.py`), undoing the shrinkage that output dropout trains
  into it: every output, or only the arm's joint angles (the gripper and the torques as trained).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch

from ssm_imitation.keys import ACTION, ACTION_CHUNK, ACTION_SIGNALS, N_AXES, OBSERVATION, POS, TORQUE

TARGETS = ("absolute", "motion", "motion_angles")
ARM_ANGLES = slice(0, N_AXES - 1)  # observation / action channels of the arm's joint angles (rad)
KEYFRAME_CAP = 4.0  # the most a step's motion change counts, in multiples of its mean


def action_base(target: str, obs_signals: Sequence[str]) -> torch.Tensor:
    """[16, obs] the map from the physical observation added to the network's denormalised output:
    zeros for absolute targets; for motion targets +1 from each follower angle to the leader's and
    (not for motion_angles) -1 from each follower torque to the leader's, where the observation
    holds them."""
    signals = list(obs_signals)
    base = torch.zeros(N_AXES * len(ACTION_SIGNALS), N_AXES * len(signals))
    if target == "absolute":
        return base
    if target not in TARGETS:
        raise ValueError(f"objective.target must be one of {TARGETS}, got {target!r}")
    if POS not in signals:
        raise ValueError(f"objective.target={target} needs the follower angles in the observation (collect.obs_signals)")
    for out, (signal, sign) in enumerate(((POS, 1.0), (TORQUE, -1.0))):
        if signal in signals and (signal == POS or target == "motion"):
            i = signals.index(signal)
            base[out * N_AXES:(out + 1) * N_AXES, i * N_AXES:(i + 1) * N_AXES] = sign * torch.eye(N_AXES)
    return base


def target_stats(episodes, horizon: int, chunk: int, base: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(mean, std) [chunk * 16] of the training target, chunk row j = the leader at t + horizon + j
    less `base` @ observation(t), over every step that has it (physical units)."""
    rows = []
    for j in range(chunk):
        parts = []
        for ep in episodes:
            n = int(ep.batch_size[0]) - horizon - j
            if n > 0:
                parts.append(ep[ACTION][horizon + j:] - ep[OBSERVATION][:n] @ base.T)
        rows.append(torch.cat(parts))
    return (torch.cat([r.mean(0) for r in rows]), torch.cat([r.std(0, unbiased=False) for r in rows]))


def predicted_chunk(model, out) -> torch.Tensor:
    """The physical prediction [B, T, chunk, 16] of a sequence pass's output tensordict."""
    return out[ACTION_CHUNK] if model.chunk > 1 else out[ACTION].unsqueeze(-2)


def closed_loop_inputs(obs: torch.Tensor, command: torch.Tensor, horizon: int) -> torch.Tensor:
    """Inputs [B, T, obs] whose follower arm angles at t + horizon are the command [B, T, 16]
    (physical) of step t; the first `horizon` steps, the gripper and the torques as recorded."""
    fed = obs.clone()
    fed[:, horizon:, ARM_ANGLES] = command[:, :-horizon, ARM_ANGLES]
    return fed


def keyframe_weights(targets: torch.Tensor, masks: torch.Tensor, weight: float, scale: float) -> torch.Tensor | None:
    """[B, T, chunk] loss weights 1 + weight * s (see the module docstring) from the physical
    targets [B, T, chunk, 16]: s = |second difference of the arm angles| / `scale`, capped; None
    for weight 0."""
    if weight <= 0:
        return None
    arm = targets[..., ARM_ANGLES]
    acc = torch.zeros(targets.shape[:-1], dtype=targets.dtype, device=targets.device)
    acc[:, 1:-1] = (arm[:, 2:] - 2 * arm[:, 1:-1] + arm[:, :-2]).norm(dim=-1)
    valid = masks.clone()
    valid[:, 1:-1] &= masks[:, 2:] & masks[:, :-2]
    acc = torch.where(valid, acc, torch.zeros_like(acc))
    return 1.0 + float(weight) * (acc / scale).clamp(max=KEYFRAME_CAP)


def keyframe_scale(episodes, horizon: int) -> float:
    """The mean |second difference| of the leader's arm angles (rad per period^2) over the demos."""
    vals = []
    for ep in episodes:
        arm = ep[ACTION][horizon:, ARM_ANGLES]
        if len(arm) >= 3:
            vals.append((arm[2:] - 2 * arm[1:-1] + arm[:-2]).norm(dim=-1))
    return float(torch.cat(vals).mean().clamp_min(1e-9)) if vals else 1.0


@dataclass(frozen=True)
class LossPlan:
    """How a batch's loss is taken: `horizon` (periods ahead), `rollout` (sequence passes through the
    closed loop), `keyframe_weight` and its `keyframe_scale` (rad per period^2)."""

    horizon: int
    rollout: int = 1
    keyframe_weight: float = 0.0
    keyframe_scale: float = 1.0

    def weights(self, targets: torch.Tensor, masks: torch.Tensor) -> torch.Tensor | None:
        """[B, T, chunk] the loss weights of a whole batch's targets (None: alike)."""
        return keyframe_weights(targets, masks, self.keyframe_weight, self.keyframe_scale)

    @classmethod
    def of(cls, objective, horizon: int, fit) -> LossPlan:
        """The plan of an `objective` config section (None: teacher-forced, unweighted) on the fitting demos."""
        if objective is None:
            return cls(int(horizon))
        weight = float(objective.get("keyframe_weight", 0.0))
        return cls(int(horizon), int(objective.rollout), weight, keyframe_scale(fit, int(horizon)) if weight > 0 else 1.0)


def squared_error(model, pred: torch.Tensor, targets: torch.Tensor, masks: torch.Tensor,
                  weights: torch.Tensor | None = None) -> tuple[torch.Tensor, float]:
    """(sum of the (weighted) squared errors on normalised signals over the masked rows, their
    weight in values): pred and targets [B, T, chunk, 16] physical, masks (and weights) [B, T, chunk]."""
    diff = (model.normalize_action(pred) - model.normalize_action(targets)).pow(2)
    if weights is not None:
        diff = diff * weights[..., None]
    # where, not indexing: the same sum without a gather and its scatter in the backward
    total = torch.where(masks[..., None], diff, diff.new_zeros(())).sum()
    return total, float(masks.sum() if weights is None else weights[masks].sum()) * diff.shape[-1]


def objective_loss(model, obs: torch.Tensor, is_init: torch.Tensor, state: dict, targets: torch.Tensor,
                   masks: torch.Tensor, weights: torch.Tensor | None, plan: LossPlan) -> tuple[torch.Tensor, float, list]:
    """The loss of one chunk of steps: `plan.rollout` sequence passes from `state`, each on the
    inputs the previous pass's commands make (`closed_loop_inputs`), the rows weighted by `weights`
    (`LossPlan.weights` of the batch; None: alike); returns (summed squared error, its weight in
    values, the passes' `Encoder.sequence` outputs: (physical actions [B, T, chunk, 16], state traces))."""
    se, n, passes = 0.0, 0.0, []
    x = obs
    for r in range(plan.rollout):
        pred, traces = model.sequence(x, is_init, state)
        e, m = squared_error(model, pred, targets, masks, weights)
        se, n = se + e, n + m
        passes.append((pred, traces))
        if r + 1 < plan.rollout:
            x = closed_loop_inputs(obs, pred[..., 0, :], plan.horizon)
    return se, n, passes
