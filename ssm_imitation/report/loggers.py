"""The run's metric logger: a TorchRL logger (`torchrl.record.loggers`) from the `logger` config group.

    logger=csv (default) | tensorboard | wandb | mlflow

Each option is the `_target_` of one TorchRL Logger class and its arguments (their schema is in
`ssm_imitation.config_schema.groups.LOGGERS`); `make_logger` adds the experiment name and, where the
option leaves its location null, a place in the run folder (`<run>/logs`).
What is logged, by whom (step = epoch for training, 0 for the evaluations):

    train/loss, train/val_loss     normalised MSE per epoch            (train.trainer)
    train/lr, train/grad_norm      learning rate, mean global gradient norm before clipping
    train/epoch_time_s             wall time of the epoch (s)
    offline/rmse, offline/rmse_pos_rad, offline/rmse_torque_nm   mean over the test demos (the app)
    online/success_rate, online/successes                         closed loop (the app)
    online/trial                   the first trial's video when evaluate.video (evaluate.online)
"""

from __future__ import annotations

import os
from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

LOG_DIR = "logs"  # sub-folder of the run folder
LOCATION_KEYS = ("log_dir", "save_dir", "tracking_uri")  # the loggers' location arguments (tracking_uri: a URI)


def make_logger(logger_cfg: DictConfig, run_dir: str | Path, exp_name: str):
    """The TorchRL logger of the `logger` config subtree, named `exp_name`, writing under
    `run_dir/logs` where its option gives no location."""
    cfg = OmegaConf.to_container(logger_cfg, resolve=True) if isinstance(logger_cfg, DictConfig) else dict(logger_cfg)
    where = (Path(run_dir) / LOG_DIR).resolve()
    for key in LOCATION_KEYS:
        if key in cfg and cfg[key] is None:
            where.mkdir(parents=True, exist_ok=True)
            cfg[key] = (where / "mlruns").as_uri() if key == "tracking_uri" else str(where)
            if key == "tracking_uri":  # MLflow >= 3 refuses a file store unless asked: this one is chosen
                os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    return instantiate(cfg, exp_name=exp_name)


def flat_params(cfg: dict, prefix: str = "") -> dict:
    """A nested config as one level of "a.b.c": scalar (lists as strings), for `log_hparams`."""
    out = {}
    for k, v in cfg.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flat_params(v, f"{name}."))
        else:
            out[name] = v if isinstance(v, (int, float, str, bool)) or v is None else str(v)
    return out
