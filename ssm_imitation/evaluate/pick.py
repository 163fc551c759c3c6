"""A seed ensemble's best member by closed-loop validation trials (`train.pick=validation`).

The offline validation loss does not tell which training seeds succeed in closed loop
(docs/findings.md); trials do, as robomimic keeps the checkpoint of the best rollout success.
Each member runs `trials` trials of the validation split (seeds disjoint from the test trials and
the demonstrations) in its own run folder (`<run>/member<i>/online/`, the records of any
closed-loop evaluation; `pick.json` there caches its count by key), and the member with the most
successes is executed (`choose`). The test trials never enter the choice.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ssm_imitation.evaluate.online import evaluate_online
from ssm_imitation.files import atomic_write_json
from ssm_imitation.models.ensemble import SeedEnsemble, member_key

log = logging.getLogger(__name__)

PICK_FILE = "pick.json"  # in a member's folder: {"key", "successes", "trials"}


def choose(successes: Sequence[int], val_losses: Sequence[float]) -> int:
    """The index of the member to execute: the most successes; ties: the lower validation loss,
    then the lower index."""
    if not successes or len(successes) != len(val_losses):
        raise ValueError(f"need one validation loss per member, got {len(successes)} counts and {len(val_losses)} losses")
    return min(range(len(successes)), key=lambda i: (-int(successes[i]), float(val_losses[i]), i))


def pick_member(evaluate_cfg: DictConfig, task_cfg: DictConfig, bilateral_cfg: DictConfig, ensemble: SeedEnsemble,
                val_losses: Sequence[float], demos, run_dir: str | Path, *, seed: int, trials: int,
                obs_signals: Sequence[str], key: str) -> tuple[int, list[int]]:
    """(index of the member to execute, validation successes of every member): each member of
    `ensemble` in `trials` validation trials of `evaluate_cfg`'s execution (its period and
    low-pass; in process, no video, no loop-gain probes), cached by `key` (the run's train key)."""
    cfg = OmegaConf.merge(evaluate_cfg, {"split": "validation", "trials": int(trials), "video": False,
                                         "stability_every": None, "link": "inprocess", "link_address": None,
                                         "link_key_file": None})
    pick_key = hashlib.sha256(json.dumps([key, OmegaConf.to_container(cfg, resolve=True)],
                                         sort_keys=True).encode()).hexdigest()[:16]
    counts = []
    for i, member in enumerate(ensemble.members):
        folder = Path(run_dir) / member_key(i)
        cached = _cached(folder / PICK_FILE, pick_key)
        if cached is None:
            summary = evaluate_online(cfg, task_cfg, bilateral_cfg, member, demos, folder, seed=seed,
                                      obs_signals=obs_signals, label=f"{type(member).__name__} member {i}",
                                      figures=False)
            cached = int(summary["successes"] or 0)
            atomic_write_json(folder / PICK_FILE, {"key": pick_key, "successes": cached, "trials": int(trials)})
        counts.append(cached)
    best = choose(counts, val_losses)
    log.info("pick: member %d of %d (validation successes %s of %d each)", best, len(counts), counts, trials)
    return best, counts


def _cached(path: Path, key: str) -> int | None:
    """The successes recorded in `path` for `key` (None: none, another key, or unreadable)."""
    try:
        record = json.loads(path.read_text())
        return int(record["successes"]) if record.get("key") == key else None
    except (OSError, ValueError, KeyError, TypeError):
        return None
