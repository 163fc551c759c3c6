"""Checkpoints: safetensors weights (the normalisation buffers included) + the resolved config.

A run folder holds `model.safetensors`, the best-validation weights with the resolved config and
training info as safetensors metadata, so `load_policy(run_folder_or_file)` rebuilds the encoder
with `hydra.utils.instantiate` and needs nothing else. `train_state.pt` beside it is the
resumable state of an unfinished (or finished) training run; see `trainer.py`.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from ssm_imitation.data.atomic import atomic_path

FORMAT = "ssm_imitation.checkpoint/1"
MODEL_FILE = "model.safetensors"  # best-validation weights: the policy of the run
TRAIN_STATE_FILE = "train_state.pt"  # resumable training state


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable or not one of ours."""


def save_checkpoint(path: str | Path, state_dict: dict, config: dict, info: dict) -> Path:
    """Write weights + resolved `config` (a plain dict) + `info` (JSON-able) atomically."""
    tensors = {k: v.detach().contiguous().clone() for k, v in state_dict.items()}
    metadata = {"format": FORMAT, "config": json.dumps(config), "info": json.dumps(info)}
    with atomic_path(path) as tmp:
        save_file(tensors, str(tmp), metadata=metadata)
    return Path(path)


def checkpoint_file(path: str | Path) -> Path:
    """The checkpoint file of a run folder, or `path` itself when it is a file."""
    path = Path(path)
    file = path / MODEL_FILE if path.is_dir() else path
    if not file.is_file():
        where = f"run folder {path} has no {MODEL_FILE}" if path.is_dir() else f"no checkpoint file at {path}"
        raise CheckpointError(f"{where}; train first (stage `train`)")
    return file


def read_checkpoint(path: str | Path) -> tuple[dict, dict, dict]:
    """(state_dict, resolved config, info) of a run folder or checkpoint file."""
    file = checkpoint_file(path)
    try:
        with safe_open(str(file), framework="pt") as f:
            metadata = f.metadata() or {}
        state_dict = load_file(str(file))
    except (SafetensorError, OSError) as e:
        raise CheckpointError(f"{file} is not a readable safetensors checkpoint: {e}") from e
    if metadata.get("format") != FORMAT:
        raise CheckpointError(f"{file} is not an ssm_imitation checkpoint (format {metadata.get('format')!r}, want {FORMAT!r})")
    return state_dict, json.loads(metadata["config"]), json.loads(metadata["info"])


def build_model(config: dict):
    """Instantiate the encoder of a resolved config (`config["model"]` has a `_target_`)."""
    return instantiate(OmegaConf.create(config["model"]))


def load_policy(path: str | Path):
    """The trained encoder of a run folder or checkpoint file, in eval and step mode."""
    state_dict, config, _ = read_checkpoint(path)
    model = build_model(config)
    try:
        model.load_state_dict(state_dict)
    except RuntimeError as e:
        raise CheckpointError(f"{checkpoint_file(path)} does not fit {config['model']['_target_']}: {e}") from e
    return model.eval()


def save_train_state(path: str | Path, state: dict) -> Path:
    """Write the resumable training state (weights, optimiser, RNG, history) atomically."""
    with atomic_path(path) as tmp:
        torch.save(state, tmp)
    return Path(path)


def load_train_state(path: str | Path) -> dict | None:
    """The resumable training state at `path`, or None when there is none."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        return torch.load(path, weights_only=True)
    except Exception as e:  # torch raises several types for a damaged pickle/zip
        raise CheckpointError(f"{path} is damaged ({e}); delete it to train from scratch") from e
