"""Statistics of reports: means over seeds, success-rate intervals (one trial set, or several seeds).

Everything here is deterministic (bootstrap draws from a fixed seed), so a report rebuilt from
the same runs is byte-identical.
"""

from __future__ import annotations

from collections.abc import Sequence
from statistics import NormalDist

import numpy as np

BOOTSTRAP_DRAWS = 10_000
BOOTSTRAP_SEED = 0


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (lower, upper) of a success rate from `successes` out of `trials`."""
    if trials <= 0 or not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials and trials > 0, got {successes}/{trials}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = successes / trials
    denom = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (None for one value)."""
    a = np.asarray(values, dtype=float)
    return float(a.mean()), (float(a.std(ddof=1)) if a.size > 1 else None)


def seed_bootstrap_interval(successes: Sequence[int], trials: Sequence[int], confidence: float = 0.95,
                            draws: int = BOOTSTRAP_DRAWS) -> tuple[float, float]:
    """Interval of the pooled success rate over training seeds, from each seed's `successes` of
    `trials`: a two-level bootstrap (seeds drawn with replacement, then each drawn seed's trials
    drawn binomially at its rate (k + 0.5) / (n + 1), so that 0 or n successes still vary), so it
    holds both the spread between seeds and the trials' binomial noise; it is never narrower than
    the Wilson interval of the pooled counts."""
    k, n = np.asarray(successes, float), np.asarray(trials, float)
    if len(k) == 0 or len(k) != len(n) or (n <= 0).any() or (k < 0).any() or (k > n).any():
        raise ValueError(f"need per-seed 0 <= successes <= trials, got {list(k)} of {list(n)}")
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    pick = rng.integers(0, len(k), size=(draws, len(k)))
    wins = rng.binomial(n[pick].astype(int), ((k + 0.5) / (n + 1.0))[pick])
    rates = wins.sum(1) / n[pick].sum(1)
    lo, hi = np.quantile(rates, [(1 - confidence) / 2, (1 + confidence) / 2])
    w_lo, w_hi = wilson_interval(int(k.sum()), int(n.sum()), confidence)
    return float(min(lo, w_lo)), float(max(hi, w_hi))
