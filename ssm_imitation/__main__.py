"""The app: `python -m ssm_imitation +model=mamba task=case_loading`."""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from ssm_imitation.config import conf_dir, register_resolvers

register_resolvers()


@hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> None:
    if "model" not in cfg:
        models = sorted(p.stem for p in (conf_dir() / "model").glob("*.yaml"))
        raise SystemExit(f"choose a model with +model=NAME; models: {', '.join(models)}")
    raise SystemExit("stages not built yet")


if __name__ == "__main__":
    main()
