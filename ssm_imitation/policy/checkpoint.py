"""Checkpoints: safetensors weights (the normalisation buffers included) + the resolved config.

A run folder holds `model.safetensors`, the best-validation weights with the resolved config and
training info as safetensors metadata, so `load_policy(run_folder_or_file)` rebuilds the encoder
and needs nothing else: what the closed loop, the stability analysis and the server read, below
the trainer that writes it (`ssm_imitation.train.checkpoint` holds the resumable training state).

A checkpoint cannot run foreign code: the loader builds only the project's own encoders, the
classes named in `ssm_imitation.config_schema.ENCODERS` (`_target_` -> argument schema), with
arguments checked against that schema first, and it never calls `hydra.utils.instantiate` or
imports a module the checkpoint names. Anything else is refused (CheckpointError) before any
code of it runs. The metadata also holds `sha256`, a SHA-256 of the tensors (names, dtypes,
shapes, bytes) and of the other metadata fields, checked on every read: a flipped byte is an
error, never silently different weights. Checkpoints of format 1 (written before the checksum)
are refused with a message; retrain them (stage `train` in a new run folder).
"""

from __future__ import annotations

import hashlib
import importlib
import json
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from ssm_imitation.config_schema import ENCODERS, InvalidConfig, check_encoder
from ssm_imitation.config_schema.groups import MAX_MEMBERS
from ssm_imitation.files import atomic_path

FORMAT = "ssm_imitation.checkpoint/2"
UNCHECKED_FORMATS = ("ssm_imitation.checkpoint/1",)  # ours, but without a checksum: refused
CHECKSUM = "sha256"  # metadata field of the checksum
MODEL_FILE = "model.safetensors"  # best-validation weights: the policy of the run


def snapshot_epochs(every: int | None, epochs: int) -> list[int]:
    """The epochs at whose end a trained encoder keeps its weights for `train.pick` (every
    `train.pick_every` epochs: every, 2 every, ... up to `epochs`; None: none)."""
    return [] if every is None else list(range(int(every), int(epochs) + 1, int(every)))


def snapshot_dir(run_dir: str | Path, epoch: int) -> Path:
    """The folder of an encoder's weights at the end of `epoch` (its own `MODEL_FILE`) in `run_dir`."""
    return Path(run_dir) / f"epoch{int(epoch)}"


class CheckpointError(ValueError):
    """A checkpoint that is missing, unreadable or not one of ours."""


def checksum(tensors: dict[str, torch.Tensor], metadata: dict[str, str]) -> str:
    """SHA-256 (hex) of `tensors` (names, dtypes, shapes, bytes) and of `metadata` but its checksum field."""
    h = hashlib.sha256()
    for k in sorted(metadata):
        if k != CHECKSUM:
            h.update(json.dumps([k, metadata[k]]).encode())
    for name in sorted(tensors):
        t = tensors[name].detach().cpu().contiguous()
        h.update(json.dumps([name, str(t.dtype), list(t.shape)]).encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


def save_checkpoint(path: str | Path, state_dict: dict, config: dict, info: dict) -> Path:
    """Write weights + resolved `config` (a plain dict) + `info` (JSON-able) + their checksum atomically."""
    tensors = {k: v.detach().contiguous().clone() for k, v in state_dict.items()}
    metadata = {"format": FORMAT, "config": json.dumps(config), "info": json.dumps(info)}
    metadata[CHECKSUM] = checksum(tensors, metadata)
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
    """(state_dict, resolved config, info) of a run folder or checkpoint file, its checksum verified."""
    file = checkpoint_file(path)
    try:
        with safe_open(str(file), framework="pt") as f:
            metadata = f.metadata() or {}
        fmt = metadata.get("format")
        if fmt in UNCHECKED_FORMATS:
            raise CheckpointError(f"{file} is a checkpoint of format {fmt!r}, written before weights were checksummed; "
                                  "it is not loaded: retrain it (stage `train` in a new run folder)")
        if fmt != FORMAT:
            raise CheckpointError(f"{file} is not an ssm_imitation checkpoint (format {fmt!r}, want {FORMAT!r})")
        state_dict = load_file(str(file))
    except (SafetensorError, OSError) as e:
        raise CheckpointError(f"{file} is not a readable safetensors checkpoint: {e}") from e
    if metadata.get(CHECKSUM) != checksum(state_dict, metadata):
        raise CheckpointError(f"{file} is damaged: its weights or metadata do not match the {CHECKSUM} stored with "
                              "them; retrain, or restore the file from a copy")
    try:
        return state_dict, json.loads(metadata["config"]), json.loads(metadata["info"])
    except (KeyError, ValueError) as e:
        raise CheckpointError(f"{file} has no readable config and info metadata: {e}") from e


def build_model(model_cfg):
    """The encoder of a `model` config section (plain data or DictConfig, resolved): one of
    `ENCODERS`, its arguments checked.

    Raises InvalidConfig (naming the key, the value and what is allowed) for any other
    `model._target_` or for arguments outside the encoder's schema; nothing else is imported or run.
    """
    from ssm_imitation.models import Encoder

    if isinstance(model_cfg, DictConfig):
        model_cfg = OmegaConf.to_container(model_cfg, resolve=True)
    if not isinstance(model_cfg, dict):
        raise InvalidConfig([f"model: must be a mapping with a _target_ (one of {', '.join(ENCODERS)})"])
    target, args = check_encoder(model_cfg)
    module, name = target.rsplit(".", 1)  # one of ENCODERS: the project's own module and class
    cls = getattr(importlib.import_module(module), name)
    if not (isinstance(cls, type) and issubclass(cls, Encoder)):
        raise InvalidConfig([f"model._target_={target!r}: not an encoder class (ssm_imitation.models.Encoder)"])
    return cls(**args)


def load_policy(path: str | Path):
    """The trained encoder of a run folder or checkpoint file (`load_checkpoint` without its info)."""
    return load_checkpoint(path)[0]


def load_checkpoint(path: str | Path) -> tuple:
    """(the trained encoder, the training info) of a run folder or checkpoint file, read once: the
    encoder in eval and step mode (a
    `SeedEnsemble` of `train.members` encoders where the run trained several; the one encoder its
    info names, `picked_member`, where `train.pick` chose one of them).

    Builds only the project's own encoders (see the module docstring): a checkpoint naming any other
    class or function, or arguments outside its schema, is refused before anything of it runs.
    """
    from ssm_imitation.models import SeedEnsemble

    state_dict, config, info = read_checkpoint(path)
    file = checkpoint_file(path)
    members = (config.get("train") or {}).get("members", 1) if isinstance(config, dict) else 1
    if isinstance(info, dict) and info.get("picked_member") is not None:  # train.pick: one member's weights
        members = 1
    if type(members) is not int or not 1 <= members <= MAX_MEMBERS:
        raise CheckpointError(f"{file} is refused: train.members={members!r} is not an integer in 1..{MAX_MEMBERS}")
    try:
        models = [build_model(config.get("model") if isinstance(config, dict) else None) for _ in range(members)]
    except InvalidConfig as e:
        raise CheckpointError(f"{file} is refused, its model is not one the project builds: {'; '.join(e.problems)}") from None
    model = models[0] if members == 1 else SeedEnsemble(models)
    try:
        model.load_state_dict(state_dict)
    except RuntimeError as e:
        raise CheckpointError(f"{file} does not fit {config['model']['_target_']}"
                              f"{f' x {members}' if members > 1 else ''}: {e}") from e
    return model.eval(), info
