"""The candidate to execute by closed-loop validation trials (`train.pick=validation`).

The offline validation loss does not tell which training seeds, or which epochs of one seed,
succeed in closed loop (docs/findings.md); trials do, as robomimic keeps the checkpoint of the
best rollout success. The candidates are each member's best-validation weights
(`<run>/member<i>/`) and, with `train.pick_every`, its weights at every that many epochs
(`<run>/member<i>/epoch<E>/`, written by the trainer). Each runs `trials` trials of the
validation split (seeds disjoint from the test trials and the demonstrations) in its own folder
(the records of any closed-loop evaluation; `pick.json` there caches its count by key), and the
candidate with the most successes is executed (`choose`). With `train.pick_target` the app trains
the members one by one and stops at the first with a candidate of that many successes. The test
trials never enter the choice.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from ssm_imitation.config import evaluation_record
from ssm_imitation.evaluate.online import evaluate_online
from ssm_imitation.files import atomic_write_json
from ssm_imitation.models.ensemble import member_key
from ssm_imitation.policy.checkpoint import load_checkpoint, snapshot_dir, snapshot_epochs

log = logging.getLogger(__name__)

PICK_FILE = "pick.json"  # in a candidate's folder: {"key", "successes", "trials", "trials_run"}


@dataclass(frozen=True)
class Candidate:
    """Weights the pick may execute: member `member`'s at the end of epoch `epoch`."""

    member: int
    epoch: int
    model: torch.nn.Module
    val_loss: float  # the training objective on the validation demos (the tie-break)
    folder: Path  # its validation trials' records and PICK_FILE


def member_candidates(run_dir: str | Path, i: int, model: torch.nn.Module, summary: dict, every: int | None,
                      epochs: int) -> list[Candidate]:
    """Member i's candidates: its best-validation weights (`model`; `summary` its training summary),
    then its weights at the epochs of `snapshot_epochs(every, epochs)` but its best."""
    folder = Path(run_dir) / member_key(i)
    best = int(summary["best_epoch"])
    out = [Candidate(i, best, model, float(summary["best_val_loss"]), folder)]
    for epoch in snapshot_epochs(every, epochs):
        if epoch != best:
            where = snapshot_dir(folder, epoch)
            snapshot, info = load_checkpoint(where)
            out.append(Candidate(i, epoch, snapshot, float(info["best_val_loss"]), where))
    return out


def candidates(run_dir: str | Path, members: Sequence[torch.nn.Module], summaries: Sequence[dict],
               every: int | None, epochs: int, known: dict[int, list[Candidate]] | None = None) -> list[Candidate]:
    """Every member's candidates (`member_candidates`), member by member; those of `known` (member ->
    its candidates, already loaded) as they are."""
    known = known or {}
    return [c for i, (m, s) in enumerate(zip(members, summaries))
            for c in (known[i] if i in known else member_candidates(run_dir, i, m, s, every, epochs))]


def choose(successes: Sequence[int], val_losses: Sequence[float]) -> int:
    """The index of the candidate to execute: the most successes; ties: the lower validation loss,
    then the lower index."""
    if not successes or len(successes) != len(val_losses):
        raise ValueError(f"need one validation loss per candidate, got {len(successes)} counts and {len(val_losses)} losses")
    return min(range(len(successes)), key=lambda i: (-int(successes[i]), float(val_losses[i]), i))


def validation_successes(evaluate_cfg: DictConfig, task_cfg: DictConfig, bilateral_cfg: DictConfig,
                         cands: Sequence[Candidate], demos, *, seed: int, trials: int, obs_signals: Sequence[str],
                         key: str, best: int = -1) -> list[int]:
    """The successes of each of `cands` in `trials` validation trials of `evaluate_cfg`'s execution
    (its low-pass; in process, no video, no loop-gain probes) at the period the weights were trained
    at (`evaluate.control_period` is the run's execution, not the pick's: a run executed faster, the
    4x row, executes the weights its training period's pick chooses), cached by `key` (the run's
    train key) in each candidate's folder.

    A race (Maron and Moore's Hoeffding races, without the bound's slack): a candidate's trials stop
    once it can no longer reach the most successes of the candidates before it (`best` for those
    of earlier calls), so its count is then a lower bound below that best and `choose` never takes
    it: the choice is the one all trials would give. `PICK_FILE` records the trials run."""
    cfg = OmegaConf.merge(evaluate_cfg, {"split": "validation", "first_trial": 0, "trials": int(trials), "video": False,
                                         "control_period": None,
                                         "stability_every": None, "link": "inprocess", "link_address": None,
                                         "link_key_file": None})
    pick_key = hashlib.sha256(json.dumps([key, evaluation_record(cfg)],
                                         sort_keys=True).encode()).hexdigest()[:16]
    counts = []
    for c in cands:
        cached = _cached(c.folder, pick_key)
        if cached is None:
            def hopeless(successes: int, done: int, bar=best) -> bool:
                return cannot_tie(successes, done, int(trials), bar)

            summary = evaluate_online(cfg, task_cfg, bilateral_cfg, c.model, demos, c.folder, seed=seed,
                                      obs_signals=obs_signals, figures=False, stop=hopeless,
                                      label=f"{type(c.model).__name__} member {c.member} epoch {c.epoch}")
            cached = int(summary["successes"] or 0)
            atomic_write_json(c.folder / PICK_FILE, {"key": pick_key, "successes": cached, "trials": int(trials),
                                                     "trials_run": int(summary["trials"])})
        counts.append(cached)
        best = max(best, cached)
    return counts


def cannot_tie(successes: int, done: int, trials: int, bar: int) -> bool:
    """The race's rule: `successes` in the first `done` of `trials` trials can no longer reach `bar`."""
    return successes + (trials - done) < bar


def trials_run(c: Candidate) -> int | None:
    """How many validation trials candidate `c` ran (fewer than the pick's where the race stopped
    it; None: not recorded, a pick of before the race)."""
    value = _record(c.folder).get("trials_run")
    return value if isinstance(value, int) else None


def _cached(folder: Path, key: str) -> int | None:
    """The successes the folder's PICK_FILE records for `key` (None: none, another key, or unreadable)."""
    record = _record(folder)
    try:
        return int(record["successes"]) if record.get("key") == key else None
    except (KeyError, TypeError, ValueError):
        return None


def _record(folder: Path) -> dict:
    """The candidate folder's PICK_FILE ({} where there is none, or it is unreadable)."""
    try:
        record = json.loads((folder / PICK_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}
