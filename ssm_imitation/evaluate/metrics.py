"""Closed-loop metrics: success interval, failure tallies, smoothness, tracking, up-down checks.

Trajectories are numpy arrays [T, D] sampled at the execution period `dt` (s); angles in rad.
Smoothness is measured on the arm joints (axes 1-7): the gripper opens and closes in steps by
design, which is not vibration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ssm_imitation.keys import FAILURE_KINDS
from ssm_imitation.report.stats import wilson_interval  # noqa: F401  (the closed-loop stage's interval)

ARM = slice(0, 7)  # arm joints 1-7 of the 8 axes


def failure_tally(kinds: list[str | None]) -> dict[str, int]:
    """Count trials per failure kind (None = success); every known kind is present, 0 if unseen."""
    tally = dict.fromkeys(FAILURE_KINDS, 0)
    for kind in kinds:
        if kind is None:
            continue
        if kind not in tally:
            raise ValueError(f"unknown failure kind {kind!r}; known: {FAILURE_KINDS}")
        tally[kind] += 1
    return tally


def _check_traj(x: np.ndarray, min_len: int, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < min_len:
        raise ValueError(f"{name}: need a trajectory [T >= {min_len}, D], got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name}: trajectory has non-finite values")
    return x


def mean_squared_jerk(x: np.ndarray, dt: float) -> float:
    """Mean over time and axes of the squared third derivative (rad^2/s^6), finite differences."""
    x = _check_traj(x, 4, "mean_squared_jerk")
    jerk = np.diff(x, n=3, axis=0) / dt**3
    return float(np.mean(jerk**2))


def high_pass(x: np.ndarray, dt: float, cutoff_hz: float) -> np.ndarray:
    """The part [T, D] of x above `cutoff_hz` (ideal FFT high-pass).

    The chord between the end points is taken out first and the rest extended oddly (y, then -y
    reversed), which makes it periodic with a continuous value and slope: a slow motion that ends
    elsewhere than it starts leaks nothing measurable into the high band.
    """
    x = _check_traj(x, 8, "high_pass")
    nyquist = 0.5 / dt
    if not 0.0 < cutoff_hz < nyquist:
        raise ValueError(f"cutoff {cutoff_hz} Hz must lie in (0, Nyquist = {nyquist} Hz) for dt = {dt} s")
    n = len(x)
    y = x - (x[0] + (x[-1] - x[0]) * (np.arange(n) / (n - 1))[:, None])  # y[0] = y[-1] = 0
    ext = np.concatenate([y, -y[-2:0:-1]])  # period 2n - 2, the end zeros not repeated
    spec = np.fft.rfft(ext, axis=0)
    spec[np.fft.rfftfreq(len(ext), dt) <= cutoff_hz] = 0.0
    return np.fft.irfft(spec, n=len(ext), axis=0)[:n]


def high_frequency_rms(x: np.ndarray, dt: float, cutoff_hz: float) -> float:
    """RMS over time and axes of x above `cutoff_hz` (x's unit, rad for angles): the vibration
    amplitude, which the share alone hides for a nearly still arm."""
    return float(np.sqrt(np.mean(high_pass(x, dt, cutoff_hz) ** 2)))


def high_frequency_share(x: np.ndarray, dt: float, cutoff_hz: float) -> float:
    """Share (0..1) of x's variance (summed over axes) above `cutoff_hz`; a still arm gives 0."""
    x = _check_traj(x, 8, "high_frequency_share")
    total = float(np.var(x, axis=0).sum())
    if total < 1e-18:  # still (below 1 nrad RMS)
        return 0.0
    return min(1.0, float(np.mean(high_pass(x, dt, cutoff_hz) ** 2, axis=0).sum()) / total)


def tracking_error(reference: np.ndarray, follower_next: np.ndarray) -> float:
    """RMS (rad) of commanded leader angle minus the follower angle one period later, arm joints."""
    ref = _check_traj(reference, 1, "tracking_error reference")
    fol = _check_traj(follower_next, 1, "tracking_error follower")
    if ref.shape != fol.shape:
        raise ValueError(f"tracking_error: reference {ref.shape} and follower {fol.shape} differ")
    return float(np.sqrt(np.mean((ref[:, ARM] - fol[:, ARM]) ** 2)))


def trajectory_error(traj: np.ndarray, demos: list[np.ndarray]) -> float:
    """RMS (rad) to the nearest demonstration, step by step over the common length, arm joints.

    Steps, not seconds: at a faster execution period the model advances one demonstration step
    per control step, so step k of the trial is compared with step k of a demonstration.
    """
    traj = _check_traj(traj, 1, "trajectory_error")
    if not demos:
        raise ValueError("trajectory_error: no demonstrations to compare with")
    errs = []
    for demo in demos:
        demo = _check_traj(demo, 1, "trajectory_error demo")
        n = min(len(demo), len(traj))
        errs.append(np.sqrt(np.mean((traj[:n, ARM] - demo[:n, ARM]) ** 2)))
    return float(min(errs))


@dataclass(frozen=True)
class UpDownAxis:
    """The up-down motion's main direction in joint space, learned from demonstrations.

    `direction` [7] unit vector (principal component of the demonstrated arm angles), `mean` [7]
    rad; `rest` and `far` are the projections (rad) of the start pose and of the turning point.
    """

    direction: np.ndarray
    mean: np.ndarray
    rest: float
    far: float

    @classmethod
    def from_demos(cls, demos: list[np.ndarray]) -> UpDownAxis:
        """Fit from follower angle trajectories [T_i, 8] (rad) of up-down demonstrations."""
        if not demos:
            raise ValueError("UpDownAxis.from_demos: no demonstrations")
        arms = [_check_traj(d, 4, "UpDownAxis demo")[:, ARM] for d in demos]
        allq = np.concatenate(arms)
        mean = allq.mean(axis=0)
        _, _, vt = np.linalg.svd(allq - mean, full_matrices=False)
        direction = vt[0]
        proj = [(a - mean) @ direction for a in arms]
        rest = float(np.median([p[0] for p in proj]))
        far = float(np.median([p[np.argmax(np.abs(p - p[0]))] for p in proj]))
        if abs(far - rest) < 1e-3:
            raise ValueError("UpDownAxis.from_demos: the demonstrations do not move (amplitude < 1 mrad)")
        return cls(direction=direction, mean=mean, rest=rest, far=far)

    def progress(self, q: np.ndarray) -> np.ndarray:
        """Position along the motion [T]: 0 at the rest pose, 1 at the turning point."""
        q = _check_traj(q, 1, "UpDownAxis.progress")
        return ((q[:, ARM] - self.mean) @ self.direction - self.rest) / (self.far - self.rest)

    def cycles(self, q: np.ndarray, high: float = 0.75, low: float = 0.25) -> int:
        """Completed up-down cycles: out beyond `high` of the amplitude, then back below `low`."""
        count, out = 0, False
        for p in self.progress(q):
            if not out and p > high:
                out = True
            elif out and p < low:
                out, count = False, count + 1
        return count

    def stops_after(self, q: np.ndarray, dt: float, n_cycles: int = 2, still_s: float = 1.0, tol: float = 0.1) -> bool:
        """True if exactly `n_cycles` complete and the last `still_s` s stay near rest and still.

        Over the final `still_s` seconds the progress varies by less than `tol` (fraction of the
        amplitude) and stays within the rest band (|progress| < 0.25).
        """
        p = self.progress(q)
        n_still = max(2, int(round(still_s / dt)))
        if len(p) < n_still:
            raise ValueError(f"stops_after: trajectory of {len(p)} steps is shorter than {still_s} s")
        tail = p[-n_still:]
        return self.cycles(q) == n_cycles and float(np.ptp(tail)) < tol and float(np.max(np.abs(tail))) < 0.25
