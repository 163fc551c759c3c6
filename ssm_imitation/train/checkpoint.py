"""Checkpoints: safetensors weights (the normalisation buffers included) + the resolved config.

A run folder holds `model.safetensors`, the best-validation weights with the resolved config and
training info as safetensors metadata, so `load_policy(run_folder_or_file)` rebuilds the encoder
and needs nothing else. `train_state.pt` beside it is the resumable state of an unfinished (or
finished) training run (`torch.load(weights_only=True)`: tensors and plain data only); see
`trainer.py`. It carries a SHA-256 of its serialised state, checked before anything of it is
unpickled or used (`load_train_state`), and its best weights must be those of `model.safetensors`
where both exist (`check_train_state`): a flipped byte, or best weights edited and re-saved, is a
CheckpointError, and nothing is resumed or rewritten from it. Train states written before the
digest are refused the same way (evaluate such a run without the train stage, or retrain it).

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
import io
import json
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from safetensors import SafetensorError
from safetensors.torch import load_file, safe_open, save_file

from ssm_imitation.config_schema import ENCODERS, InvalidConfig, check_encoder
from ssm_imitation.data.atomic import atomic_path

FORMAT = "ssm_imitation.checkpoint/2"
UNCHECKED_FORMATS = ("ssm_imitation.checkpoint/1",)  # ours, but without a checksum: refused
CHECKSUM = "sha256"  # metadata field of the checksum
MODEL_FILE = "model.safetensors"  # best-validation weights: the policy of the run
TRAIN_STATE_FILE = "train_state.pt"  # resumable training state
TRAIN_STATE_FORMAT = "ssm_imitation.train_state/2"  # {"format", "sha256", "state": the serialised state, uint8}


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
    """The trained encoder of a run folder or checkpoint file, in eval and step mode.

    Builds only the project's own encoders (see the module docstring): a checkpoint naming any other
    class or function, or arguments outside its schema, is refused before anything of it runs.
    """
    state_dict, config, _ = read_checkpoint(path)
    file = checkpoint_file(path)
    try:
        model = build_model(config.get("model") if isinstance(config, dict) else None)
    except InvalidConfig as e:
        raise CheckpointError(f"{file} is refused, its model is not one the project builds: {'; '.join(e.problems)}") from None
    try:
        model.load_state_dict(state_dict)
    except RuntimeError as e:
        raise CheckpointError(f"{file} does not fit {config['model']['_target_']}: {e}") from e
    return model.eval()


def recorded_train_key(run_dir: str | Path) -> str | None:
    """The train key of the training a run folder holds (its checkpoint's, else its train state's), or None."""
    run_dir = Path(run_dir)
    if (run_dir / MODEL_FILE).is_file():
        return read_checkpoint(run_dir)[2].get("train_key")
    state = load_train_state(run_dir / TRAIN_STATE_FILE)
    return None if state is None else state.get("key")


def borrow_training(run_dir: str | Path, key: str, root: str | Path) -> str | None:
    """Copy into `run_dir` the training state of a finished training of train key `key` from another
    run folder under `root` (a study's sweep folder: its runs that differ only in evaluation, an LPF
    or a speed-up, train the same weights), so that `train` resumes it instead of training again.
    Returns the lending folder's name, or None (`run_dir` has a training of its own, or none matches).
    A lender's checkpoint metadata says its training of `key` is complete, and its train state
    passes `load_train_state` and `check_train_state`."""
    import shutil

    run_dir, root = Path(run_dir), Path(root)
    if (run_dir / TRAIN_STATE_FILE).exists() or (run_dir / MODEL_FILE).exists() or not root.is_dir():
        return None
    for other in sorted(p for p in root.iterdir() if p.is_dir() and p.resolve() != run_dir.resolve()):
        if not (other / MODEL_FILE).is_file() or not (other / TRAIN_STATE_FILE).is_file():
            continue
        try:
            info = read_checkpoint(other)[2]
            if info.get("train_key") != key or not info.get("complete"):
                continue
            check_train_state(other, load_train_state(other / TRAIN_STATE_FILE))  # lend only a sound state
        except CheckpointError:
            continue  # not a lender; its own run reports what is wrong with it
        with atomic_path(run_dir / TRAIN_STATE_FILE) as tmp:  # `train` checks the key it holds
            shutil.copyfile(other / TRAIN_STATE_FILE, tmp)
        return other.name
    return None


def save_train_state(path: str | Path, state: dict) -> Path:
    """Write the resumable training state (weights, optimiser, RNG, history) atomically, as
    `TRAIN_STATE_FORMAT`: the state serialised by `torch.save` and the SHA-256 of those bytes."""
    buf = io.BytesIO()
    torch.save(state, buf)
    payload = buf.getvalue()
    record = {"format": TRAIN_STATE_FORMAT, CHECKSUM: hashlib.sha256(payload).hexdigest(),
              "state": torch.frombuffer(bytearray(payload), dtype=torch.uint8)}  # a tensor: its bytes stored as they are
    with atomic_path(path) as tmp:
        torch.save(record, tmp)
    return Path(path)


def load_train_state(path: str | Path) -> dict | None:
    """The resumable training state at `path`, or None when there is none; its digest verified
    before the state itself is unpickled (CheckpointError: damaged, or not a train state of ours)."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        outer = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as e:  # torch raises several types for a damaged pickle/zip
        raise CheckpointError(f"{path} is damaged ({e}); delete it to train from scratch") from e
    if not (isinstance(outer, dict) and outer.get("format") == TRAIN_STATE_FORMAT):
        raise CheckpointError(f"{path} is not a training state of format {TRAIN_STATE_FORMAT!r} (written before train "
                              "states carried a digest?); it is not used: evaluate the run without the train stage, "
                              "or train in a new run folder")
    state = outer.get("state")
    payload = state.numpy().tobytes() if isinstance(state, torch.Tensor) and state.dtype == torch.uint8 else b""
    if hashlib.sha256(payload).hexdigest() != outer.get(CHECKSUM):
        raise CheckpointError(f"{path} is damaged: its state does not match the {CHECKSUM} stored with it; nothing "
                              "was resumed or rewritten from it (delete it to train from scratch)")
    try:
        return torch.load(io.BytesIO(payload), weights_only=True, map_location="cpu")
    except Exception as e:
        raise CheckpointError(f"{path} is damaged ({e}); delete it to train from scratch") from e


def check_train_state(run_dir: str | Path, state: dict) -> None:
    """Raise CheckpointError unless the best weights of `state` (from `load_train_state`) are those
    of the run's `model.safetensors`, where that exists and its best epoch is one the state has
    trained (a checkpoint ahead of the state, from a kill between the two writes, is rewritten
    by the resumed training)."""
    run_dir = Path(run_dir)
    if not (run_dir / MODEL_FILE).is_file():
        return
    weights, _, info = read_checkpoint(run_dir)
    best, epoch = state.get("best") or {}, info.get("best_epoch")
    if isinstance(epoch, int) and epoch > len(state.get("history") or []):
        return
    theirs = best.get("weights") or {}
    if best.get("epoch") != epoch or theirs.keys() != weights.keys() or \
            not all(torch.equal(theirs[k], weights[k]) for k in weights):
        raise CheckpointError(f"{run_dir / TRAIN_STATE_FILE}: its best weights (epoch {best.get('epoch')}) are not "
                              f"those of {MODEL_FILE} (epoch {epoch}); nothing was resumed or rewritten: keep "
                              f"{MODEL_FILE} and delete {TRAIN_STATE_FILE}, or train in a new run folder")
