"""Figures of a run (matplotlib, Agg backend), each written atomically as a PNG.

Their margins are fixed (`fig.subplots_adjust`), not computed by a layout engine or a tight bounding
box: each of those draws the figure once more, which cost more than the figure itself (a study
writes a few per run).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ssm_imitation.files import atomic_path  # noqa: E402
from ssm_imitation.keys import N_AXES  # noqa: E402

AXIS_NAMES = [f"joint {i}" for i in range(1, N_AXES)] + ["gripper"]


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)
    return path


def plot_loss_curve(history: list[dict], path: str | Path) -> Path:
    """Training and validation loss (normalised MSE) against epoch, log scale."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    epochs = [h["epoch"] for h in history]
    ax.plot(epochs, [h["train_loss"] for h in history], label="train")
    ax.plot(epochs, [h["val_loss"] for h in history], label="validation")
    best = min(history, key=lambda h: h["val_loss"])
    ax.axvline(best["epoch"], color="grey", ls=":", lw=1, label=f"best (epoch {best['epoch']})")
    ax.set(xlabel="epoch", ylabel="MSE (normalised)", yscale="log", title="loss")
    ax.legend()
    fig.subplots_adjust(left=0.14, right=0.97, top=0.9, bottom=0.15)
    return _save(fig, path)


def plot_prediction(time_s: np.ndarray, recorded: np.ndarray, predicted: np.ndarray, title: str,
                    path: str | Path) -> Path:
    """Predicted against recorded leader angles (rad) and torques (N*m) [T, 16] of one demo."""
    fig, axes = plt.subplots(N_AXES, 2, figsize=(10, 1.6 * N_AXES), sharex=True)
    for col, (unit, offset) in enumerate((("angle (rad)", 0), ("torque (N·m)", N_AXES))):
        for row in range(N_AXES):
            ax = axes[row, col]
            ax.plot(time_s, recorded[:, offset + row], color="black", lw=1.2, label="recorded")
            ax.plot(time_s, predicted[:, offset + row], color="tab:red", lw=1.0, ls="--", label="predicted")
            ax.set_ylabel(f"{AXIS_NAMES[row]}\n{unit}", fontsize=7)
            ax.tick_params(labelsize=7)
        axes[-1, col].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle(title)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.95, bottom=0.04, hspace=0.12, wspace=0.3)
    return _save(fig, path)


def plot_state_response(times: list[np.ndarray], traces: list[np.ndarray], a_mean: list[float],
                        path: str | Path) -> Path:
    """Mamba state h over time, one panel per state axis; `traces[i]` [T_i, channels, d_state] of
    trial i (the first trial bold, the others thin), one colour per inner channel."""
    from matplotlib.collections import LineCollection

    d_state = traces[0].shape[-1]
    fig, axes = plt.subplots(1, d_state, figsize=(3.2 * d_state, 3), sharex=True, squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, ax in enumerate(axes[0]):
        for i, (t, h) in enumerate(zip(times, traces)):  # one collection per trial: its channels' lines
            lines = np.stack([np.broadcast_to(t[:, None], h[:, :, n].shape), h[:, :, n]], -1).transpose(1, 0, 2)
            ax.add_collection(LineCollection(lines, colors=[colours[c % len(colours)] for c in range(h.shape[1])],
                                             linewidths=1.4 if i == 0 else 0.5, alpha=1.0 if i == 0 else 0.5))
        ax.autoscale_view()
        ax.set(title=f"state axis {n} (A ≈ {a_mean[n]:.2f})", xlabel="time (s)")
        ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("h (block 0); a colour per channel")
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.16, wspace=0.25)
    return _save(fig, path)
