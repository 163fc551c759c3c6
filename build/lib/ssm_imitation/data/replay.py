"""A TorchRL replay buffer of fixed-length slices of demonstration episodes."""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.data import LazyMemmapStorage, SliceSampler, TensorDictReplayBuffer

from ssm_imitation.keys import EPISODE


def make_replay_buffer(td: TensorDictBase, slice_len: int, batch_size: int, *,
                       scratch_dir=None) -> TensorDictReplayBuffer:
    """A buffer holding the flat demonstrations `td` ([N]); `sample()` draws `batch_size` slices.

    Each slice is `slice_len` consecutive steps of one episode (`SliceSampler(traj_key=EPISODE)`,
    strict length: episodes shorter than `slice_len` are never drawn). A sample is flat
    [batch_size * slice_len]; `sample().reshape(batch_size, slice_len)` gives [B, T]. As TorchRL
    does, each slice is marked as a trajectory of its own: IS_INIT True at its first step,
    (NEXT, DONE/TRUNCATED/TERMINATED) set at its last; EPISODE and TIME say where it lies.
    Sampling uses torch's global generator (seed it with `torch.manual_seed`).
    `scratch_dir`: where `LazyMemmapStorage` puts its memmap (None: a temporary folder).
    """
    if slice_len < 1 or batch_size < 1:
        raise ValueError(f"slice_len={slice_len} and batch_size={batch_size} must be >= 1")
    if td.batch_dims != 1 or td.numel() == 0:
        raise ValueError(f"make_replay_buffer needs a flat, non-empty TensorDict [N], got {list(td.batch_size)}")
    rb = TensorDictReplayBuffer(
        storage=LazyMemmapStorage(td.numel(), scratch_dir=scratch_dir),
        sampler=SliceSampler(slice_len=slice_len, traj_key=EPISODE, strict_length=True),
        batch_size=batch_size * slice_len,
    )
    rb.extend(td)
    return rb
