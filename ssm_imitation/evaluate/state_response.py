"""The paper's state-response analysis (Fig. "Time responses of variables in state space").

For a Mamba encoder: the SSM state h_t [n_blocks, d_inner, d_state] over the test demos, how much
it varies over time within a trial and between trials at the same time (the paper reads a small
between-trial spread as a state that does not reflect the trials' differences), and the
diagonal of A (fixed, or where learning took it from its initial -1).
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDict

from ssm_imitation.data.batching import EpisodeBatch, make_batch
from ssm_imitation.keys import MAMBA_SSM, NEXT, TIME
from ssm_imitation.models.sequence import eval_pass, state_keys

STATE_PNG = "figures/state_response.png"
N_CHANNELS_PLOTTED = 4  # inner channels of block 0 drawn per state axis


def state_responses(model, episodes: list[TensorDict], run_dir: str | Path | None = None,
                    passed: tuple[EpisodeBatch, TensorDict] | None = None) -> dict | None:
    """Spread of h over time and between trials, and A per state axis; None for non-Mamba models.

    Returns {"std_over_time", "std_between_trials", "mean_abs"} (dimensionless, like h; means over
    blocks, channels and state axes; between-trial spread over the steps all trials have), and
    "a_per_axis": {"mean", "min", "max"} of A over blocks and channels for each state axis (1/step).
    With `run_dir`, also the figure STATE_PNG. `passed`: (batch, eval_pass output) of these
    episodes, when the caller has already run them.
    """
    if MAMBA_SSM not in state_keys(model):
        return None
    if passed is None:
        batch = make_batch(episodes, horizon=1)
        passed = batch, eval_pass(model, batch.obs, batch.is_init)
    h, lengths = passed[1][NEXT, MAMBA_SSM], passed[0].lengths  # h [B, T, n_blocks, d_inner, d_state], padded
    common = min(lengths)
    over_time = torch.stack([h[i, :n].std(dim=0).mean() for i, n in enumerate(lengths)]).mean()
    between = h[:, :common].std(dim=0).mean() if len(lengths) > 1 else torch.tensor(float("nan"))
    a = torch.stack([blk.A.detach() for blk in model.blocks])  # [n_blocks, d_inner, d_state]
    a_axes = a.reshape(-1, a.shape[-1])
    result = {
        "std_over_time": float(over_time),
        "std_between_trials": float(between) if len(lengths) > 1 else None,
        "mean_abs": float(torch.stack([h[i, :n].abs().mean() for i, n in enumerate(lengths)]).mean()),
        "a_per_axis": {"mean": a_axes.mean(0).tolist(), "min": a_axes.min(0).values.tolist(),
                       "max": a_axes.max(0).values.tolist()},
    }
    if run_dir is not None:
        from ssm_imitation.report.figures import plot_state_response

        times = [ep[TIME][:, 0].numpy() for ep in episodes]
        traces = [h[i, :n, 0, :N_CHANNELS_PLOTTED].numpy() for i, n in enumerate(lengths)]
        plot_state_response(times, traces, result["a_per_axis"]["mean"], Path(run_dir) / STATE_PNG)
        result["figure"] = STATE_PNG
    return result
