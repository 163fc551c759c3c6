"""The Hydra configs of ssm_imitation, installed as the package `ssm_imitation.conf`:

    from hydra import compose, initialize_config_module
    with initialize_config_module("ssm_imitation.conf", version_base="1.3"):
        cfg = compose("config", overrides=["+model=mamba"])

Importing this package (Hydra does, to read it) registers the `ssm.*` OmegaConf resolvers that
the configs use, so `hydra.utils.instantiate(cfg.model)` needs no other import first.
"""

from ssm_imitation.config import register_resolvers

register_resolvers()
