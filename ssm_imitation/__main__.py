"""The app: `python -m ssm_imitation +model=mamba task=case_loading`.

Stages run in this order, those named in `stages`: collect -> train -> evaluate_offline ->
evaluate_online -> report. Each is skipped when its output exists for the same config: demos are
cached by task and collection config (data.root), and in the run folder the checkpoint and the
sections of metrics.json carry the key of the config that made them. To resume an interrupted run
or add a stage to a finished one, run again with `hydra.run.dir=<run folder>`.

Before any stage the whole config is checked (`ssm_imitation.config_schema`): each problem is one
line `error: <key>=<value>: <what is allowed>` and the exit code is 2; the run folder's records
(config.yaml, metrics.json, .hydra/) are written only once a run is accepted. One app at a time
holds a run folder (`RUN_LOCK`, an flock released when the process ends): a second one is
refused. A run that fails after it was accepted (training diverged, bad data, out of memory)
says so in one line and is marked in metrics.json (`run.status: failed`, `run.error`). Exit
codes: 0 done, 1 bad data or checkpoint (or out of memory), 2 config rejected (also a diverged
training, a run folder in use), 130 interrupted by Ctrl-C, 143 by SIGTERM (finished work kept; run
again to resume).
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import sys
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from ssm_imitation.config import ConfigError, conf_dir, evaluation_record, hydra_argv, register_resolvers
from ssm_imitation.config_schema import InvalidConfig, validate_config
from ssm_imitation.errors import Terminated, interrupt_on_sigterm

register_resolvers()
log = logging.getLogger("ssm_imitation")
_STARTED = time.time() - 1.0  # s, before Hydra makes the run folder (1 s: coarse file-system clocks)
if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless: offscreen rendering (figures, video) through EGL

RECORD_FILE = "config.yaml"  # the resolved config of the run, written once the run is accepted
HYDRA_RECORDS = ".hydra"  # Hydra's records of the job (config, hydra, overrides), written by the app with config.yaml
RUN_LOCK = ".app.lock"  # held by the app running in a run folder (its pid inside)


def check_run_folder(run_dir: Path, key: str) -> None:
    """Refuse a run folder that holds a run of another training config (ConfigError); nothing is written."""
    from ssm_imitation.report import read_metrics
    from ssm_imitation.train.checkpoint import recorded_train_key

    recorded = {recorded_train_key(run_dir), read_metrics(run_dir).get("run", {}).get("train_key")} - {None, key}
    if recorded:
        raise ConfigError(f"{run_dir} holds a run of another config (train key {sorted(recorded)[0]}, this config "
                          f"{key}); use a new run folder, or run it again with the config it was made with")


def _load_demos(cfg: DictConfig, folder: Path, required: bool = True):
    """The demonstration set in `folder`, checked against this config; None if it is not collected
    and not `required`."""
    from ssm_imitation.data import is_finalized, load_demos

    if not is_finalized(folder):
        if not required:
            return None
        raise ConfigError(f"no demonstrations at {folder}; add the collect stage (stages=[collect,...])")
    expect = {"task": {"name": cfg.task.name, "control_period": float(cfg.task.control_period)},
              "collect": {"n_demos": int(cfg.collect.n_demos), "n_train": int(cfg.collect.n_train)}}
    return load_demos(folder, expect=expect)


def _key(*parts) -> str:
    return hashlib.sha256("|".join(map(str, parts)).encode()).hexdigest()[:16]


def run(cfg: DictConfig, run_dir: Path, choices: dict, records: dict[str, str] | None = None,
        share_from: Path | None = None) -> dict:
    """Run the configured stages into `run_dir`; returns metrics.json's content.

    With `share_from` (a study's sweep folder) the train stage takes a finished training of the same
    train key from another run folder there (`borrow_training`; metrics.json's train.borrowed_from).

    Nothing is written into `run_dir` until the run is accepted: the whole config passed
    `validate_config` (InvalidConfig otherwise), the folder holds no run of another training
    config, the training demos fit the window (ConfigError otherwise), without the train stage
    the folder has this config's checkpoint to evaluate (CheckpointError), and no other app holds
    the folder (ConfigError). Then config.yaml, the "run" section of metrics.json and `records`
    (path in `run_dir` -> text) are written, and the stages run holding the folder; an error in
    them marks the run failed in metrics.json (`run.status`, `run.error`) and is raised again.
    """
    validate_config(cfg, choices)
    from ssm_imitation.data import demo_folder
    from ssm_imitation.train import train_key

    seed = int(cfg.seed)
    key = train_key(cfg)
    check_run_folder(run_dir, key)
    _check_free(run_dir)  # early, before collecting or loading anything (taken for good below)
    stages = set(cfg.stages)
    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=seed)  # the one place
    warm = None
    if share_from is None and {"train", "evaluate_online"} & stages:  # a first run: the later stages'
        from ssm_imitation import warmup                               # kernels compiled while it collects

        warm = warmup.start(cfg.task.name, cfg.model.get("_target_"))
    try:
        return _accepted(cfg, run_dir, choices, records, share_from, key, stages, folder)
    finally:
        if warm is not None:
            warmup.stop(warm)


def _accepted(cfg: DictConfig, run_dir: Path, choices: dict, records: dict[str, str] | None, share_from: Path | None,
              key: str, stages: set, folder: Path) -> dict:
    """`run` from its collect stage on (see there)."""
    from ssm_imitation.config import resolved
    from ssm_imitation.files import atomic_write_text
    from ssm_imitation.report import update_metrics
    from ssm_imitation.policy.checkpoint import load_policy
    from ssm_imitation.train.trainer import check_lengths

    seed = int(cfg.seed)
    demos, policy = None, None
    if "collect" in stages:
        from ssm_imitation.teleop.collection import collect

        log.info("demos: %s", collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=seed))  # the demo cache
    if "train" in stages:
        demos = _load_demos(cfg, folder)
        check_lengths(cfg.window.length, int(cfg.train.horizon), float(cfg.task.control_period), demos.episodes("train"))
    elif {"evaluate_offline", "evaluate_online"} & stages:
        policy = load_policy(run_dir)  # this config's (check_run_folder), or CheckpointError: nothing to evaluate

    with _holding(run_dir):
        # accepted: the run's records
        for name, text in {RECORD_FILE: OmegaConf.to_yaml(resolved(cfg)), **(records or {})}.items():
            atomic_write_text(run_dir / name, text)
        metrics = update_metrics(run_dir, "run", {
            "model": choices.get("model"), "task": cfg.task.name, "window": cfg.window.name,
            "a_init": cfg.a_init.name if "a_init" in cfg.model else None, "seed": seed, "train_key": key})
        try:
            return _stages(cfg, run_dir, choices, key, folder, metrics, demos, policy, share_from)
        except Exception as e:  # the run's records say it failed, and why (the app prints the line)
            update_metrics(run_dir, "run", {**metrics["run"], "status": "failed", "error": _first_line(e)})
            raise


def _in_use(run_dir: Path, who: str) -> ConfigError:
    return ConfigError(f"{run_dir} is in use by another run of the app ({who}); wait for it to end, "
                       "or use another run folder")


def _check_free(run_dir: Path) -> None:
    """ConfigError if another app holds `run_dir` now (nothing is created or written)."""
    from ssm_imitation.files import lock_holder

    holder = lock_holder(run_dir / RUN_LOCK)
    if holder is not None:
        raise _in_use(run_dir, "this process" if holder == str(os.getpid()) else f"process {holder}")


def _holding(run_dir: Path):
    """The lock of `run_dir` (`RUN_LOCK`), held for a `with` block; ConfigError if another app
    holds it (a second job into one folder would train and log every epoch twice)."""
    from ssm_imitation.files import LockHeld, hold_lock

    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        return hold_lock(run_dir / RUN_LOCK, wait=False)
    except LockHeld as e:
        raise _in_use(run_dir, "this process" if e.mine else f"process {e.holder}") from None


def _first_line(e: BaseException) -> str:
    """The first line of an error's message (its type's name when it has none)."""
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _stages(cfg: DictConfig, run_dir: Path, choices: dict, key: str, folder: Path, metrics: dict, demos, policy,
            share_from: Path | None) -> dict:
    """The stages of an accepted run (see `run`) after its records; `demos` and `policy` as `run`
    loaded them (None if it did not). Returns metrics.json's content."""
    from ssm_imitation.config import resolved
    from ssm_imitation.evaluate.pick import PICK_FILE
    from ssm_imitation.report import update_metrics, write_report
    from ssm_imitation.train import train
    from ssm_imitation.train.checkpoint import borrow_training

    seed, stages, figures = int(cfg.seed), set(cfg.stages), bool(cfg.figures)
    logger = _logger(cfg, run_dir, choices)  # after the acceptance: it makes <run>/logs
    if "train" in stages:
        lender = borrow_training(run_dir, key, share_from, also=(PICK_FILE,)) if share_from is not None else None
        if lender is not None:
            log.info("train: the same training (key %s) finished in %s; taken from there", key, lender)
        enough, known = _enough(cfg, run_dir, key, demos) if cfg.train.pick_target is not None else (None, {})
        result = train(cfg.train, cfg.model, cfg.window, demos, run_dir, seed=seed, key=key, record=resolved(cfg),
                       logger=logger, objective=cfg.get("objective"), figures=figures, enough=enough)
        policy = result.model
        trained = metrics.get("train") or {}
        lender = lender or (trained.get("borrowed_from") if trained.get("key") == key else None)
        metrics = update_metrics(run_dir, "train", {"key": key, **result.summary(), "borrowed_from": lender})
        if result.members and cfg.train.pick == "validation":
            policy, metrics = _pick(cfg, run_dir, key, result, demos, metrics, known)
    if "evaluate_offline" in stages:
        if metrics.get("offline", {}).get("key") == key:
            log.info("evaluate_offline: cached in %s", run_dir)
        else:
            from ssm_imitation.evaluate.offline import evaluate_offline

            demos = demos or _load_demos(cfg, folder)
            offline = evaluate_offline(policy, demos, run_dir if figures else None, horizon=int(cfg.train.horizon))
            metrics = update_metrics(run_dir, "offline", {"key": key, **offline})
            log.info("offline RMSE %.4f (mean over %d test demos)", offline["rmse"]["mean"], offline["n_trials"])
            if logger is not None:
                for name in ("rmse", "rmse_pos_rad", "rmse_torque_nm"):
                    logger.log_scalar(f"offline/{name}", offline[name]["mean"], step=0)
    if "evaluate_online" in stages:
        online_key = _key(key, evaluation_record(cfg.evaluate))
        if metrics.get("online", {}).get("key") == online_key:
            log.info("evaluate_online: cached in %s", run_dir)
        else:
            from ssm_imitation.evaluate.online import evaluate_online, model_label
            from ssm_imitation.policy import execution_period

            speed = float(cfg.task.control_period) / execution_period(cfg.task.control_period,
                                                                      cfg.evaluate.control_period)
            name = getattr(policy, "label", type(policy).__name__)
            pick = (metrics.get("train") or {}).get("pick")  # train.pick=validation's record
            name = f"{name} best of {len(pick['successes'])}" if pick else name
            label = model_label(name, cfg.window.name, speed, cfg.evaluate.lpf_tau)
            demos = demos or _load_demos(cfg, folder, required=False)
            online = evaluate_online(cfg.evaluate, cfg.task, cfg.bilateral, policy, demos, run_dir, seed=seed,
                                     obs_signals=list(cfg.collect.obs_signals), label=label, logger=logger,
                                     figures=figures)
            metrics = update_metrics(run_dir, "online", {"key": online_key, **online})
            if logger is not None and online.get("successes") is not None:
                logger.log_scalar("online/successes", online["successes"], step=0)
                logger.log_scalar("online/success_rate", online["success_rate"], step=0)
    if "report" in stages:
        log.info("report: %s", write_report(run_dir, metrics))
    return metrics


def _pick_args(cfg: DictConfig, key: str, demos) -> dict:
    """The arguments of `evaluate.pick.validation_successes` for this run, but the candidates."""
    return dict(evaluate_cfg=cfg.evaluate, task_cfg=cfg.task, bilateral_cfg=cfg.bilateral, demos=demos,
                seed=int(cfg.seed), trials=int(cfg.train.pick_trials), obs_signals=list(cfg.collect.obs_signals),
                key=key)


def _enough(cfg: DictConfig, run_dir: Path, key: str, demos) -> tuple:
    """`train.pick_target`'s stop for the trainer: member i is enough when one of its candidates has
    that many validation successes (their trials run now, and the pick reads their counts back).
    Returns (the stop, member -> its candidates as the stop loaded them, for the pick)."""
    from ssm_imitation.evaluate.pick import member_candidates, validation_successes

    best = [-1]  # the most successes of the members so far: the race's bar for the next ones
    known: dict = {}

    def enough(i: int, result) -> bool:
        known[i] = member_candidates(run_dir, i, result.model, result.summary(), cfg.train.pick_every,
                                     int(cfg.train.epochs))
        best[0] = max(best[0], *validation_successes(cands=known[i], best=best[0], **_pick_args(cfg, key, demos)))
        return best[0] >= int(cfg.train.pick_target)

    return enough, known


def _pick(cfg: DictConfig, run_dir: Path, key: str, result, demos, metrics: dict, known: dict) -> tuple:
    """`train.pick=validation`: the candidate (a member's best-validation weights, or its weights
    at an epoch of `train.pick_every`) with the most validation successes (`evaluate.pick`)
    becomes the run's checkpoint and policy; metrics.json's train.pick says which, and every
    candidate's count. `known`: the candidates `_enough` loaded. Returns (policy, metrics)."""
    from ssm_imitation.config import resolved
    from ssm_imitation.evaluate.pick import candidates, choose, trials_run, validation_successes
    from ssm_imitation.models import SeedEnsemble
    from ssm_imitation.policy.checkpoint import MODEL_FILE, save_checkpoint
    from ssm_imitation.report import update_metrics

    members = list(result.model.members) if isinstance(result.model, SeedEnsemble) else [result.model]
    cands = candidates(run_dir, members, result.members, cfg.train.pick_every, int(cfg.train.epochs), known)
    counts = validation_successes(cands=cands, **_pick_args(cfg, key, demos))
    chosen = cands[choose(counts, [c.val_loss for c in cands])]
    trials = int(cfg.train.pick_trials)
    log.info("pick: member %d, epoch %d, of %d candidates of %d members (validation successes %s of %d each)",
             chosen.member, chosen.epoch, len(cands), len(members), counts, trials)
    record = {"member": chosen.member, "epoch": chosen.epoch, "seed": result.members[chosen.member]["seed"],
              "candidates": [[c.member, c.epoch] for c in cands], "successes": counts, "trials": trials,
              "trials_run": [trials_run(c) for c in cands]}
    save_checkpoint(run_dir / MODEL_FILE, chosen.model.state_dict(), resolved(cfg),
                    {"train_key": key, "picked_member": chosen.member, "picked_epoch": chosen.epoch,
                     "epochs": int(cfg.train.epochs), "best_val_loss": chosen.val_loss, "complete": True})
    return chosen.model.eval(), update_metrics(run_dir, "train", {**metrics["train"], "pick": record})


def _logger(cfg: DictConfig, run_dir: Path, choices: dict):
    """The run's TorchRL logger (`logger` group; None if the config has none), with the run config
    as its hyperparameters."""
    if cfg.get("logger") is None:
        return None
    from ssm_imitation.config import resolved
    from ssm_imitation.report.loggers import flat_params, make_logger

    logger = make_logger(cfg.logger, run_dir, f"{cfg.task.name}_{choices.get('model')}_{cfg.window.name}")
    logger.log_hparams(flat_params({k: v for k, v in resolved(cfg).items() if k != "logger"}))
    return logger


def _user_errors() -> tuple[type[BaseException], ...]:
    """Errors in the data, a checkpoint or the link's key that are the user's to fix, and running
    out of memory: shown as one line, no traceback."""
    import torch

    from ssm_imitation.data import DatasetError
    from ssm_imitation.policy.udp_link import LinkError
    from ssm_imitation.policy.checkpoint import CheckpointError

    return CheckpointError, DatasetError, LinkError, MemoryError, torch.OutOfMemoryError


def _hydra_records(cfg: DictConfig) -> dict[str, str]:
    """Hydra's records of this job: what Hydra itself writes before the job when `hydra.output_subdir`
    is set (conf/config.yaml sets it to null, so a rejected run cannot overwrite them)."""
    from hydra.core.hydra_config import HydraConfig

    return {f"{HYDRA_RECORDS}/config.yaml": OmegaConf.to_yaml(cfg),
            f"{HYDRA_RECORDS}/hydra.yaml": OmegaConf.to_yaml(HydraConfig.instance().cfg),
            f"{HYDRA_RECORDS}/overrides.yaml": OmegaConf.to_yaml(HydraConfig.get().overrides.task)}


def _job_config(overrides: list[str]) -> tuple[DictConfig, dict]:
    """A study job's composed config (no hydra node) and its group choices, inside the running app."""
    from hydra import compose

    cfg = compose(config_name="config", overrides=overrides, return_hydra_config=True)
    choices = dict(cfg.hydra.runtime.choices)
    OmegaConf.set_struct(cfg, False)
    del cfg["hydra"]
    OmegaConf.set_struct(cfg, True)
    return cfg, choices


def _run_study_job(cfg: DictConfig, hc) -> dict:
    """One job of a study (`ssm_imitation.study`): its own config, composed from the command line's
    overrides (without the sweep's `study.job` and Hydra's) and the job's, in `<sweep dir>/<job name>`."""
    from ssm_imitation.study import study_jobs

    jobs = study_jobs(cfg.study)
    index = int(cfg.study.job)
    if not 0 <= index < len(jobs):
        raise ConfigError(f"study.job={index}: study {cfg.study.name!r} has jobs 0..{len(jobs) - 1}")
    job = jobs[index]
    keep = [o for o in hc.overrides.task if not o.split("=")[0].lstrip("+~").startswith(("study.job", "hydra"))]
    overrides = [*keep, *job.overrides]
    job_cfg, choices = _job_config(overrides)
    run_dir = Path(hc.sweep.dir) / job.name
    log.info("study %s job %d/%d: %s", cfg.study.name, index + 1, len(jobs), job.name)
    records = {f"{HYDRA_RECORDS}/config.yaml": OmegaConf.to_yaml(job_cfg),
               f"{HYDRA_RECORDS}/overrides.yaml": OmegaConf.to_yaml(overrides)}
    return run(job_cfg, run_dir, choices, records=records, share_from=Path(hc.sweep.dir))


def _reject(run_dir: Path, lines: list[str]) -> None:
    """Print a rejected run's problems (one line each), remove the folder Hydra made for it if it
    holds nothing but the empty log Hydra opened in this process, and exit with code 2."""
    print("\n".join(f"error: {line}" for line in lines), file=sys.stderr)
    entries = list(run_dir.iterdir()) if run_dir.is_dir() else []
    made_now = entries and all(p.is_file() and p.suffix == ".log" and p.stat().st_size == 0
                               and p.stat().st_mtime >= _STARTED for p in entries)
    if made_now and run_dir.resolve() not in (Path.cwd(), *Path.cwd().parents):
        shutil.rmtree(run_dir, ignore_errors=True)
    raise SystemExit(2)


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    try:
        if cfg.get("study") is not None and cfg.study.get("job") is not None:
            return _run_study_job(cfg, hc)
        return run(cfg, run_dir, dict(hc.runtime.choices), records=_hydra_records(cfg))
    except InvalidConfig as e:  # raised before anything heavy is imported: fast
        _reject(run_dir, e.problems)
    except ConfigError as e:
        _reject(run_dir, [str(e)])
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (Terminated)
        how = "terminated (SIGTERM)" if isinstance(e, Terminated) else "interrupted"
        print(f"{how}; resume with hydra.run.dir={run_dir}", file=sys.stderr)
        raise SystemExit(getattr(e, "exit_code", 130)) from None
    except _user_errors() as e:
        if isinstance(e, MemoryError) or "out of memory" in str(e):
            raise SystemExit(f"error: out of memory ({_first_line(e)}); use smaller sizes (model widths and layers, "
                             "train.batch_size, window.length)") from None
        raise SystemExit(f"error: {_first_line(e)}") from None


def cli() -> None:
    """`python -m ssm_imitation` and the console script `ssm-imitation`: Hydra's flags anywhere on
    the line; SIGTERM stops it as Ctrl-C does (`errors.interrupt_on_sigterm`)."""
    interrupt_on_sigterm()
    sys.argv[1:] = hydra_argv(sys.argv[1:])
    try:
        main()
    except KeyboardInterrupt as e:  # before the run started (imports, config composition)
        raise SystemExit(getattr(e, "exit_code", 130)) from None


if __name__ == "__main__":
    cli()
