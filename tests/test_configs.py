"""Every config group option composes; every model option builds its encoder; the app prints a config."""

from __future__ import annotations

import subprocess
import sys

import hydra
import pytest
import torch
from omegaconf import OmegaConf

from ssm_imitation.config import compose, conf_dir
from ssm_imitation.models import LSTM, Mamba, Replay, Transformer

GROUPS = sorted(d.name for d in conf_dir().iterdir() if d.is_dir() and d.name not in ("hydra", "experiment"))
OPTIONS = [(g, p.stem) for g in GROUPS for p in sorted((conf_dir() / g).glob("*.yaml"))]
MODELS = {"mamba": Mamba, "mamba_paper": Mamba, "lstm": LSTM, "transformer": Transformer, "replay": Replay,
          "replay_mean": Replay}


def test_model_options_are_the_encoders():
    assert {p.stem for p in (conf_dir() / "model").glob("*.yaml")} == set(MODELS)


@pytest.mark.parametrize("group,option", OPTIONS, ids=[f"{g}={o}" for g, o in OPTIONS])
def test_every_group_option_composes(group, option):
    overrides = [f"+model={option}"] if group == "model" else ["+model=mamba", f"{group}={option}"]
    cfg = compose(overrides)
    OmegaConf.resolve(cfg)  # every interpolation resolves
    if "@package _global_" not in (conf_dir() / group / f"{option}.yaml").read_text():
        assert cfg[group] is not None


@pytest.mark.parametrize("window", ["w20", "full"])
@pytest.mark.parametrize("model", list(MODELS))
def test_every_model_builds_for_every_window(model, window):
    cfg = compose([f"+model={model}", f"window={window}"])
    encoder = hydra.utils.instantiate(cfg.model)
    assert isinstance(encoder, MODELS[model])
    if model == "transformer":
        assert encoder.capacity == (cfg.window.length or cfg.task.max_steps + 1)  # a whole episode: its periods + 1 observations


@pytest.mark.parametrize("a_init", [p.stem for p in sorted((conf_dir() / "a_init").glob("*.yaml"))])
def test_every_a_init_builds_mamba(a_init):
    cfg = compose(["+model=mamba", f"a_init={a_init}"])
    encoder = hydra.utils.instantiate(cfg.model)
    a = encoder.blocks[0].A.detach()
    assert (a < 0).all()
    assert hasattr(encoder.blocks[0], "A_log") == cfg.a_init.learn
    if not cfg.a_init.learn:
        expected = cfg.a_init.value * cfg.a_init.ratio ** torch.arange(cfg.model.d_state)
        assert torch.allclose(a[0], expected.float())


@pytest.mark.parametrize("model", list(MODELS))
def test_app_prints_composed_config(model):
    out = subprocess.run([sys.executable, "-m", "ssm_imitation", f"+model={model}", "--cfg", "job"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert f"_target_: ssm_imitation.models.{MODELS[model].__name__}" in out.stdout


ROWS = [(d.name, p.stem) for d in sorted((conf_dir() / "experiment").glob("*_row")) for p in sorted(d.glob("*.yaml"))]


@pytest.mark.parametrize("group,row", ROWS, ids=[f"{g}={r}" for g, r in ROWS])
def test_every_experiment_row_builds_its_encoder(group, row):
    cfg = compose([f"+experiment/{group}={row}", "task=cup_placing"])
    OmegaConf.resolve(cfg)
    encoder = hydra.utils.instantiate(cfg.model)
    if row == "bi_act_selected":  # Bi-ACT's policy: the whole-episode Transformer over chunks
        assert isinstance(encoder, Transformer) and cfg.window.name == "full" and encoder.chunk > 1
        return
    assert type(encoder).__name__.lower() == row.split("_")[0]
    if isinstance(encoder, Replay):  # a calibration row: "replay_demo", "replay_mean"
        assert encoder.mode == row.split("_")[1]
    else:  # "<model>_<window>[_...]" or "<model>_selected" (w20)
        part = row.split("_")[1]
        assert cfg.window.name == ("w20" if part == "selected" else part)
