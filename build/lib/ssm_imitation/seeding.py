"""Seeds for every stage, derived from the one config `seed`.

Each consumer names itself by a path of strings and ints, e.g. ("collect", episode, attempt) or
("split",), and gets an independent, reproducible seed through numpy's `SeedSequence` (string
parts are hashed with SHA-256, so the result does not depend on Python's per-process `hash`).
"""

from __future__ import annotations

import hashlib

import numpy as np


def _word(part: str | int) -> int:
    if isinstance(part, bool) or not isinstance(part, (str, int)):
        raise TypeError(f"seed path parts must be str or int, got {part!r}")
    if isinstance(part, int):
        if part < 0:
            raise ValueError(f"seed path ints must be >= 0, got {part}")
        return part
    return int.from_bytes(hashlib.sha256(part.encode()).digest()[:8], "little")


def seed_sequence(seed: int, *path: str | int) -> np.random.SeedSequence:
    """The `SeedSequence` of `path` under the root `seed` (an int >= 0)."""
    return np.random.SeedSequence(entropy=int(seed), spawn_key=tuple(_word(p) for p in path))


def derive_seed(seed: int, *path: str | int) -> int:
    """An int seed in [0, 2**63) for `path` under `seed` (for torch.manual_seed, env.reset(seed=...))."""
    return int(seed_sequence(seed, *path).generate_state(1, np.uint64)[0] >> np.uint64(1))


def numpy_rng(seed: int, *path: str | int) -> np.random.Generator:
    """A numpy `Generator` for `path` under `seed`."""
    return np.random.default_rng(seed_sequence(seed, *path))
