"""The app: `python -m ssm_imitation +model=mamba task=case_loading`.

Stages run in this order, those named in `stages`: collect -> train -> evaluate_offline ->
evaluate_online -> report. Each is skipped when its output exists for the same config: demos are
cached by task and collection config (data.root), and in the run folder the checkpoint and the
sections of metrics.json carry the key of the config that made them. To resume an interrupted run
or add a stage to a finished one, run again with `hydra.run.dir=<run folder>`.
"""

from __future__ import annotations

import hashlib
import logging
import os
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from ssm_imitation.config import conf_dir, register_resolvers

register_resolvers()
log = logging.getLogger("ssm_imitation")
if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless: offscreen rendering (figures, video) through EGL

STAGES = ("collect", "train", "evaluate_offline", "evaluate_online", "report")


def _default_choice(group: str) -> str | None:
    """The option of `group` in the primary config's defaults list."""
    for entry in OmegaConf.load(conf_dir() / "config.yaml").defaults:
        if isinstance(entry, DictConfig) and group in entry:
            return entry[group]
    return None


def check_config(cfg: DictConfig, choices: dict) -> None:
    """Reject stage lists and option combinations that cannot run (ConfigError)."""
    from ssm_imitation.config import ConfigError

    unknown = [s for s in cfg.stages if s not in STAGES]
    if unknown:
        raise ConfigError(f"unknown stage(s) {unknown}; stages are {list(STAGES)}")
    a_init = choices.get("a_init")
    if "a_init" not in cfg.model and a_init is not None and a_init != _default_choice("a_init"):
        raise ConfigError(f"a_init={a_init} sets Mamba's A matrix, but model {choices.get('model')} has none; "
                          "drop the a_init override or use +model=mamba")


def _load_demos(cfg: DictConfig, folder: Path, required: bool = True):
    """The demonstration set in `folder`, checked against this config; None if it is not collected
    and not `required`."""
    from ssm_imitation.config import ConfigError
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


def run(cfg: DictConfig, run_dir: Path, choices: dict) -> dict:
    """Run the configured stages into `run_dir`; returns metrics.json's content."""
    from ssm_imitation.config import ConfigError, resolved
    from ssm_imitation.data import demo_folder
    from ssm_imitation.data.atomic import atomic_write_text
    from ssm_imitation.report import read_metrics, update_metrics, write_report
    from ssm_imitation.train import load_policy, train, train_key
    from ssm_imitation.train.checkpoint import read_checkpoint

    check_config(cfg, choices)
    seed = int(cfg.seed)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.yaml", OmegaConf.to_yaml(resolved(cfg)))
    key = train_key(cfg)
    update_metrics(run_dir, "run", {
        "model": choices.get("model"), "task": cfg.task.name, "window": cfg.window.name,
        "a_init": cfg.a_init.name if "a_init" in cfg.model else None, "seed": seed, "train_key": key})
    stages = set(cfg.stages)
    metrics = read_metrics(run_dir)
    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=seed)  # the one place
    demos, policy = None, None

    if "collect" in stages:
        from ssm_imitation.teleop.collection import collect

        log.info("demos: %s", collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=seed))
    if "train" in stages:
        demos = _load_demos(cfg, folder)
        result = train(cfg.train, cfg.model, cfg.window, demos, run_dir, seed=seed, key=key, record=resolved(cfg))
        policy = result.model
        metrics = update_metrics(run_dir, "train", {"key": key, **result.summary()})
    if {"evaluate_offline", "evaluate_online"} & stages and policy is None:
        if read_checkpoint(run_dir)[2]["train_key"] != key:
            raise ConfigError(f"the checkpoint in {run_dir} was trained with another config; add the train stage")
        policy = load_policy(run_dir)
    if "evaluate_offline" in stages:
        if metrics.get("offline", {}).get("key") == key:
            log.info("evaluate_offline: cached in %s", run_dir)
        else:
            from ssm_imitation.evaluate.offline import evaluate_offline

            demos = demos or _load_demos(cfg, folder)
            offline = evaluate_offline(policy, demos, run_dir, horizon=int(cfg.train.horizon))
            metrics = update_metrics(run_dir, "offline", {"key": key, **offline})
            log.info("offline RMSE %.4f (mean over %d test demos)", offline["rmse"]["mean"], offline["n_trials"])
    if "evaluate_online" in stages:
        online_key = _key(key, OmegaConf.to_container(cfg.evaluate, resolve=True))
        if metrics.get("online", {}).get("key") == online_key:
            log.info("evaluate_online: cached in %s", run_dir)
        else:
            from ssm_imitation.evaluate.online import evaluate_online, model_label
            from ssm_imitation.policy import execution_period

            speed = float(cfg.task.control_period) / execution_period(cfg.task.control_period,
                                                                      cfg.evaluate.control_period)
            label = model_label(type(policy).__name__, cfg.window.name, speed, cfg.evaluate.lpf_tau)
            demos = demos or _load_demos(cfg, folder, required=False)
            online = evaluate_online(cfg.evaluate, cfg.task, cfg.bilateral, policy, demos, run_dir, seed=seed,
                                     obs_signals=list(cfg.collect.obs_signals), label=label)
            metrics = update_metrics(run_dir, "online", {"key": online_key, **online})
    if "report" in stages:
        log.info("report: %s", write_report(run_dir, metrics))
    return metrics


def _user_errors() -> tuple[type[BaseException], ...]:
    """Errors that are the user's to fix: shown as one line, no traceback."""
    from ssm_imitation.config import ConfigError
    from ssm_imitation.data import DatasetError
    from ssm_imitation.train import CheckpointError

    return ConfigError, CheckpointError, DatasetError


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> dict:
    if "model" not in cfg:
        models = sorted(p.stem for p in (conf_dir() / "model").glob("*.yaml"))
        raise SystemExit(f"choose a model with +model=NAME; models: {', '.join(models)}")
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    try:
        return run(cfg, run_dir, dict(hc.runtime.choices))
    except _user_errors() as e:
        raise SystemExit(f"error: {e}") from None
    except KeyboardInterrupt:
        raise SystemExit(f"interrupted; resume with hydra.run.dir={run_dir}") from None


if __name__ == "__main__":
    main()
