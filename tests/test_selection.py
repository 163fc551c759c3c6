"""The selection protocol's choice (report/selection.py) on synthetic run folders: the most
validation successes over both tasks wins, a tie goes to the lower validation loss, and a run on
the test trials is never read."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from ssm_imitation.report.selection import choices, write_selection_report
from ssm_imitation.report.study_runs import load_runs


def _run(sweep: Path, name: str, overrides: list[str], task: str, successes: int, val_loss: float,
         split: str = "validation") -> None:
    folder = sweep / name
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump([f"task={task}", *overrides]))
    (folder / "config.yaml").write_text(yaml.safe_dump({"task": {"name": task}, "seed": 0, "train": {"seed": None},
                                                        "study": {"name": "select"}}))
    (folder / "metrics.json").write_text(json.dumps({
        "train": {"best_val_loss": val_loss},
        "online": {"split": split, "successes": successes, "trials": 10}}))


def _candidates(sweep: Path, results: dict[str, tuple], split: str = "validation") -> None:
    for cand, per_task in results.items():
        dropout, robust = cand.split("/")
        for task, (k, loss) in per_task.items():
            _run(sweep, f"mamba-task={task}-dropout={dropout}-robust={robust}-{split}",
                 [f"model.dropout={dropout}", f"robust={robust}"], task, k, loss, split)


def test_most_validation_successes_win_and_a_tie_goes_to_the_lower_validation_loss(tmp_path):
    _candidates(tmp_path, {
        "0.0/none": {"cup_placing": (3, 0.30), "case_loading": (1, 0.30)},   # 4 successes
        "0.0/all": {"cup_placing": (2, 0.20), "case_loading": (2, 0.20)},    # 4, lower loss: chosen
        "0.25/none": {"cup_placing": (0, 0.10), "case_loading": (0, 0.10)},  # lowest loss, no success
    })
    chosen = choices(load_runs(tmp_path))["mamba"]
    assert chosen["chosen"] == ("model.dropout=0.0", "robust=all") and chosen["complete"]
    text = write_selection_report(tmp_path).read_text()
    assert "`model.dropout=0.0 robust=all` **(chosen)** | 2/10 | 2/10 |" in text


def test_test_trials_are_never_read(tmp_path):
    _candidates(tmp_path, {"0.0/none": {"cup_placing": (1, 0.3), "case_loading": (1, 0.3)},
                           "0.25/all": {"cup_placing": (0, 0.3), "case_loading": (0, 0.3)}})
    # the other candidate's test-trial results would win if they were read
    _candidates(tmp_path, {"0.25/all": {"cup_placing": (10, 0.3), "case_loading": (10, 0.3)}}, split="test")
    assert choices(load_runs(tmp_path))["mamba"]["chosen"] == ("model.dropout=0.0", "robust=none")
