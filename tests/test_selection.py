"""The selection protocol's choice (report/selection.py) on synthetic run folders: the most
validation successes over both tasks wins, a tie goes to the lower validation loss, and a run on
the test trials is never read."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from ssm_imitation.config import compose, conf_dir
from ssm_imitation.report.selection import choices, write_selection_report
from ssm_imitation.report.study_runs import load_runs
from ssm_imitation.study import study_jobs


def _run(sweep: Path, name: str, overrides: list[str], task: str, successes: int, val_loss: float,
         split: str = "validation", radius: float | None = None) -> None:
    folder = sweep / name
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump([f"task={task}", *overrides]))
    (folder / "config.yaml").write_text(yaml.safe_dump({"task": {"name": task}, "seed": 0, "train": {"seed": None},
                                                        "study": {"name": "select"}}))
    (folder / "metrics.json").write_text(json.dumps({
        "train": {"best_val_loss": val_loss},
        "online": {"split": split, "successes": successes, "trials": 10,
                   "stability": None if radius is None else {"spectral_radius_median": radius}}}))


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


def test_the_effect_table_reads_the_x1_width_at_the_paper_dropout(tmp_path):
    """x1 is the smallest width the block sweeps; the x2 runs and the dropout-0 runs stay out."""
    for width, dropout, radius in ((16, 0.25, 1.11), (32, 0.25, 1.22), (16, 0.0, 1.33)):
        for task in ("cup_placing", "case_loading"):
            _run(tmp_path, f"mamba-task={task}-d_model={width}-dropout={dropout}-robust=none",
                 [f"model.d_model={width}", f"model.dropout={dropout}", "robust=none"], task, 0, 0.2, radius=radius)
    text = write_selection_report(tmp_path).read_text()
    effect = text[text.index("## Each robustness measure alone"):]
    assert "| mamba | none | 0/10 | 0/10 | 1.11 / 1.11 |" in effect
    assert "1.22" not in effect and "1.33" not in effect


def test_the_selection_probes_exactly_the_runs_its_tables_read(tmp_path):
    """select.yaml's `probe` and the report's rules agree: every effect-table cell has its loop
    gains, the blocks probed for their own table (bi_act's paper-like candidate, every mamba_paper
    objective) show theirs, and no other run pays for the probes."""
    jobs = study_jobs(compose(["+experiment=select"]).study)
    for job in jobs:
        probed = "evaluate.stability_every=null" not in job.overrides
        task = dict(o.split("=", 1) for o in job.overrides)["task"]
        _run(tmp_path, job.name, [o for o in job.overrides if not o.startswith("task=")], task, 0, 0.2,
             radius=1.5 if probed else None)
    text = write_selection_report(tmp_path).read_text()
    effect = text[text.index("## Each robustness measure alone"):].splitlines()
    rows = [line for line in effect if line.startswith(("| mamba |", "| lstm |", "| transformer"))]
    assert len(rows) == 4 + 5 and all(line.count("1.50 / 1.50") == 1 for line in rows), rows
    candidates = [line for line in text[:text.index("## Each robustness measure alone")].splitlines()
                  if line.startswith("| `") and "1.50 / 1.50" in line]
    assert len(candidates) == 4 + 1 + 6 + 1  # the grids' paper candidates, bi_act's, mamba_paper's objectives, the pick
    assert sum("evaluate.stability_every=null" not in j.overrides for j in jobs) == (4 + 1 + 5) * 2 + (6 + 1) * 2 * 3


def test_a_pick_competes_in_the_paper_mamba_choice_on_trials_after_its_own():
    """The mamba_paper_pick block's candidates are mamba_paper's, told apart by `pick=validation`;
    they are judged on the validation trials after the pick's, and the study runs them first."""
    jobs = study_jobs(compose(["+experiment=select"]).study)
    picks = [j for j in jobs if j.name.startswith("mamba_paper_pick-")]
    assert len(picks) == 6 and all({"pick=validation", "evaluate.first_trial=20"} <= set(j.overrides) for j in picks)
    assert [j.name for j in jobs[:6]] == [j.name for j in picks]  # the longest, first


@pytest.mark.parametrize("row", sorted(p.stem for p in (conf_dir() / "experiment" / "table2_row").glob("*.yaml")))
def test_the_expected_cost_knows_which_table2_rows_pick(row):
    """study.PICKING lists the configs that pick by default: each Table II row's cost says it
    picks exactly when its composed config does."""
    from ssm_imitation.study import PICK_COST, expected_cost

    picks = compose([f"+experiment/table2_row={row}"]).train.pick == "validation"
    one = [f"+experiment/table2_row={row}", "stages=[train]"]
    assert (expected_cost(one) == PICK_COST * expected_cost([*one, "pick=none"])) == picks


def test_the_pick_block_joins_the_paper_mamba_choice_summed_over_training_seeds(tmp_path):
    """A candidate's count is summed over the block's training seeds: one lucky seed (10 of 10)
    loses to three seeds of 4."""
    for block, extra, wins in (("mamba_paper", [], (10, 0, 0)), ("mamba_paper_pick", ["pick=validation"], (4, 4, 4))):
        for task in ("cup_placing", "case_loading"):
            for seed, k in enumerate(wins):
                _run(tmp_path, f"{block}-task={task}-objective=motion_chunk-seed={seed}",
                     ["+model=mamba_paper", "scene=fixed", *extra, "objective=motion_chunk", f"train.seed={seed}"],
                     task, k, 0.3)
    chosen = choices(load_runs(tmp_path))
    assert set(chosen) == {"mamba_paper"} and chosen["mamba_paper"]["complete"]
    assert list(chosen["mamba_paper"]["candidates"]) == [("objective=motion_chunk", "pick=validation"),
                                                         ("objective=motion_chunk",)]
    text = write_selection_report(tmp_path).read_text()
    assert "`objective=motion_chunk pick=validation` **(chosen)** | 12/30 | 12/30 |" in text
    assert "`objective=motion_chunk` | 10/30 | 10/30 |" in text
    assert "Validation trials on the varied scene, at training seeds 0, 1, 2 (each cell summed over them)." in text


def test_a_probe_on_a_value_the_block_does_not_sweep_is_refused():
    from ssm_imitation.errors import ConfigError
    from ssm_imitation.study import block_jobs

    block = {"base": [], "sweep": {"task": ["cup_placing"]}, "probe": {"model.dropout": [0.25]}}
    with pytest.raises(ConfigError, match=r"block 'b': probe names \['model.dropout'\], which the block does not sweep"):
        block_jobs({"b": block}, study="s")
