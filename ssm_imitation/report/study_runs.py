"""The finished runs of a study's sweep folder, as the reports read them."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml


@dataclass(frozen=True)
class StudyRun:
    """One run folder of a study: its block, its job's overrides, resolved config and metrics."""

    name: str  # the job's folder name
    folder: Path
    overrides: tuple[str, ...]  # every override the run was composed with (.hydra/overrides.yaml)
    config: dict
    metrics: dict

    @property
    def block(self) -> str:
        return self.name.split("-", 1)[0]

    def override(self, key: str) -> str | None:
        """The value the run's overrides give `key` (e.g. "+experiment/table2_row"), None if none."""
        for o in self.overrides:
            k, _, v = o.partition("=")
            if k == key:
                return v
        return None

    @property
    def task(self) -> str:
        return self.config["task"]["name"]

    def loop(self) -> dict[str, float]:
        """The closed loop's stability measures of the run's online stage (`evaluate.stability`):
        "radius" (spectral radius, median over the probed steps) and "angle" / "torque" gain (median
        over the axes of the per-axis medians); NaN where the run recorded none."""
        g = (self.metrics.get("online") or {}).get("stability") or {}
        nan = float("nan")
        radius = g.get("spectral_radius_median")
        return {"radius": nan if radius is None else radius,
                "angle": float(np.median(g["angle_gain_median"])) if g.get("angle_gain_median") else nan,
                "torque": float(np.median(g["torque_gain_median"])) if g.get("torque_gain_median") else nan}

    def phase_times(self) -> dict[str, list[float]]:
        """Phase -> the first times (s) at which the run's test trials reached it, in the phases'
        order, from the `t_<phase>` columns of `online/trials.csv` (a trial that never reached a
        phase has none there); {} where the run has no such file."""
        path = self.folder / "online" / "trials.csv"
        if not path.is_file():
            return {}
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            phases = [c for c in reader.fieldnames or () if c.startswith("t_")]
        return {c[2:]: [float(row[c]) for row in rows if row[c] not in ("", "None")] for c in phases}

    @property
    def seed(self) -> int:
        """The training seed (train.seed, or the root seed)."""
        return int(self.config["train"]["seed"] if self.config["train"].get("seed") is not None else self.config["seed"])


def load_runs(sweep_dir: str | Path) -> list[StudyRun]:
    """The runs under `sweep_dir` that have a config and metrics, sorted by name."""
    runs = []
    for folder in sorted(p for p in Path(sweep_dir).iterdir() if p.is_dir() and not p.name.startswith(".")):
        config, metrics = folder / "config.yaml", folder / "metrics.json"
        if not (config.is_file() and metrics.is_file()):
            continue
        over = folder / ".hydra" / "overrides.yaml"
        overrides = tuple(yaml.safe_load(over.read_text()) or []) if over.is_file() else ()
        runs.append(StudyRun(folder.name, folder, overrides, yaml.safe_load(config.read_text()),
                             json.loads(metrics.read_text())))
    return runs


def study_name(sweep_dir: str | Path, runs: list[StudyRun]) -> str | None:
    """The study the runs belong to (their config's study.name)."""
    names = {(r.config.get("study") or {}).get("name") for r in runs} - {None}
    return sorted(names)[0] if names else None
