"""Run-folder outputs: `metrics.json` (all stages' numbers) and a short `report.md`."""

from __future__ import annotations

import json
from pathlib import Path

from ssm_imitation.files import atomic_write_json, atomic_write_text

METRICS_FILE = "metrics.json"
REPORT_FILE = "report.md"
ONLINE_TABLE = "online/table.md"  # written by ssm_imitation.evaluate.online


def read_metrics(run_dir: str | Path) -> dict:
    """The run folder's metrics ({} when there are none yet)."""
    path = Path(run_dir) / METRICS_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def update_metrics(run_dir: str | Path, section: str, values: dict) -> dict:
    """Replace one section (run, train, offline, online) of metrics.json atomically; returns all."""
    metrics = read_metrics(run_dir)
    metrics[section] = values
    atomic_write_json(Path(run_dir) / METRICS_FILE, metrics)
    return metrics


def _pm(stat: dict, digits: int = 3) -> str:
    std = "n/a (one trial)" if stat["std"] is None else f"{stat['std']:.{digits}f}"
    return f"{stat['mean']:.{digits}f} ± {std}"


def _scalars(d: dict, prefix: str = "") -> list[tuple[str, str]]:
    """Flatten the printable leaves of a nested dict (numbers, strings, mean/std pairs)."""
    rows = []
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and {"mean", "std"} <= v.keys():
            rows.append((name, _pm(v)))
        elif isinstance(v, dict):
            rows.extend(_scalars(v, f"{name}."))
        elif isinstance(v, bool) or isinstance(v, (int, str)):
            rows.append((name, str(v)))
        elif isinstance(v, float):
            rows.append((name, f"{v:.4g}"))
    return rows


def write_report(run_dir: str | Path, metrics: dict) -> Path:
    """Write report.md from the metrics and the figures present in the run folder."""
    run_dir = Path(run_dir)
    run = metrics.get("run", {})
    lines = [f"# {run.get('model', '?')} ({run.get('window', '?')}) on {run.get('task', '?')}", ""]
    lines += [f"- {k}: `{v}`" for k, v in run.items()] + [""]
    if "train" in metrics:
        t = metrics["train"]
        lines += ["## Training", "",
                  f"{t['epochs']} epochs in {t['wall_s']:.1f} s"
                  + (f" (trained in `{t['borrowed_from']}`, the same training)" if t.get("borrowed_from") else "")
                  + f"; normalised MSE {t['first_train_loss']:.4f} -> "
                  f"{t['final_train_loss']:.4f} (train), best validation {t['best_val_loss']:.4f} at epoch "
                  f"{t['best_epoch']}; {t['n_parameters']} parameters. Fit demos {t['fit_episodes']}, "
                  f"validation demos {t['val_episodes']}.", ""]
    if "offline" in metrics:
        o = metrics["offline"]
        lines += ["## Offline (test demos, paper Table I)", "",
                  f"Leader predicted {o['horizon_steps']} step(s) ahead on {o['n_trials']} test demos {o['episodes']};"
                  " mean ± std over demos.", "",
                  "| RMSE | value |", "|---|---|",
                  f"| angles (rad) and torques (N·m) together | {_pm(o['rmse'])} |",
                  f"| angles (rad) | {_pm(o['rmse_pos_rad'])} |",
                  f"| torques (N·m) | {_pm(o['rmse_torque_nm'])} |",
                  f"| normalised | {_pm(o['rmse_normalised'])} |", ""]
        if "state_response" in o:  # Mamba: the paper's state-response analysis
            sr = o["state_response"]
            between = "n/a (one trial)" if sr["std_between_trials"] is None else f"{sr['std_between_trials']:.4g}"
            lines += ["State h on the test demos (paper Fig. \"time responses of variables in state space\"): "
                      f"std over time {sr['std_over_time']:.4g}, std between trials {between}, mean |h| "
                      f"{sr['mean_abs']:.4g}; A per state axis (mean over channels) "
                      f"{', '.join(f'{a:.3g}' for a in sr['a_per_axis']['mean'])}.", ""]
    if "online" in metrics:
        lines += ["## Closed loop (paper Table II)", ""]
        table = run_dir / ONLINE_TABLE
        if table.is_file():  # the closed-loop stage's own table, with units
            lines += [table.read_text().strip(), ""]
        else:
            lines += ["| metric | value |", "|---|---|"]
            lines += [f"| {k} | {v} |" for k, v in _scalars(metrics["online"]) if k != "key"] + [""]
    figures = sorted(p.relative_to(run_dir).as_posix() for p in run_dir.rglob("*.png"))
    if figures:
        lines += ["## Figures", ""] + [f"![{Path(f).stem}]({f})" for f in figures] + [""]
    return atomic_write_text(run_dir / REPORT_FILE, "\n".join(lines))
