"""train.pick=validation (evaluate/pick.py): the candidate (a member, an epoch) chosen by validation trials."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from interrupt import interrupt_training_at
from synthetic_demos import write_synthetic_demos

from ssm_imitation import load_policy
from ssm_imitation.__main__ import run
from ssm_imitation.config import compose, resolved
from ssm_imitation.config_schema import InvalidConfig, validate_config
from ssm_imitation.evaluate.pick import PICK_FILE, choose
from ssm_imitation.models import SeedEnsemble
from ssm_imitation.policy.checkpoint import read_checkpoint, snapshot_dir
from ssm_imitation.train import train, train_key

LENGTHS = [30, 34, 30, 32, 31, 33]  # model steps per synthetic demo (3 s at 100 ms)
SHORT = ["+model=mamba", "task=cup_placing", "task.max_duration=3.0", "collect.n_demos=6", "collect.n_train=4",
         "train.epochs=2", "train.members=2", "train.pick_trials=1", "evaluate.trials=1"]


def test_choose_takes_the_most_successes_then_the_lower_validation_loss_then_the_first():
    assert choose([3, 9, 7], [0.1, 0.5, 0.2]) == 1
    assert choose([4, 4, 1], [0.3, 0.2, 0.1]) == 1
    assert choose([0, 0], [0.2, 0.2]) == 0
    with pytest.raises(ValueError, match="one validation loss per candidate"):
        choose([1, 2], [0.1])


def test_pick_needs_candidates_and_keeps_the_train_key_of_the_runs_before():
    with pytest.raises(InvalidConfig, match="train.pick=.validation.: must be mean unless train.members >= 2 or "
                                            "train.pick_every is set"):
        validate_config(compose(["+model=mamba", "train.pick=validation"]), {"model": "mamba"})
    with pytest.raises(InvalidConfig, match="train.pick_every=20: must be null unless train.pick=validation"):
        validate_config(compose(["+model=mamba", "train.pick_every=20"]), {"model": "mamba"})
    with pytest.raises(InvalidConfig, match=r"train.pick_every=500: must be at most train.epochs \(200\)"):
        validate_config(compose(["+model=mamba", "train.pick=validation", "train.pick_every=500"]), {"model": "mamba"})
    validate_config(compose(["+model=mamba", "train.pick=validation", "train.pick_every=20"]), {"model": "mamba"})
    mean = compose(["+model=mamba", "train.members=2"])
    assert train_key(mean) == train_key(compose(["+model=mamba", "train.members=2", "train.pick_trials=3"]))
    picked = compose(["+model=mamba", "train.members=2", "train.pick=validation"])
    assert train_key(mean) != train_key(picked)
    assert train_key(picked) == train_key(compose(["+model=mamba", "train.members=2", "train.pick=validation",
                                                   "train.pick_every=null"]))
    assert train_key(picked) != train_key(compose(["+model=mamba", "train.members=2", "train.pick=validation",
                                                   "train.pick_every=20"]))
    with pytest.raises(InvalidConfig, match="train.pick_target=5: must be null unless train.pick=validation"):
        validate_config(compose(["+model=mamba", "train.pick_target=5"]), {"model": "mamba"})
    with pytest.raises(InvalidConfig, match=r"train.pick_target=11: must be at most train.pick_trials \(10\)"):
        validate_config(compose(["+model=mamba", "train.members=2", "train.pick=validation", "train.pick_target=11"]),
                        {"model": "mamba"})
    assert train_key(picked) != train_key(compose(["+model=mamba", "train.members=2", "train.pick=validation",
                                                   "train.pick_target=9"]))


def test_the_pick_preset_sets_the_keys_and_is_judged_on_fresh_validation_trials():
    """pick=validation is the train keys spelled out; pick=none changes no train key; validation
    trials that judge a picking run must come after the pick's own."""
    preset = compose(["+model=mamba", "pick=validation"])
    assert train_key(preset) == train_key(compose(["+model=mamba", "train.members=10", "train.pick=validation",
                                                   "train.pick_every=20", "train.pick_trials=20",
                                                   "train.pick_target=18"]))
    assert train_key(compose(["+model=mamba", "pick=none"])) == train_key(compose(["+model=mamba"]))
    # the paper's Mamba picks by default (its selection block's choice); pick=none is one encoder
    assert train_key(compose(["+model=mamba_paper"])) == train_key(compose(["+model=mamba_paper", "pick=validation"]))
    assert compose(["+model=mamba_paper", "pick=none"]).train.members == 1
    with pytest.raises(InvalidConfig, match=r"evaluate.first_trial=19: must be at least train.pick_trials \(20\)"):
        validate_config(compose(["+model=mamba_paper", "pick=validation", "evaluate.split=validation",
                                 "evaluate.first_trial=19"]), {"model": "mamba_paper"})
    validate_config(compose(["+model=mamba_paper", "pick=validation", "evaluate.split=validation",
                             "evaluate.first_trial=20"]), {"model": "mamba_paper"})
    validate_config(compose(["+model=mamba_paper", "pick=validation"]), {"model": "mamba_paper"})  # test trials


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
    assert pick["candidates"] == [[i, m["best_epoch"]] for i, m in enumerate(members)]
    assert pick["epoch"] == members[pick["member"]]["best_epoch"]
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


def test_with_pick_every_the_epochs_of_one_member_are_candidates(tmp_path):
    """train.pick_every=1 with one member: its best epoch and the other epoch are the candidates,
    the other one's weights (refit as the best) a checkpoint of its own; the executed weights are
    the chosen candidate's file."""
    root = tmp_path / "demos"
    base = [*SHORT, "train.members=1", f"data.root={root}"]
    write_synthetic_demos(compose(base), LENGTHS)
    cfg = compose([*base, "train.pick=validation", "train.pick_every=1", "objective=motion_chunk_refit_arm",
                   "stages=[train,evaluate_online]"])
    run_dir = tmp_path / "run"
    metrics = run(cfg, run_dir, {"model": "mamba", "a_init": "learned"})
    pick, (member,) = metrics["train"]["pick"], metrics["train"]["members"]
    other = 3 - member["best_epoch"]  # epochs 1 and 2
    assert pick["candidates"] == [[0, member["best_epoch"]], [0, other]] and len(pick["successes"]) == 2
    snapshot = snapshot_dir(run_dir / "member0", other)
    _, _, info = read_checkpoint(snapshot)
    assert info["best_epoch"] == other and info["complete"]
    assert json.loads((snapshot / "online" / "summary.json").read_text())["split"] == "validation"
    assert (snapshot / PICK_FILE).is_file() and (run_dir / "member0" / PICK_FILE).is_file()
    chosen = load_policy(run_dir / "member0" if pick["epoch"] == member["best_epoch"] else snapshot)
    policy = load_policy(run_dir)
    assert all(torch.equal(policy.state_dict()[k], v) for k, v in chosen.state_dict().items())
    assert read_checkpoint(run_dir)[2]["picked_epoch"] == pick["epoch"]
    summary = json.loads((run_dir / "online" / "summary.json").read_text())
    assert summary["label"] == "Mamba best of 2 (w=20)"


def test_the_snapshots_survive_an_interrupted_training(tmp_path, monkeypatch):
    """A run stopped after its first epoch resumes and writes the same snapshot weights as one that ran
    straight through (they are kept in train_state.pt)."""
    root = tmp_path / "demos"
    base = [*SHORT, "train.members=1", "train.epochs=3", "train.checkpoint_every=1", f"data.root={root}",
            "train.pick=validation", "train.pick_every=1"]
    demos = write_synthetic_demos(compose(base), LENGTHS)
    cfg = compose(base)

    def fit(run_dir):
        return train(cfg.train, cfg.model, cfg.window, demos, run_dir, seed=int(cfg.seed), key=train_key(cfg),
                     record=resolved(cfg))

    straight = fit(tmp_path / "a")
    restore = interrupt_training_at(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt):
        fit(tmp_path / "b")
    restore()
    resumed = fit(tmp_path / "b")
    assert resumed.resumed_from_epoch == 1
    epochs = [e for e in (1, 2, 3) if e != straight.members[0]["best_epoch"]]
    assert len(epochs) == 2
    for e in epochs:
        a, _, _ = read_checkpoint(snapshot_dir(tmp_path / "a" / "member0", e))
        b, _, _ = read_checkpoint(snapshot_dir(tmp_path / "b" / "member0", e))
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_with_pick_target_the_members_stop_at_the_first_that_reaches_it(tmp_path):
    """train.pick_target=0 is reached by member 0's first candidate: members 1 and 2 are never
    trained, and the pick executes member 0. A target of 1 success is never reached in 3 s trials
    (too short to place the cup): every member is trained."""
    root = tmp_path / "demos"
    base = [*SHORT, "train.members=3", f"data.root={root}"]
    write_synthetic_demos(compose(base), LENGTHS)
    cfg = compose([*base, "train.pick=validation", "train.pick_target=0", "stages=[train]"])
    run_dir = tmp_path / "run"
    metrics = run(cfg, run_dir, {"model": "mamba", "a_init": "learned"})
    pick, members = metrics["train"]["pick"], metrics["train"]["members"]
    assert len(members) == 1 and pick["member"] == 0 and pick["candidates"] == [[0, members[0]["best_epoch"]]]
    assert (run_dir / "member0" / PICK_FILE).is_file() and not (run_dir / "member1").exists()
    policy, chosen = load_policy(run_dir), load_policy(run_dir / "member0")
    assert all(torch.equal(policy.state_dict()[k], v) for k, v in chosen.state_dict().items())
    cfg = compose([*base, "train.pick=validation", "train.pick_target=1", "stages=[train]"])
    metrics = run(cfg, tmp_path / "all", {"model": "mamba", "a_init": "learned"})
    assert len(metrics["train"]["members"]) == 3 and metrics["train"]["pick"]["successes"] == [0, 0, 0]


def test_the_race_stops_only_candidates_that_cannot_be_chosen(tmp_path, monkeypatch):
    """validation_successes stops a candidate's trials once it can no longer tie the best before it:
    its count is a lower bound below that best, the trials it ran are recorded, and the choice is
    the one every trial gives. A candidate that can still tie runs on."""
    from ssm_imitation.evaluate import pick
    from ssm_imitation.evaluate.pick import Candidate, trials_run, validation_successes

    outcomes = {0: [1, 1, 0], 1: [0, 0, 1], 2: [0, 1, 1], 3: [1, 1, 1]}  # candidate -> its 3 trials

    def scripted(cfg, task_cfg, bilateral_cfg, model, demos, folder, *, stop, **kw):
        done = []
        for x in outcomes[model]:
            done.append(x)
            if stop(sum(done), len(done)):
                break
        return {"successes": sum(done), "trials": len(done)}

    monkeypatch.setattr(pick, "evaluate_online", scripted)
    cands = [Candidate(i, 10, i, 0.1 * (4 - i), tmp_path / f"c{i}") for i in outcomes]
    for c in cands:
        c.folder.mkdir()
    ev = compose(["+model=mamba"])
    args = dict(evaluate_cfg=ev.evaluate, task_cfg=ev.task, bilateral_cfg=ev.bilateral, demos=None, seed=0,
                trials=3, obs_signals=["pos", "torque"], key="k")
    raced = validation_successes(cands=cands, **args)
    full = [sum(v) for v in outcomes.values()]
    assert raced == [2, 0, 2, 3] and [trials_run(c) for c in cands] == [3, 2, 3, 3]
    assert choose(raced, [c.val_loss for c in cands]) == choose(full, [c.val_loss for c in cands]) == 3
    assert validation_successes(cands=cands, **args) == raced  # cached: no trial runs again
    assert validation_successes(cands=cands[1:2], best=3, **{**args, "key": "other"}) == [0]  # a bar from before


def test_a_faster_run_executes_the_pick_of_its_training_period(tmp_path):
    """The pick's trials run at the period the weights were trained at, whatever the run's
    evaluate.control_period; so in a study a run executed 4x faster takes the 100 ms run's members
    and their counts (no training, no pick trial run again) and executes the same weights, at its
    own period."""
    root = tmp_path / "demos"
    base = [*SHORT, f"data.root={root}", "train.pick=validation", "train.pick_every=1",
            "stages=[train,evaluate_online]"]
    write_synthetic_demos(compose(base), LENGTHS)
    study, choices = tmp_path / "study", {"model": "mamba", "a_init": "learned"}
    slow = run(compose(base), study / "a", choices, share_from=study)
    fast = run(compose([*base, "evaluate.control_period=0.025"]), study / "b", choices, share_from=study)
    alone = run(compose([*base, "evaluate.control_period=0.025"]), tmp_path / "alone", choices)
    assert fast["train"]["borrowed_from"] == "a" and alone["train"]["borrowed_from"] is None
    assert fast["train"]["pick"] == slow["train"]["pick"] == alone["train"]["pick"]
    summary = json.loads((tmp_path / "alone" / "member0" / "online" / "summary.json").read_text())
    assert summary["control_period"] == 0.1 and summary["split"] == "validation"  # the pick's trials
    ran = [p.parent.parent.relative_to(study / "b") for p in (study / "b").rglob("online/summary.json")]
    assert ran == [Path(".")]  # only the run's own test trials ran
    assert fast["online"]["control_period"] == 0.025 and slow["online"]["control_period"] == 0.1
    a, b = load_policy(study / "a").state_dict(), load_policy(study / "b").state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
