"""The config schema: every shipped config passes, every bad value is one line naming key, value and
what is allowed, and the apps stop on it (exit code 2) before any stage, writing nothing."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ssm_imitation.config import compose, conf_dir
from ssm_imitation.config_schema import ENCODERS, GROUPS, InvalidConfig, config_problems, describe, validate_config
from ssm_imitation.config_schema.groups import Train

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("bad_configs", ROOT / "tools" / "bad_configs.py")
bad_configs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bad_configs)
BAD = bad_configs.BAD_PAIRS


def choices_of(overrides: list[str]) -> dict:
    """Hydra's runtime choices as the app sees them (the ones the rules read)."""
    picked = {o.split("=", 1)[0].lstrip("+"): o.split("=", 1)[1] for o in overrides if "=" in o}
    return {"model": picked.get("model"), "a_init": picked.get("a_init", "learned")}


GROUP_OPTIONS = [(d.name, p.stem) for d in sorted(conf_dir().iterdir())
                 if d.is_dir() and d.name not in ("hydra", "model", "experiment") for p in sorted(d.glob("*.yaml"))]
MODELS = sorted(p.stem for p in (conf_dir() / "model").glob("*.yaml"))
EXPERIMENTS = sorted(str(p.relative_to(conf_dir() / "experiment").with_suffix("")) for p in
                     (conf_dir() / "experiment").rglob("*.yaml"))


# Every option with every model in the groups whose rules read the model, with Mamba in the others.
# a_init options other than the default are Mamba's (the others: test_app, test_a_init_on_a_model_without_one);
# a learned objective is an encoder's (a blind replay's refusal: test_objective)
WITH_THE_MODEL = ("a_init", "objective", "robust", "window")
SHIPPED = [(g, o, m) for g, o in GROUP_OPTIONS for m in MODELS if (g != "a_init" or m == "mamba" or o == "learned")
           and (g != "objective" or not m.startswith("replay") or o == "absolute")
           and (g in WITH_THE_MODEL or m == "mamba")]


@pytest.mark.parametrize("group,option,model", SHIPPED, ids=[f"{m}-{g}={o}" for g, o, m in SHIPPED])
def test_every_shipped_option_passes(group, option, model):
    cfg = compose([f"+model={model}", f"{group}={option}"])
    assert config_problems(cfg, {"model": model, "a_init": option if group == "a_init" else "learned"}) == []


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_passes(experiment):
    sub, _, name = experiment.rpartition("/")
    cfg = compose([f"+experiment/{sub}={name}" if sub else f"+experiment={name}"])
    # table1/table2 name their model per job (sweeping the rows, checked here on their own)
    assert config_problems(cfg, {}, require=("model",) if "model" in cfg else ()) == []


def test_every_group_and_encoder_has_a_schema():
    cfg = compose(["+model=mamba"])
    assert set(GROUPS) >= {k for k in cfg if k not in ("seed", "stages", "figures")}  # Run's keys
    assert set(ENCODERS) == {compose([f"+model={m.stem}"]).model._target_ for m in (conf_dir() / "model").glob("*.yaml")}


@pytest.mark.parametrize("pair,key", BAD, ids=[" ".join(p) for p, _ in BAD])
def test_each_bad_value_is_one_line_naming_key_value_and_what_is_allowed(pair, key):
    overrides = bad_configs.overrides(pair)
    problems = config_problems(compose(overrides), choices_of(overrides))
    assert len(problems) == 1, problems
    assert problems[0].startswith(f"{key}=") or problems[0].startswith(f"{key}:"), problems
    value = pair[-1].split("=", 1)[1]
    assert value.strip("[]").split(",")[0] in problems[0], problems  # the value as given
    assert "must" in problems[0] or "unknown key" in problems[0] or "sets Mamba" in problems[0]


def test_the_messages_say_what_is_allowed():
    one = lambda *o: config_problems(compose(["+model=mamba", *o]), {"model": "mamba"})  # noqa: E731
    assert one("window.length=0") == ["window.length=0: must be null or an integer >= 1 and <= 300000"]
    assert one("train.lr=abc") == ["train.lr='abc': must be a number > 0"]
    assert one("model.dropout=1.5") == ["model.dropout=1.5: must be a number >= 0 and < 1"]
    assert one("collect.n_train=30") == ["collect.n_train=30: must be at most collect.n_demos (24)"]
    assert one("+train.epoch=5") == [
        "train.epoch=5: unknown key; train has epochs, batch_size, lr, weight_decay, grad_clip, horizon, "
        "val_fraction, checkpoint_every, num_threads, seed, members, pick, pick_trials, pick_every, pick_target, device, robust"]
    assert describe(Train.model_fields["grad_clip"]) == "null or a number > 0"


TOO_LARGE = [
    ("+model=lstm model.hidden=1000000", "model.hidden=1000000: must be an integer >= 1 and <= 4096"),
    ("collect.n_demos=1000000000", "collect.n_demos=1000000000: must be an integer >= 1 and <= 10000"),
    ("model.d_state=100000", "model.d_state=100000: must be an integer >= 1 and <= 1024"),
    ("+model=transformer model.n_layers=1000", "model.n_layers=1000: must be an integer >= 1 and <= 64"),
    ("train.batch_size=100000", "train.batch_size=100000: must be an integer >= 1 and <= 10000"),
    ("task.max_duration=100000", "task.max_duration=100000: must be a number > 0 and <= 600"),
    ("collect.settle_s=1e9", "collect.settle_s=1000000000.0: must be a number >= 0 and <= 60"),
    ("evaluate.trials=1000000", "evaluate.trials=1000000: must be an integer >= 1 and <= 10000"),
    ("train.members=1000", "train.members=1000: must be an integer >= 1 and <= 64"),
]


@pytest.mark.parametrize("override,line", TOO_LARGE, ids=[o for o, _ in TOO_LARGE])
def test_every_size_has_an_upper_bound(override, line):
    overrides = override.split()
    assert config_problems(compose(bad_configs.overrides(tuple(overrides))), choices_of(overrides)) == [line]


def _int_bounds(annotation, meta=()):
    """The metadata of every integer an annotation allows (through Annotated and unions)."""
    from typing import Annotated, Union, get_args, get_origin
    import types

    if annotation is int:
        yield meta
    elif get_origin(annotation) is Annotated:
        base, *extra = get_args(annotation)
        yield from _int_bounds(base, (*meta, *extra))
    elif get_origin(annotation) in (Union, types.UnionType):
        for a in get_args(annotation):
            yield from _int_bounds(a)


def test_every_integer_size_in_the_schema_has_an_upper_bound():
    """No integer field of a group or an encoder is left without an upper bound, but seeds and
    indexes (no sizes: they allocate nothing)."""
    from ssm_imitation.config_schema.check import _limits

    not_sizes = {"seed", "job", "encoder_counts"}
    schemas = [s for spec in [*GROUPS.values(), *ENCODERS.values()]
               for s in (spec.options.values() if hasattr(spec, "options") else [spec])]
    seen, open_ended = set(), []
    while schemas:
        schema = schemas.pop()
        if schema in seen:
            continue
        seen.add(schema)
        for name, field in schema.model_fields.items():
            schemas += [a for a in getattr(field.annotation, "__args__", (field.annotation,))
                        if isinstance(a, type) and hasattr(a, "model_fields")]
            for meta in _int_bounds(field.annotation, tuple(field.metadata)):
                if name not in not_sizes and "le" not in _limits(meta):
                    open_ended.append(f"{schema.__name__}.{name}")
    assert len(seen) > 20 and not open_ended, open_ended


def test_several_problems_are_one_line_each_and_derived_keys_are_not_repeated():
    cfg = compose(["+model=transformer", "task.control_period=0", "train.lr=-1", "evaluate.trials=0"])
    # task.max_steps and model.max_len are interpolated from task.control_period: not reported again
    assert config_problems(cfg, {"model": "transformer"}) == [
        "task.control_period=0: must be a number >= 0.002", "train.lr=-1: must be a number > 0",
        "evaluate.trials=0: must be an integer >= 1 and <= 10000"]
    # a_init is interpolated into model.a_init: one line for both
    assert config_problems(compose(["+model=mamba", "a_init.init=exp"]), {"model": "mamba"}) == [
        "a_init.init='exp': must be one of 'constant', 's4d_real', 'geometric'"]


def test_missing_values_and_unresolvable_interpolations_are_named():
    cfg = compose(["+model=mamba", "train.lr=???", "data.root=${oc.env:SSM_NO_SUCH_VARIABLE}"])
    problems = config_problems(cfg, {"model": "mamba"})
    assert problems[0] == "train.lr: has no value (???); set it"
    assert problems[1].startswith("data.root: cannot be resolved:") and "SSM_NO_SUCH_VARIABLE" in problems[1]
    assert len(problems) == 2
    models = ", ".join(MODELS)
    assert config_problems(compose([]), {}) == [f"model: missing; choose a model with +model=NAME ({models})"]
    assert config_problems(compose([]), {}, require=()) == []  # collection needs no model


def test_validate_config_returns_plain_resolved_data_or_raises():
    cfg = compose(["+model=mamba"])
    data = validate_config(cfg, {"model": "mamba"})
    assert data["task"]["max_steps"] == round(cfg.task.max_duration / cfg.task.control_period)
    assert data["model"]["a_init"] == data["a_init"] and isinstance(data["model"]["a_init"], dict)
    with pytest.raises(InvalidConfig) as e:
        validate_config(compose(["+model=mamba", "seed=-1", "train.epochs=0"]), {"model": "mamba"})
    assert e.value.problems == ["train.epochs=0: must be an integer >= 1 and <= 1000000", "seed=-1: must be an integer >= 0"]


def _app(module: str, *args, tmp_path: Path, timeout: float = 120):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", module, *args, f"data.root={tmp_path / 'demos'}",
                           f"hydra.run.dir={tmp_path / 'run'}"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=timeout, env=env)


@pytest.mark.parametrize("pair", [("window.length=0",), ("train.lr=abc",), ("task.control_period=0",),
                                  ("model._target_=shutil.copyfile",)], ids=" ".join)
def test_the_app_stops_with_one_line_and_exit_code_2_before_any_stage(pair, tmp_path):
    out = _app("ssm_imitation", *bad_configs.overrides(pair), tmp_path=tmp_path)
    lines = out.stderr.splitlines()
    assert out.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    assert out.stdout == ""
    assert list(tmp_path.iterdir()) == []  # no demo cache, no run folder: no stage ran


def test_collection_checks_the_config_first(tmp_path):
    out = _app("ssm_imitation.collect", "collect.n_demos=0", tmp_path=tmp_path)
    assert out.returncode == 2 and out.stderr.splitlines() == ["error: collect.n_demos=0: must be an integer >= 1 and <= 10000"]
    assert not (tmp_path / "demos").exists()


@pytest.mark.slow
def test_every_bad_pair_through_the_app():
    rows = [bad_configs.run_app(pair) for pair, _ in BAD]
    bad = [r for r in rows if not (r["rc"] == 2 and len(r["lines"]) == 1 and not r["wrote"])]
    assert not bad, bad
