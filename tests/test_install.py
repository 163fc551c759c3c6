"""From a clean install (the built wheel in a fresh venv, run from an empty folder): the configs as
the package `ssm_imitation.conf`, plain Hydra composition and instantiation with nothing imported
first, console scripts, Hydra's flags anywhere on the line, the app help, robosuite finding
BILATERAL by name."""

from __future__ import annotations

import json

import pytest

GROUPS = ("a_init", "logger", "model", "scale", "task", "window")


def test_package_and_configs_come_from_the_wheel(installed, tmp_path):
    out = installed.run(["-", "-c", "import ssm_imitation, ssm_imitation.conf, json; print(json.dumps("
                         "[ssm_imitation.__file__, list(ssm_imitation.conf.__path__)]))"], cwd=tmp_path).stdout
    package, conf = json.loads(out)
    assert str(installed.python.parent.parent) in package and str(installed.python.parent.parent) in conf[0]


def test_plain_compose_and_instantiate_without_importing_the_project(installed, tmp_path):
    code = """
import sys
from hydra import compose, initialize_config_module
from hydra.utils import instantiate
assert not any(m.startswith("ssm_imitation") for m in sys.modules)
with initialize_config_module("ssm_imitation.conf", version_base="1.3"):
    cfg = compose("config", overrides=["+model=transformer", "window=full", "task=cup_placing", "logger=tensorboard"])
enc = instantiate(cfg.model)
print(type(enc).__name__, enc.capacity, round(cfg.task.max_duration / cfg.task.control_period), cfg.logger._target_)
"""
    name, capacity, steps, logger = installed.run(["-", "-c", code], cwd=tmp_path).stdout.split()
    assert (name, logger) == ("Transformer", "torchrl.record.loggers.TensorboardLogger")
    assert int(capacity) == int(steps) + 1 > 100  # the whole episode (its periods + 1 observations), from `ssm.steps`


@pytest.mark.parametrize("script", ["ssm-imitation", "ssm-imitation-collect"])
def test_help_lists_the_groups_and_main_options(installed, tmp_path, script):
    text = installed.run([script, "--help"], cwd=tmp_path).stdout
    for group in GROUPS:
        assert f"\n{group}: " in text, group
    assert "task: case_loading, cup_placing, up_down_repetitive, up_down_twice" in text
    assert "collect.n_demos=24" in text and "data.root=PATH" in text and "== Main options ==" in text
    if script == "ssm-imitation":
        assert "logger=csv" in text and "train.epochs=200" in text and "evaluate.trials=20" in text


@pytest.mark.parametrize("args", [["task=cup_placing", "--cfg", "job"], ["--cfg", "job", "task=cup_placing"],
                                  ["task=cup_placing", "--cfg", "job", "seed=3"]])
def test_collect_takes_hydra_flags_anywhere(installed, tmp_path, args):
    out = installed.run(["ssm-imitation-collect", *args], cwd=tmp_path).stdout
    assert "name: cup_placing" in out and "n_demos: 24" in out
    overrides = [a for a in args if "=" in a]
    hydra = installed.run(["-", "-m", "ssm_imitation.collect", "--cfg", "hydra", *overrides], cwd=tmp_path).stdout
    assert "dir: outputs/collect/${task.name}/" in hydra


def test_app_takes_hydra_flags_anywhere(installed, tmp_path):
    for args in (["+model=lstm", "--cfg", "job", "train.epochs=3"], ["--cfg", "job", "+model=lstm", "train.epochs=3"]):
        out = installed.run(["ssm-imitation", *args], cwd=tmp_path).stdout
        assert "_target_: ssm_imitation.models.LSTM" in out and "epochs: 3" in out
    missing = installed.run(["ssm-imitation"], cwd=tmp_path, check=False)
    assert missing.returncode == 2 and "choose a model with +model=NAME (lstm, mamba," in missing.stderr


def test_collect_runs_and_serve_exports(installed, tmp_path):
    out = installed.run(["ssm-imitation-collect", "task=up_down_twice", "task.max_duration=2.0", "collect.n_demos=3",
                         "collect.n_train=2", "collect.pictures=false", f"data.root={tmp_path / 'demos'}"],
                        cwd=tmp_path).stdout
    folder = out.strip().splitlines()[-1]
    assert folder.startswith(str(tmp_path / "demos" / "up_down_twice-"))
    assert list((tmp_path / "outputs" / "collect" / "up_down_twice").iterdir())  # the collect app's run folder
    help_text = installed.run(["ssm-imitation-serve", "--help"], cwd=tmp_path).stdout
    assert "--export OUT.pt2" in help_text


def test_robosuite_finds_bilateral_by_name(installed, tmp_path):
    code = """
import ssm_imitation.envs
from robosuite.controllers import load_composite_controller_config
from ssm_imitation.config import default_config
cfg = load_composite_controller_config(controller="BILATERAL")
print(cfg["type"], cfg["composite_controller_specific_configs"] == default_config("bilateral"))
"""
    assert installed.run(["-", "-c", code], cwd=tmp_path).stdout.split()[-2:] == ["BILATERAL", "True"]


def test_hydra_argv_puts_flags_first_and_keeps_the_overrides_in_order():
    from ssm_imitation.config import hydra_argv

    argv = ["a=1", "--cfg", "job", "b=2", "-m", "--info", "c=3", "--info", "plugins", "+x=y", "~z", "-cn", "bar"]
    assert hydra_argv(argv) == ["--cfg", "job", "-m", "--info", "--info", "plugins", "-cn", "bar",
                                "a=1", "b=2", "c=3", "+x=y", "~z"]
