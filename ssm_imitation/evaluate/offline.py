"""Offline evaluation on the test demos (paper IV-B, Table I).

The model reads each test demo's follower `observation` and predicts the leader's angles and
torques `horizon` steps ahead; the error is taken against the recording on every step that has a
target. As in the paper's Table I the RMSE joins angles (rad) and torques (N*m) in one number
(the 16 channels together, physical units); it is also given for angles and torques apart and on
normalised signals (the training loss's scale). Each is the mean +/- sample std over test trials
(std None for a single trial).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from ssm_imitation.data.batching import make_batch
from ssm_imitation.evaluate.state_response import state_responses
from ssm_imitation.keys import ACTION, EPISODE, N_AXES, TIME
from ssm_imitation.models.sequence import eval_pass

PREDICTION_PNG = "figures/offline_prediction.png"


def _stats(per_trial: list[float]) -> dict:
    a = np.asarray(per_trial, dtype=float)
    return {"mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else None,
            "per_trial": [float(x) for x in a]}


def evaluate_offline(model, demos, run_dir: str | Path | None = None, *, horizon: int) -> dict:
    """RMSE of `model` predicting the leader `horizon` model steps ahead (train.horizon) on `demos`'
    test split; with `run_dir`, also the prediction figure.

    Returns {"n_trials", "episodes", "horizon_steps", "rmse" (rad and N*m together), "rmse_pos_rad",
    "rmse_torque_nm", "rmse_normalised"}, each RMSE as {"mean", "std", "per_trial"}, and for Mamba
    "state_response" (evaluate/state_response.py).
    """
    horizon = int(horizon)
    episodes = demos.episodes("test")
    if not episodes:
        raise ValueError("the demonstration set has no test episodes")
    batch = make_batch(episodes, horizon)
    out = eval_pass(model, batch.obs, batch.is_init)
    pred = out[ACTION]
    with torch.no_grad():
        norm_err = model.normalize_action(pred) - model.normalize_action(batch.target)
    err = pred - batch.target
    rows: dict[str, list[float]] = {"rmse": [], "rmse_pos_rad": [], "rmse_torque_nm": [], "rmse_normalised": []}
    for i in range(len(episodes)):
        m = batch.mask[i]
        e = err[i, m]
        rows["rmse"].append(float(e.pow(2).mean().sqrt()))
        rows["rmse_pos_rad"].append(float(e[:, :N_AXES].pow(2).mean().sqrt()))
        rows["rmse_torque_nm"].append(float(e[:, N_AXES:].pow(2).mean().sqrt()))
        rows["rmse_normalised"].append(float(norm_err[i, m].pow(2).mean().sqrt()))
    ids = [int(ep[EPISODE][0]) for ep in episodes]
    result = {"n_trials": len(episodes), "episodes": ids, "horizon_steps": horizon,
              **{k: _stats(v) for k, v in rows.items()}}
    if run_dir is not None:
        from ssm_imitation.report.figures import plot_prediction

        n = batch.lengths[0] - horizon
        t = episodes[0][TIME][horizon:, 0].numpy()  # time of the predicted (target) step, s
        plot_prediction(t, batch.target[0, :n].numpy(), pred[0, :n].numpy(),
                        f"test demo {ids[0]}: leader predicted {horizon} step(s) ahead, RMSE {rows['rmse'][0]:.3f}",
                        Path(run_dir) / PREDICTION_PNG)
        result["figure"] = PREDICTION_PNG
    states = state_responses(model, episodes, run_dir, passed=(batch, out))
    if states is not None:
        result["state_response"] = states
    return result
