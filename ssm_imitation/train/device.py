"""Where training runs: `train.device` = cpu (default), cuda or auto (cuda when there is one)."""

from __future__ import annotations

import torch

from ssm_imitation.errors import ConfigError

DEVICES = ("cpu", "cuda", "auto")


def resolve_device(name: str | None) -> torch.device:
    """The torch device of a `train.device` value; ConfigError (one line) for cuda without a GPU."""
    name = "cpu" if name is None else str(name)
    if name not in DEVICES:
        raise ConfigError(f"train.device={name!r}: must be one of {', '.join(DEVICES)}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"train.device=cuda but torch {torch.__version__} sees no CUDA device "
                          "(torch.cuda.is_available() is False); use train.device=cpu or auto")
    return torch.device(name)
