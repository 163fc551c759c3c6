"""The config layer: the Hydra config folder, its resolvers, and the rules every stage shares.

Nothing here imports a simulator or torch. Domain modules take their config subtree as an
argument; `default_config(group, option)` is the one place that reads a packaged default (for
constructors that robosuite calls without one, e.g. `robosuite.make("CupPlacing", ...)`).
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from ssm_imitation.errors import ConfigError  # noqa: F401  (the config layer's error, imported from here)

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
PACKAGE_CONF_DIR = Path(__file__).resolve().parent / "conf"  # installed copy, when packaged
SIM_DT_S = 0.002  # s, the MuJoCo step = the bilateral controller's period: no model period is shorter


def conf_dir() -> Path:
    """The Hydra config folder (the repo's `conf/`, or the copy installed with the package)."""
    for d in (CONF_DIR, PACKAGE_CONF_DIR):
        if (d / "config.yaml").is_file():
            return d
    raise FileNotFoundError(f"no Hydra config folder found at {CONF_DIR} or {PACKAGE_CONF_DIR}")


def episode_steps(duration_s, period_s) -> int:
    """Control periods of `period_s` seconds in an episode of `duration_s` seconds (rounded): the one
    rule for an episode's length (the task env's horizon, the collector's and evaluation's limit)."""
    duration_s, period_s = float(duration_s), float(period_s)
    if not period_s > 0:
        raise ConfigError(f"a control period must be > 0 s, got {period_s}")
    return int(round(duration_s / period_s))


def _study_jobs(blocks, only=None) -> int:
    from ssm_imitation.study import count_jobs  # the study module imports this one

    return count_jobs(blocks, only)


def register_resolvers() -> None:
    """Register the `ssm.*` OmegaConf resolvers (idempotent)."""
    if not OmegaConf.has_resolver("ssm.steps"):
        OmegaConf.register_new_resolver("ssm.steps", episode_steps)
    if not OmegaConf.has_resolver("ssm.study_jobs"):
        OmegaConf.register_new_resolver("ssm.study_jobs", _study_jobs)


def compose(overrides: list[str] | None = None, config_name: str = "config") -> DictConfig:
    """Compose the app's config with Hydra's compose API (tests, notebooks, tools; also inside a
    running Hydra app, e.g. `default_config` called from a stage: that app's Hydra state is kept)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.initialize import get_gh_backup, restore_gh_from_backup

    register_resolvers()
    outer = get_gh_backup()  # None outside a Hydra app
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            return hydra_compose(config_name=config_name, overrides=list(overrides or []), return_hydra_config=False)
    finally:
        restore_gh_from_backup(outer)


def hydra_argv(argv: list[str]) -> list[str]:
    """Command-line arguments with Hydra's flags first, then the overrides in their order, so that a
    flag may stand anywhere (Hydra's own parser takes the overrides as one run: `a=1 --cfg job b=2`
    would be refused). Which flags take a value is read from Hydra's parser."""
    from hydra._internal.utils import get_args_parser

    takes = {}  # option string -> (number of values: 1, or "?" for an optional one, and its choices)
    for action in get_args_parser()._actions:
        if action.option_strings and action.nargs != 0:
            for opt in action.option_strings:
                takes[opt] = (action.nargs, action.choices)
    flags, overrides, i = [], [], 0
    while i < len(argv):
        token = argv[i]
        if token.startswith("-"):
            flags.append(token)
            nargs, choices = takes.get(token, (0, None))
            if nargs is None and i + 1 < len(argv):  # one value
                flags.append(argv[i + 1])
                i += 1
            elif nargs == "?" and i + 1 < len(argv) and choices and argv[i + 1] in choices:
                flags.append(argv[i + 1])
                i += 1
        else:
            overrides.append(token)
        i += 1
    return flags + overrides


def default_config(group: str, option: str | None = None) -> dict:
    """The packaged default of one config group (`group`/`option`, e.g. "task", "cup_placing"),
    resolved, as a plain dict (a fresh copy; composed once per process)."""
    return copy.deepcopy(_default_config(group, option))


@functools.lru_cache(maxsize=None)
def _default_config(group: str, option: str | None) -> dict:
    overrides = [] if option is None else [f"{group}={option}"]
    return OmegaConf.to_container(compose(overrides)[group], resolve=True)


def resolved(cfg: DictConfig) -> dict:
    """The config as plain data, every interpolation resolved (no `hydra` node)."""
    return OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)


def evaluation_record(evaluate_cfg: DictConfig) -> dict:
    """`evaluate_cfg` as plain values for a cache key; `first_trial` 0 (the default) left out, so the
    keys of the runs recorded before the option stay valid."""
    record = OmegaConf.to_container(evaluate_cfg, resolve=True)
    if record.get("first_trial") == 0:
        del record["first_trial"]
    return record


register_resolvers()
