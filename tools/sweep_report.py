"""Summarise a Hydra sweep (e.g. `+experiment=table1`) into one markdown table.

    python tools/sweep_report.py multirun/2026-12-13_06-22-27

Reads every job folder's metrics.json and .hydra/overrides.yaml and writes `sweep_report.md` in
the sweep folder: a Table I layout (encoder rows x task columns, offline RMSE in rad and N*m
together, mean ± std over test demos) and one line per job with its overrides, the offline RMSE
the success count when the closed-loop stage ran, and for Mamba the spread of its state h (the
A-sweep analysis of the paper).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ssm_imitation.files import atomic_write_text  # noqa: E402


# Overrides already in a row's label or its column, or not naming a row at all.
_NOT_A_ROW = {"experiment", "stages", "task", "a_init", "window", "model", "experiment/table1_row",
              "experiment/table2_row", "hydra/launcher"}


def _pm(stat: dict | None) -> str:
    if not stat:
        return "–"
    return f"{stat['mean']:.3f} ± {stat['std']:.3f}" if stat.get("std") is not None else f"{stat['mean']:.3f}"


def sweep_report(sweep_dir: Path) -> str:
    """The markdown summary of the jobs under `sweep_dir`."""
    jobs = []
    job_num = lambda p: int(p.parent.name.split("_")[0]) if p.parent.name.split("_")[0].isdigit() else -1  # noqa: E731
    for metrics_file in sorted(sweep_dir.glob("*/metrics.json"), key=lambda p: (job_num(p), p.parent.name)):
        m = json.loads(metrics_file.read_text())
        overrides_file = metrics_file.parent / ".hydra" / "overrides.yaml"
        overrides = list(OmegaConf.load(overrides_file)) if overrides_file.is_file() else []
        jobs.append((metrics_file.parent.name, m, overrides))
    if not jobs:
        raise SystemExit(f"no job folders with metrics.json under {sweep_dir}")
    tasks = list(dict.fromkeys(m["run"]["task"] for _, m, _ in jobs))
    cells: dict[str, dict[str, str]] = {}
    common = set.intersection(*(set(o) for _, _, o in jobs))
    for _, m, overrides in jobs:
        run = m["run"]
        label = f"{run['model']} ({run['window']})" + (f", A {run['a_init']}" if run.get("a_init") not in (None, "learned") else "")
        swept = [o for o in overrides if o not in common and o.split("=")[0].lstrip("+~") not in _NOT_A_ROW]
        label += "".join(f", {o}" for o in swept)  # what else tells this job apart, e.g. model.d_state=8
        cells.setdefault(label, {})[run["task"]] = _pm(m.get("offline", {}).get("rmse"))
    lines = [f"# Sweep {sweep_dir}", "", "Offline RMSE, angles (rad) and torques (N·m) together, mean ± std over test demos.", "",
             "| model | " + " | ".join(tasks) + " |", "|---|" + "---|" * len(tasks)]
    lines += [f"| {label} | " + " | ".join(row.get(t, "–") for t in tasks) + " |" for label, row in cells.items()]
    lines += ["", "| job | overrides | offline RMSE | closed-loop successes | Mamba h: std over time / between trials |",
              "|---|---|---|---|---|"]
    for name, m, overrides in jobs:
        online = m.get("online")
        success = f"{online['successes']}/{online['trials']}" if online and "successes" in online else "–"
        sr = m.get("offline", {}).get("state_response")
        spread = f"{sr['std_over_time']:.3g} / {sr['std_between_trials'] or float('nan'):.3g}" if sr else "–"
        lines.append(f"| {name} | `{' '.join(overrides)}` | {_pm(m.get('offline', {}).get('rmse'))} | {success} | {spread} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweep_dir", type=Path)
    sweep_dir = parser.parse_args().sweep_dir
    text = sweep_report(sweep_dir)
    print(text)
    atomic_write_text(sweep_dir / "sweep_report.md", text)


if __name__ == "__main__":
    main()
