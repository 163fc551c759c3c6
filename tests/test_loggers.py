"""Logging through TorchRL's loggers: the `logger` group (csv default, tensorboard, wandb, mlflow),
what the trainer and the app log, the closed-loop video."""

from __future__ import annotations

import csv
import importlib.util

import pytest
import torch
from synthetic_demos import write_synthetic_demos

from ssm_imitation.__main__ import run
from ssm_imitation.config import compose
from ssm_imitation.report.loggers import LOG_DIR, make_logger

LENGTHS = [30, 34, 30, 32, 31, 33]  # model steps per synthetic demo (3 s at 100 ms)
SHORT = ["task=cup_placing", "task.max_duration=3.0", "collect.n_demos=6", "collect.n_train=4", "train.epochs=3"]


def _scalars(run_dir, exp_name, name) -> list[tuple[int, float]]:
    path = run_dir / LOG_DIR / exp_name / "scalars" / f"{name}.csv"
    return [(int(s), float(v)) for s, v in csv.reader(path.read_text().splitlines())]


def test_groups_build_torchrl_loggers(tmp_path):
    from torchrl.record.loggers import CSVLogger, TensorboardLogger

    cfg = compose(["+model=lstm"])
    assert cfg.logger._target_ == "torchrl.record.loggers.CSVLogger"  # the default
    csv_logger = make_logger(cfg.logger, tmp_path, "exp")
    assert isinstance(csv_logger, CSVLogger)
    csv_logger.log_scalar("a/b", 0.5, step=3)
    assert _scalars(tmp_path, "exp", "a/b") == [(3, 0.5)]
    if importlib.util.find_spec("tensorboard") is None:
        pytest.skip("tensorboard is not installed (extra 'tensorboard')")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    tb = make_logger(compose(["+model=lstm", "logger=tensorboard"]).logger, tmp_path / "tb", "exp")
    assert isinstance(tb, TensorboardLogger)
    tb.log_scalar("train/loss", 0.25, step=7)
    tb.experiment.flush()
    acc = EventAccumulator(str(tmp_path / "tb" / LOG_DIR / "exp")).Reload()
    assert [(e.step, e.value) for e in acc.Scalars("train/loss")] == [(7, 0.25)]


@pytest.mark.parametrize("option,module", [("wandb", "wandb"), ("mlflow", "mlflow")])
def test_optional_backends(option, module, tmp_path, monkeypatch):
    if importlib.util.find_spec(module) is None:
        pytest.skip(f"{module} is not installed (extra '{option}')")
    overrides = ["+model=lstm", f"logger={option}"] + (["logger.offline=true"] if option == "wandb" else [])
    monkeypatch.setenv("WANDB_MODE", "offline")
    logger = make_logger(compose(overrides).logger, tmp_path, "exp")
    logger.log_scalar("train/loss", 0.125, step=1)
    logger.log_hparams({"train.lr": 0.001})
    if option == "mlflow":
        import mlflow

        runs = mlflow.search_runs(experiment_names=["exp"])
        assert runs["metrics.train/loss"].tolist() == [0.125]
    else:
        logger.experiment.finish()
        assert list((tmp_path / LOG_DIR).rglob("*.wandb"))  # the offline run file


def test_app_logs_training_evaluation_and_video(tmp_path):
    root = tmp_path / "demos"
    base = ["+model=mamba", f"data.root={root}", *SHORT]
    write_synthetic_demos(compose(base), LENGTHS)
    cfg = compose([*base, "stages=[train,evaluate_offline,evaluate_online]", "evaluate.trials=1",
                   "evaluate.video=true"])
    run_dir = tmp_path / "run"
    metrics = run(cfg, run_dir, {"model": "mamba", "a_init": "learned"})
    exp = "cup_placing_mamba_w20"
    loss = _scalars(run_dir, exp, "train/loss")
    assert [s for s, _ in loss] == [1, 2, 3]
    history = metrics["train"]
    assert loss[-1][1] == pytest.approx(history["final_train_loss"])
    assert _scalars(run_dir, exp, "train/val_loss")[history["best_epoch"] - 1][1] == pytest.approx(history["best_val_loss"])
    assert [v for _, v in _scalars(run_dir, exp, "train/lr")] == [1e-3] * 3
    assert all(v > 0 for _, v in _scalars(run_dir, exp, "train/grad_norm") + _scalars(run_dir, exp, "train/epoch_time_s"))
    assert _scalars(run_dir, exp, "offline/rmse") == [(0, pytest.approx(metrics["offline"]["rmse"]["mean"]))]
    assert (run_dir / LOG_DIR / exp / "texts").is_dir()  # the run config as hyperparameters
    video = torch.load(run_dir / LOG_DIR / exp / "videos" / "online" / "trial_0.pt")
    assert video.dtype == torch.uint8 and video.shape[:3] == (1, 30, 3)  # [N, T, C, H, W]: one frame per period
    online = metrics["online"]
    assert _scalars(run_dir, exp, "online/successes") == [(0, online["successes"])]
    assert _scalars(run_dir, exp, "online/success_rate") == [(0, online["success_rate"])]
