"""Outputs of the closed-loop evaluation: Table II-style table, per-trial records, figure, video.

Every file is written atomically (temporary sibling + os.replace).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ssm_imitation.files import atomic_path, atomic_write_json, atomic_write_text
from ssm_imitation.evaluate.metrics import FAILURE_KINDS

AXIS_NAMES = ("J1", "J2", "J3", "J4", "J5", "J6", "J7", "grip")


def success_table(rows: Sequence[dict]) -> str:
    """Markdown table in the layout of the paper's Table II: one row per model, one column per task.

    Each row is a dict with `label` (e.g. "Mamba (w=20, 4x speed)"), `task`, `successes`, `trials`;
    rows with the same label share a table row. Cells read "k/n" ("-/n" without a success criterion).
    """
    labels, tasks, cells = [], [], {}
    for r in rows:
        for key in ("label", "task", "successes", "trials"):
            if key not in r:
                raise KeyError(f"success_table row {r!r} lacks {key!r}")
        if r["label"] not in labels:
            labels.append(r["label"])
        if r["task"] not in tasks:
            tasks.append(r["task"])
        if (r["label"], r["task"]) in cells:
            raise ValueError(f"success_table: two rows for {r['label']!r} on {r['task']!r}")
        cells[r["label"], r["task"]] = f"{r['successes']}/{r['trials']}"
    lines = ["| Model | " + " | ".join(tasks) + " |", "|---|" + "---|" * len(tasks)]
    for label in labels:
        lines.append(f"| {label} | " + " | ".join(cells.get((label, t), "-") for t in tasks) + " |")
    return "\n".join(lines) + "\n"


def success_table_from_runs(run_dirs: Sequence[Path]) -> str:
    """`success_table` of several run folders (a sweep), read from their `online/summary.json`."""
    import json

    rows = []
    for d in run_dirs:
        path = Path(d) / "online" / "summary.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path} missing: run the evaluate_online stage for {d}")
        s = json.loads(path.read_text())
        rows.append({"label": s["label"], "task": s["task"], "trials": s["trials"],
                     "successes": "-" if s["successes"] is None else s["successes"]})
    return success_table(rows)


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def details_table(summary: dict) -> str:
    """Markdown table of one run's summary: rate with its Wilson interval, failures, smoothness."""
    if summary["successes"] is None:
        rate = f"no success criterion ({summary['trials']} trials)"
    else:
        lo, hi = summary["success_ci95"]
        rate = f"{summary['successes']}/{summary['trials']} (95% Wilson {lo:.2f}-{hi:.2f})"
    rows = [("success", rate), ("failures", ", ".join(f"{k} {summary['failures'][k]}" for k in FAILURE_KINDS))]
    if summary.get("phases"):
        rows.append(("furthest phase reached (trials)", ", ".join(f"{k} {v}" for k, v in summary["phases"].items() if v)))
    if summary.get("success_by_misalignment"):
        rows.append(("success in the thirds of the trials by the scene's misalignment, least to most",
                     ", ".join(f"{k}/{n}" for k, n in summary["success_by_misalignment"])))
    if summary.get("stability"):
        st = summary["stability"]
        if st.get("spectral_radius_median") is not None:
            rows.append(("closed-loop spectral radius, median / 90th percentile (share of probes > 1)",
                         f"{st['spectral_radius_median']:.3f} / {st['spectral_radius_p90']:.3f} ({st['share_unstable']:.0%})"))
        rows.append(("largest loop gain through an angle / torque channel",
                     f"{st['angle_gain_max_axis']:.2f} / {st['torque_gain_max_axis']:.2f}"))
    if "left_envelope" in summary:
        where = ", ".join(f"{k} {v}" for k, v in summary["left_envelope_in"].items()) or "-"
        median = "-" if summary["left_envelope_median_s"] is None else f"{summary['left_envelope_median_s']:.1f} s"
        rows.append(("trials that left the demonstrations' envelope (first signal)",
                     f"{summary['left_envelope']}/{summary['trials']} ({where}); median time {median}"))
    if "held_commands" in summary:
        rows.append(("commands held to the robot's joint ranges and torque limits",
                     f"{summary['held_commands']} (in {summary['trials_with_held_commands']} trials)"))
    if summary.get("link"):
        ln = summary["link"]
        rtt = "-" if ln["rtt_p50_ms"] is None else f"{ln['rtt_p50_ms']:.2f} / {ln['rtt_p99_ms']:.2f} / {ln['rtt_max_ms']:.2f}"
        rows.append(("link round trip p50 / p99 / max (ms), all replies", rtt))
        rows.append((f"link replies later than the deadline ({ln['deadline_ms']:.4g} ms)",
                     f"{ln['misses']} (in {ln['trials_with_misses']} trials, at most {ln['misses_max_per_trial']} "
                     f"in one); trials stopped: {ln['stopped']}"))
    for key, text in METRIC_LABELS.items():
        if summary.get(key) is not None:
            rows.append((text, _fmt(summary[key])))
    return "| metric | value |\n|---|---|\n" + "".join(f"| {a} | {b} |\n" for a, b in rows)


# Summary keys (means over trials) and their table labels, with units.
METRIC_LABELS = {
    "placement_mm_max": "largest object placement error (mm)",
    "saturated": "share of trials with torque saturation",
    "at_joint_limit": "share of trials reaching a joint limit",
    "jerk_reference": "mean squared jerk, commanded reference (rad^2/s^6)",
    "jerk_follower": "mean squared jerk, follower (rad^2/s^6)",
    "hf_share_reference": "variance share above cut-off, commanded reference",
    "hf_share_follower": "variance share above cut-off, follower",
    "hf_rms_reference": "vibration above cut-off, commanded reference (rad RMS)",
    "hf_rms_follower": "vibration above cut-off, follower (rad RMS)",
    "hf_cutoff_hz": "cut-off frequency (Hz)",
    "tracking_rms": "tracking error, reference vs follower (rad RMS)",
    "trajectory_rms": "trajectory error vs nearest demonstration (rad RMS)",
    "stops_after_two": "share of trials that stop after two cycles",
    "wall_contacts": "wall or rim contacts of the object per trial",
    "demo_jerk_reference": "demonstrations: mean squared jerk, leader (rad^2/s^6)",
    "demo_hf_share_reference": "demonstrations: variance share above cut-off, leader",
    "demo_hf_rms_reference": "demonstrations: vibration above cut-off, leader (rad RMS)",
    "trial_wall_s": "wall time of one trial (s)",
    "model_share": "share of the trial's wall time in the policy",
}


def write_records(folder: Path, records: list[dict]) -> tuple[Path, Path]:
    """Per-trial records as `trials.csv` and `trials.json` in `folder`; returns both paths."""
    if not records:
        raise ValueError("write_records: no trial records")
    fields = list(records[0])
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    for r in records:
        if list(r) != fields:
            raise ValueError(f"write_records: record fields {list(r)} differ from {fields}")
        writer.writerow({k: "" if v is None else v for k, v in r.items()})
    folder = Path(folder)
    return atomic_write_text(folder / "trials.csv", buf.getvalue()), atomic_write_json(folder / "trials.json", records)


def plot_reference_vs_follower(path: Path, traces: dict[str, dict], dt: float) -> Path:
    """PNG of commanded leader angle vs follower angle per axis, one column per trace.

    `traces` maps a column title (e.g. "success: trial 3") to {"reference": [T, 8], "follower":
    [T, 8]} (rad), the follower taken one period after each command.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not traces:
        raise ValueError("plot_reference_vs_follower: no traces")
    fig, axes = plt.subplots(8, len(traces), figsize=(5.5 * len(traces), 13), sharex="col", squeeze=False)
    for col, (title, tr) in enumerate(traces.items()):
        ref, fol = np.asarray(tr["reference"]), np.asarray(tr["follower"])
        t = (np.arange(len(ref)) + 1) * dt
        for ax_i in range(8):
            ax = axes[ax_i, col]
            ax.plot(t, ref[:, ax_i], lw=1.2, label="commanded (leader ref)")
            ax.plot(t, fol[:, ax_i], lw=1.0, ls="--", label="follower")
            ax.set_ylabel(f"{AXIS_NAMES[ax_i]} (rad)")
            ax.grid(alpha=0.3)
        axes[0, col].set_title(title)
        axes[-1, col].set_xlabel("time (s)")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    fig.subplots_adjust(left=0.1, right=0.98, top=0.96, bottom=0.04, hspace=0.12, wspace=0.25)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return path


def plot_envelope(path: Path, envelope, traces: dict[str, np.ndarray], n_channels: int = 6) -> Path:
    """PNG of trials' observations inside the training demonstrations' envelope (shaded), for the
    channels the traces leave most, with the first exit of each trace marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not traces:
        raise ValueError("plot_envelope: no traces")
    scale = np.maximum(envelope.hi[0] - envelope.lo[0], 1e-9)

    def excess(x):
        lo, hi = envelope.band(len(x))
        return (np.maximum(lo - x, x - hi).clip(min=0) / scale).max(axis=0)

    worst = np.max([excess(x) for x in traces.values()], axis=0)
    channels = sorted(np.argsort(-worst)[:n_channels])
    fig, axes = plt.subplots(len(channels), 1, figsize=(9, 2.0 * len(channels)), sharex=True, squeeze=False)
    t_max = max(len(x) for x in traces.values())
    lo, hi = envelope.band(t_max)
    t = np.arange(t_max) * envelope.dt
    for ax, c in zip(axes[:, 0], channels):
        ax.fill_between(t, lo[:, c], hi[:, c], color="0.85", label="training demonstrations")
        for (title, x), colour in zip(traces.items(), plt.cm.tab10.colors):
            tt = np.arange(len(x)) * envelope.dt
            ax.plot(tt, x[:, c], color=colour, lw=1.0, label=title)
            exit_ = envelope.first_exit(x)
            if exit_ is not None and exit_[1] == envelope.names[c]:
                ax.axvline(exit_[0], color=colour, ls=":", lw=1.0)
        ax.set_ylabel(envelope.names[c], fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s); dotted: first step outside the envelope")
    fig.subplots_adjust(left=0.1, right=0.98, top=0.97, bottom=0.08, hspace=0.1)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)
    return path


def write_video(path: Path, frames: list[np.ndarray], fps: float) -> Path:
    """MP4 (mp4v) of RGB frames [H, W, 3] uint8, with OpenCV (installed with robosuite)."""
    import cv2

    if not frames:
        raise ValueError("write_video: no frames")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")  # OpenCV needs the suffix
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write a video at {tmp}")
    try:
        for f in frames:
            writer.write(cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2BGR))
        writer.release()
        os.replace(tmp, path)
    except BaseException:
        writer.release()
        tmp.unlink(missing_ok=True)
        raise
    return path
