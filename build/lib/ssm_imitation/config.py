"""Hydra config: resolvers, the config folder, and `compose` for scripts and tests."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
PACKAGE_CONF_DIR = Path(__file__).resolve().parent / "conf"  # installed copy, when packaged


def conf_dir() -> Path:
    """The Hydra config folder (the repo's `conf/`, or the copy installed with the package)."""
    for d in (CONF_DIR, PACKAGE_CONF_DIR):
        if (d / "config.yaml").is_file():
            return d
    raise FileNotFoundError(f"no Hydra config folder found at {CONF_DIR} or {PACKAGE_CONF_DIR}")


def _steps(duration_s, period_s) -> int:
    """Number of model steps of `period_s` seconds in `duration_s` seconds (rounded)."""
    return int(round(float(duration_s) / float(period_s)))


def register_resolvers() -> None:
    """Register the `ssm.*` OmegaConf resolvers (idempotent)."""
    if not OmegaConf.has_resolver("ssm.steps"):
        OmegaConf.register_new_resolver("ssm.steps", _steps)


def compose(overrides: list[str] | None = None, config_name: str = "config") -> DictConfig:
    """Compose the app's config outside a Hydra app (tests, notebooks, tools)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    register_resolvers()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=list(overrides or []), return_hydra_config=False)


register_resolvers()
