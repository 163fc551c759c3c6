"""train.pick=validation (evaluate/pick.py): a seed ensemble's member chosen by validation trials."""

from __future__ import annotations

import json

import pytest
import torch
from synthetic_demos import write_synthetic_demos

from ssm_imitation import load_policy
from ssm_imitation.__main__ import run
from ssm_imitation.config import compose
from ssm_imitation.config_schema import InvalidConfig, validate_config
from ssm_imitation.evaluate.pick import PICK_FILE, choose
from ssm_imitation.models import SeedEnsemble
from ssm_imitation.train import train_key

LENGTHS = [30, 34, 30, 32, 31, 33]  # model steps per synthetic demo (3 s at 100 ms)
SHORT = ["+model=mamba", "task=cup_placing", "task.max_duration=3.0", "collect.n_demos=6", "collect.n_train=4",
         "train.epochs=2", "train.members=2", "train.pick_trials=1", "evaluate.trials=1"]


def test_choose_takes_the_most_successes_then_the_lower_validation_loss_then_the_first():
    assert choose([3, 9, 7], [0.1, 0.5, 0.2]) == 1
    assert choose([4, 4, 1], [0.3, 0.2, 0.1]) == 1
    assert choose([0, 0], [0.2, 0.2]) == 0
    with pytest.raises(ValueError, match="one validation loss per member"):
        choose([1, 2], [0.1])


def test_pick_needs_members_and_keeps_the_train_key_of_the_mean():
    with pytest.raises(InvalidConfig, match="train.pick=.validation.: must be mean unless train.members >= 2"):
        validate_config(compose(["+model=mamba", "train.pick=validation"]), {"model": "mamba"})
    mean = compose(["+model=mamba", "train.members=2"])
    assert train_key(mean) == train_key(compose(["+model=mamba", "train.members=2", "train.pick_trials=3"]))
    assert train_key(mean) != train_key(compose(["+model=mamba", "train.members=2", "train.pick=validation"]))


def test_the_run_executes_its_best_member_by_validation_trials(tmp_path):
    """Each member runs its validation trials in its own folder; the run's checkpoint is the chosen
    member's weights (one encoder), named in metrics.json, its row labelled; a second run of the
    same config takes the counts from the members' folders instead of running their trials again."""
    root = tmp_path / "demos"
    base = [*SHORT, f"data.root={root}"]
    write_synthetic_demos(compose(base), LENGTHS)
    cfg = compose([*base, "train.pick=validation", "stages=[train,evaluate_online]"])
    run_dir = tmp_path / "run"
    metrics = run(cfg, run_dir, {"model": "mamba", "a_init": "learned"})
    pick, members = metrics["train"]["pick"], metrics["train"]["members"]
    assert len(pick["successes"]) == 2 and pick["trials"] == 1
    assert pick["member"] == choose(pick["successes"], [m["best_val_loss"] for m in members])
    assert pick["seed"] == members[pick["member"]]["seed"]
    for i in range(2):
        trials = json.loads((run_dir / f"member{i}" / "online" / "summary.json").read_text())
        assert trials["split"] == "validation" and trials["trials"] == 1
    policy = load_policy(run_dir)
    chosen = load_policy(run_dir / f"member{pick['member']}")
    assert not isinstance(policy, SeedEnsemble)
    assert all(torch.equal(policy.state_dict()[k], v) for k, v in chosen.state_dict().items())
    summary = json.loads((run_dir / "online" / "summary.json").read_text())
    assert summary["split"] == "test" and summary["label"] == "Mamba best of 2 (w=20)"
    stamps = [(run_dir / f"member{i}" / "online" / "summary.json").stat().st_mtime_ns for i in range(2)]
    again = run(cfg, run_dir, {"model": "mamba", "a_init": "learned"})
    assert again["train"]["pick"] == pick
    assert [(run_dir / f"member{i}" / "online" / "summary.json").stat().st_mtime_ns for i in range(2)] == stamps
    assert all((run_dir / f"member{i}" / PICK_FILE).is_file() for i in range(2))
