"""The resumable training state beside a run's checkpoint (`ssm_imitation.policy.checkpoint`).

`train_state.pt` is the resumable state of an unfinished (or finished) training run
(`torch.load(weights_only=True)`: tensors and plain data only); see `trainer.py`. It carries a
SHA-256 of its serialised state, checked before anything of it is unpickled or used
(`load_train_state`), and its best weights must be those of `model.safetensors` where both exist
(`check_train_state`): a flipped byte, or best weights edited and re-saved, is a CheckpointError,
and nothing is resumed or rewritten from it. Train states written before the digest are refused
the same way (evaluate such a run without the train stage, or retrain it).
"""

from __future__ import annotations

import hashlib
import io
from collections.abc import Sequence
from pathlib import Path

import torch

from ssm_imitation.files import atomic_path
from ssm_imitation.models.ensemble import member_key
from ssm_imitation.policy.checkpoint import CHECKSUM, MODEL_FILE, CheckpointError, read_checkpoint

TRAIN_STATE_FILE = "train_state.pt"  # resumable training state
TRAIN_STATE_FORMAT = "ssm_imitation.train_state/2"  # {"format", "sha256", "state": the serialised state, uint8}


def recorded_train_key(run_dir: str | Path) -> str | None:
    """The train key of the training a run folder holds (its checkpoint's, else its train state's), or None."""
    run_dir = Path(run_dir)
    if (run_dir / MODEL_FILE).is_file():
        return read_checkpoint(run_dir)[2].get("train_key")
    state = load_train_state(run_dir / TRAIN_STATE_FILE)
    return None if state is None else state.get("key")


def borrow_training(run_dir: str | Path, key: str, root: str | Path, also: Sequence[str] = ()) -> str | None:
    """Copy into `run_dir` the training state of a finished training of train key `key` from another
    run folder under `root` (a study's sweep folder: its runs that differ only in evaluation, an LPF
    or a speed-up, train the same weights), so that `train` resumes it instead of training again.
    A seed ensemble's (`train.members`, a pick's too) is its members' states (`member<i>/`): the
    lender's complete members are lent in order, and `train` trains any member beyond them. The
    files named in `also` (records keyed by the train key, a pick's counts) are lent from the lent
    folders and the folders below them.
    Returns the lending folder's name, or None (`run_dir` has a training of its own, or none matches).
    A lent state's checkpoint metadata says its training is complete, and the state passes
    `load_train_state` and `check_train_state`."""
    import shutil

    run_dir, root = Path(run_dir), Path(root)
    own = (run_dir / TRAIN_STATE_FILE, run_dir / MODEL_FILE, run_dir / member_key(0) / TRAIN_STATE_FILE)
    if any(p.exists() for p in own) or not root.is_dir():
        return None
    for other in sorted(p for p in root.iterdir() if p.is_dir() and p.resolve() != run_dir.resolve()):
        lent = _lendable(other, key)
        lent += [str(f.relative_to(other)) for folder in {Path(r).parent for r in lent} for name in also
                 for f in sorted((other / folder).rglob(name))]
        for rel in lent:
            (run_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(run_dir / rel) as tmp:  # `train` checks the key each holds
                shutil.copyfile(other / rel, tmp)
        if lent:
            return other.name
    return None


def _lendable(run_dir: Path, key: str) -> list[str]:
    """The train states (paths in `run_dir`) of its finished training of `key`: its own, or its
    members' while they are complete (member0, member1, ...); [] if none."""
    if _complete(run_dir, key):
        return [TRAIN_STATE_FILE]
    lent: list[str] = []
    while _complete(run_dir / member_key(len(lent)), f"{key}/{member_key(len(lent))}"):
        lent.append(f"{member_key(len(lent))}/{TRAIN_STATE_FILE}")
    return lent


def _complete(folder: Path, key: str) -> bool:
    """Whether `folder` holds a complete, sound training of train key `key` (checkpoint and state)."""
    if not (folder / MODEL_FILE).is_file() or not (folder / TRAIN_STATE_FILE).is_file():
        return False
    try:
        info = read_checkpoint(folder)[2]
        if info.get("train_key") != key or not info.get("complete"):
            return False
        check_train_state(folder, load_train_state(folder / TRAIN_STATE_FILE))  # lend only a sound state
    except CheckpointError:
        return False  # not a lender; its own run reports what is wrong with it
    return True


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
