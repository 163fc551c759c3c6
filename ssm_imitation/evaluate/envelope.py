"""The envelope of the training demonstrations, and when a closed-loop trial first leaves it.

What the policy sees (`observation` [T, 16]: follower angles rad, then torques N*m, one row per
control period) is compared, step by step, with the band the training demonstrations span around
the same time: at step t the band is the min / max over the demos of their values within
+- `tolerance_s` of t (the demos' timing varies), widened on each side by `margin` times the
channel's range over all demos plus three times its step-to-step noise (a channel that barely
moves in the demos, a wrist torque, is not left by sensor noise alone). A demo that has ended
holds its last value. A trial that leaves
the band meets states no demonstration showed; the first step it does, and the channel, say where
a closed-loop failure began.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

AXIS_NAMES = ("J1", "J2", "J3", "J4", "J5", "J6", "J7", "grip")
TOLERANCE_S = 1.0  # s, timing slack of the band
MARGIN = 0.1  # widening of the band on each side, as a share of the channel's range over the demos
NOISE_WIDTHS = 3.0  # and by this many times the channel's step-to-step noise (from second differences)


def channel_names(obs_signals: Sequence[str]) -> list[str]:
    """Readable name of each observation channel, e.g. "J2 torque"."""
    return [f"{a} {s}" for s in obs_signals for a in AXIS_NAMES]


@dataclass(frozen=True)
class Envelope:
    """Band `lo`, `hi` [T, C] per step of `dt` s (the last row holds after the demos end), channel names."""

    lo: np.ndarray
    hi: np.ndarray
    dt: float
    names: list[str]

    @classmethod
    def from_demos(cls, observations: Sequence[np.ndarray], dt: float, names: Sequence[str],
                   tolerance_s: float = TOLERANCE_S, margin: float = MARGIN) -> Envelope:
        """The band of demos `observations` ([T_i, C] each, sampled every `dt` s)."""
        if not observations:
            raise ValueError("Envelope.from_demos: no demonstrations")
        t_max = max(len(o) for o in observations)
        held = np.stack([np.concatenate([o, np.repeat(o[-1:], t_max - len(o), 0)]) for o in observations])
        span = 2 * int(round(tolerance_s / dt)) + 1
        lo = minimum_filter1d(held.min(0), span, axis=0, mode="nearest")
        hi = maximum_filter1d(held.max(0), span, axis=0, mode="nearest")
        # white noise of std s has second differences of std s * sqrt(6); smooth motion barely any
        noise = np.median([np.std(np.diff(o, 2, axis=0), axis=0) / np.sqrt(6.0) for o in observations if len(o) > 3],
                          axis=0)
        widen = margin * (held.max((0, 1)) - held.min((0, 1))) + NOISE_WIDTHS * noise
        if len(names) != lo.shape[1]:
            raise ValueError(f"{len(names)} channel names for {lo.shape[1]} channels")
        return cls(lo - widen, hi + widen, float(dt), list(names))

    def band(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) [n, C] for the first n steps (the last demo row held beyond their end)."""
        idx = np.minimum(np.arange(n), len(self.lo) - 1)
        return self.lo[idx], self.hi[idx]

    def first_exit(self, x: np.ndarray) -> tuple[float, str] | None:
        """(time s, channel name) of the first step of `x` [T, C] outside the band; None if it stays in."""
        lo, hi = self.band(len(x))
        out = (x < lo) | (x > hi)
        steps = np.flatnonzero(out.any(axis=1))
        if not len(steps):
            return None
        k = int(steps[0])
        excess = np.maximum(lo[k] - x[k], x[k] - hi[k]) / np.maximum(self.hi[0] - self.lo[0], 1e-9)
        return round(k * self.dt, 6), self.names[int(np.argmax(np.where(out[k], excess, -np.inf)))]
