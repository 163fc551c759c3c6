"""The collect stage: a demonstration set collected by teleoperation, reused or resumed.

`collect(task_cfg, collect_cfg, bilateral_cfg, folder, seed=...)` returns `folder` holding the
finished set (`ssm_imitation.data`): reused as it is when it exists, resumed when a run was
interrupted (finished episodes are kept, each written atomically), else collected with a
`Teleoperation` session. Attempts and failure kinds are stored in each episode's info (so in
meta.json) and summarised in `collect_report.json` with the success rate over all attempts.

With `collect.workers` > 1 the demonstrations are collected by that many processes (joblib's
loky), each with its own session, and written as they finish: a demonstration's seeds derive
from its index, so the set is the same whatever the count or the order.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

log = logging.getLogger("ssm_imitation.collect")
REPORT_JSON = "collect_report.json"
REQUIRED_SUCCESS = 0.95  # the scripted operator's success over all attempts (warned about below it)


def collection_report(demos) -> dict:
    """Success over all attempts, failure kinds, corrections and the set's statistics
    (`teleop.statistics.demo_statistics`) of a finished set `demos` (a loaded `Demos`)."""
    from ssm_imitation.teleop.statistics import demo_statistics

    meta = demos.meta
    eps = meta["episodes"]
    attempts = sum(e["attempts"] for e in eps)
    kinds: dict[str, int] = {}
    for e in eps:
        for f in e.get("failed_attempts", []):
            kinds[str(f["failure_kind"])] = kinds.get(str(f["failure_kind"]), 0) + 1
    return {
        "task": meta["task"]["name"],
        "demos": len(eps),
        "attempts": attempts,
        "success_rate": len(eps) / attempts,
        "failure_kinds": kinds,
        "demos_with_corrections": sum(1 for e in eps if e.get("corrections")),
        "truncated": sum(1 for e in eps if e.get("truncated")),  # ran to task.max_duration before the plan ended
        "corrections": sum(len(e.get("corrections", [])) for e in eps),
        "mean_duration_s": float(np.mean([e["duration_s"] for e in eps])),
        "statistics": demo_statistics(demos),
    }


_SESSION: dict = {}  # in a worker process: {configs: its Teleoperation}, built at its first demonstration


def _worker_demo(task_cfg: DictConfig, collect_cfg: DictConfig, bilateral_cfg: DictConfig, seed: int, index: int):
    """(index, episode, info) of demonstration `index`, in a worker process (its session kept)."""
    from omegaconf import OmegaConf

    from ssm_imitation.teleop.session import Teleoperation

    key = "\n".join(OmegaConf.to_yaml(c) for c in (task_cfg, collect_cfg, bilateral_cfg)) + str(seed)
    if key not in _SESSION:
        _SESSION.clear()
        _SESSION[key] = Teleoperation(task_cfg, collect_cfg, bilateral_cfg, seed=seed)
    return (index, *_SESSION[key].demo(index))


def collect(task_cfg: DictConfig, collect_cfg: DictConfig, bilateral_cfg: DictConfig, folder: Path, *,
            seed: int) -> Path:
    """The demonstration set of these configs in `folder` (`data.demo_folder(...)`): reused, resumed
    or collected; returns `folder`."""
    from tqdm import tqdm

    from ssm_imitation.data import EpisodeWriter, collection_meta, finalize, is_finalized, load_demos
    from ssm_imitation.files import atomic_write_json
    from ssm_imitation.teleop.pictures import SIGNALS_PNG, save_pictures
    from ssm_imitation.teleop.session import SIM_DT, Teleoperation

    folder = Path(folder)
    session = None
    if not is_finalized(folder):
        meta = collection_meta(task_cfg, collect_cfg, bilateral_cfg, seed=int(seed), sim_dt=SIM_DT)
        with EpisodeWriter(folder, meta) as writer:  # holds the folder's lock until the last episode
            done = set(writer.done_indices())
            todo = [i for i in range(int(collect_cfg.n_demos)) if i not in done]
            workers = min(int(collect_cfg.workers), len(todo))
            if workers > 1:
                from joblib import Parallel, delayed

                demos = Parallel(n_jobs=workers, batch_size=1, return_as="generator_unordered")(
                    delayed(_worker_demo)(task_cfg, collect_cfg, bilateral_cfg, int(seed), i) for i in todo)
            else:
                session = Teleoperation(task_cfg, collect_cfg, bilateral_cfg, seed=seed) if todo else None
                demos = ((i, *session.demo(i)) for i in todo)
            attempts = 0
            with tqdm(total=len(todo), desc=f"collect {task_cfg.name}", unit="demo", disable=not todo) as bar:
                for n_done, (i, td, info) in enumerate(demos, 1):
                    writer.write(i, td, info)  # each as it finishes: an interrupted run keeps it
                    attempts += info["attempts"]
                    bar.update(1)
                    bar.set_postfix(attempts=attempts, success=f"{n_done / attempts:.0%}")
        finalize(folder)
    demos = load_demos(folder)
    report = collection_report(demos)
    if not (folder / REPORT_JSON).is_file():
        atomic_write_json(folder / REPORT_JSON, report)
    if collect_cfg.pictures and not (folder / SIGNALS_PNG).is_file():
        save_pictures(demos, session or Teleoperation(task_cfg, collect_cfg, bilateral_cfg, seed=seed))
    log.info("%s: %d demos, %d attempts (success %.0f%%), %d corrections -> %s", report["task"], report["demos"],
             report["attempts"], 100 * report["success_rate"], report["corrections"], folder)
    if report["truncated"]:
        log.warning("%s: %d of %d demos ran to the episode limit (task.max_duration=%gs) before the operator "
                    "finished: their motion is cut short", report["task"], report["truncated"], report["demos"],
                    float(task_cfg.max_duration))
    if report["success_rate"] < REQUIRED_SUCCESS:
        log.warning("%s: the operator succeeded on %.0f%% of attempts, below the required %.0f%% (failures %s)",
                    report["task"], 100 * report["success_rate"], 100 * REQUIRED_SUCCESS, report["failure_kinds"])
    return folder
