"""The on-disk schema of a demonstration set and its checks.

One step holds (keys from `ssm_imitation.keys`, all float32 unless said):

| key | shape | meaning |
|---|---|---|
| EPISODE | [] int64 | episode index |
| TIME | [1] | s since episode start, k * task.control_period |
| (FOLLOWER/LEADER, POS/VEL/TORQUE) | [8] | rad, rad/s, N*m |
| OBSERVATION | [8 * len(obs_signals)] | follower signals `collect.obs_signals`, concatenated in order |
| ACTION | [16] | the training target: leader POS then TORQUE at this step (`action_from`) |
| SIM_STATE | [S] float64 | MuJoCo state of the scene (time, qpos, qvel); S the same in every episode |
| IS_INIT | [1] bool | True at the first step only |
| (NEXT, DONE), (NEXT, TRUNCATED) | [1] bool | done at the last step only; truncated implies done |
| (OBJECTS, name) | [7] | object pose: pos (m) + quaternion (w, x, y, z) |

Any other key is rejected: the schema is the contract, a new key is added here. Values must be
finite and physically possible (`check_values`, at write and at load): every angle within its
joint range widened by ANGLE_MARGIN_RAD, every torque within the servo's limit widened by
TORQUE_MARGIN, both from the robot model (`ssm_imitation.robot.limits`); OBSERVATION and ACTION
are checked channel by channel against the envelope of the signal each channel carries, and must
be the concatenations they are defined as (`check_derived`).

Versions: 2 added ACTION and SIM_STATE. A set of another version is refused on load (a clear
error); its folder name differs (`demo_folder` hashes the version), so the app collects anew.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase

from ssm_imitation.keys import (
    ACTION,
    ACTION_SIGNALS,
    DONE,
    EPISODE,
    FOLLOWER,
    IS_INIT,
    LEADER,
    N_AXES,
    NEXT,
    OBJECTS,
    OBSERVATION,
    POS,
    SIGNALS,
    SIM_STATE,
    TIME,
    TORQUE,
    TRUNCATED,
)

SCHEMA_VERSION = 2
POSE_DIM = 7  # pos (m) + quaternion (w, x, y, z)
TIME_TOL_S = 1e-4  # allowed |time - k * control_period| (s)
# How far a recorded signal may pass the robot's limits. MuJoCo's joint limits are soft (a joint
# pushed into its stop passes it a little) and the torques are reaction-force-observer estimates,
# which can pass the servo limit in an impact. Teleoperated demonstrations of all four tasks stay
# >= 0.19 rad inside every joint range and below 0.85 of every servo limit.
ANGLE_MARGIN_RAD = 0.1  # rad beyond either end of a joint's range
TORQUE_MARGIN = 0.5  # share of the servo limit beyond it: |torque| <= 1.5 x limit
OBJECT_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")  # an object's name, also its file's name in a set


class DatasetError(ValueError):
    """A demonstration set (or an episode written to one) does not match its schema or metadata."""


def key_name(key) -> str:
    """Readable name of a (nested) key, e.g. 'follower/pos'."""
    return "/".join(key) if isinstance(key, tuple) else str(key)


def step_schema(obs_signals: Sequence[str], object_names: Sequence[str], state_dim: int | None = None) -> dict:
    """{key: (feature shape, dtype)} of one step, for the given observation signals, objects and
    MuJoCo state width (None: SIM_STATE's shape is given as (None,), any width)."""
    obs_signals = list(obs_signals)
    unknown = [s for s in obs_signals if s not in SIGNALS]
    if not obs_signals or unknown:
        raise DatasetError(f"obs_signals {obs_signals} must be a non-empty list of {SIGNALS}")
    bad = [n for n in object_names if not (isinstance(n, str) and OBJECT_NAME.fullmatch(n))]
    if bad:  # a name is a file name in the set (objects/<name>.memmap): no path in it
        raise DatasetError(f"object names {bad} must be letters, digits, '_', '-' or '.' (not first)")
    schema = {
        EPISODE: ((), torch.int64),
        TIME: ((1,), torch.float32),
        OBSERVATION: ((N_AXES * len(obs_signals),), torch.float32),
        ACTION: ((N_AXES * len(ACTION_SIGNALS),), torch.float32),
        SIM_STATE: ((state_dim,), torch.float64),
        IS_INIT: ((1,), torch.bool),
        (NEXT, DONE): ((1,), torch.bool),
        (NEXT, TRUNCATED): ((1,), torch.bool),
    }
    for side in (FOLLOWER, LEADER):
        for sig in SIGNALS:
            schema[(side, sig)] = ((N_AXES,), torch.float32)
    for name in object_names:
        schema[(OBJECTS, name)] = ((POSE_DIM,), torch.float32)
    return schema


def object_names(td: TensorDictBase) -> list[str]:
    """Names of the objects whose poses `td` holds (sorted)."""
    if OBJECTS not in td.keys():
        return []
    objects = td.get(OBJECTS)
    if not isinstance(objects, TensorDictBase):
        raise DatasetError(f"{OBJECTS!r} must hold one [7] pose per object name, got a tensor {list(objects.shape)}")
    return sorted(objects.keys())


def state_dim(td: TensorDictBase) -> int | None:
    """Width of SIM_STATE in `td` (None if it has none or not as [N, S])."""
    state = td.get(SIM_STATE, None)
    return int(state.shape[-1]) if state is not None and state.ndim == 2 and state.shape[-1] > 0 else None


def check_layout(td: TensorDictBase, obs_signals: Sequence[str], objects: Sequence[str], where: str,
                 sim_state_dim: int | None = None) -> None:
    """Raise DatasetError unless `td` (batch [N]) has exactly the schema's keys, shapes and dtypes
    (SIM_STATE `sim_state_dim` wide; None: any width >= 1)."""
    if td.batch_dims != 1:
        raise DatasetError(f"{where}: batch size must be [T], got {list(td.batch_size)}")
    schema = step_schema(obs_signals, objects, sim_state_dim or state_dim(td) or 1)
    present = set(td.keys(include_nested=True, leaves_only=True))
    missing = [key_name(k) for k in schema if k not in present]
    extra = sorted(key_name(k) for k in present if k not in schema)
    if missing or extra:
        raise DatasetError(f"{where}: keys do not match the schema (missing {missing}, unexpected {extra})")
    n = td.batch_size[0]
    for key, (shape, dtype) in schema.items():
        t = td.get(key)
        if tuple(t.shape) != (n, *shape) or t.dtype != dtype:
            raise DatasetError(
                f"{where}: {key_name(key)} is {list(t.shape)} {t.dtype}, expected {[n, *shape]} {dtype}"
            )


def observation_from(td: TensorDictBase, obs_signals: Sequence[str]) -> torch.Tensor:
    """The model input: follower signals `obs_signals` concatenated on the last axis ([..., 8 * k])."""
    return torch.cat([td.get((FOLLOWER, s)) for s in obs_signals], dim=-1)


def action_from(td: TensorDictBase) -> torch.Tensor:
    """ACTION, the training target: the leader's angles (rad) then torques (N*m) ([..., 16]); the
    target `train.horizon` steps ahead of step t is ACTION at t + horizon."""
    return torch.cat([td.get((LEADER, s)) for s in ACTION_SIGNALS], dim=-1)


def check_episode(td: TensorDictBase, index: int, obs_signals: Sequence[str], control_period: float,
                  objects: Sequence[str] | None = None, sim_state_dim: int | None = None) -> None:
    """Raise DatasetError unless `td` is one valid episode (batch [T], T >= 1) with index `index`.

    Checks the layout, the episode index, the init/done/truncated flags, the time base
    (k * control_period s), the values (`check_values`) and that OBSERVATION is made of the
    follower signals and ACTION of the leader's (`check_derived`). `objects`, `sim_state_dim`: the object names and
    SIM_STATE width it must have (None: whatever it holds).
    """
    where = f"episode {index}"
    check_layout(td, obs_signals, object_names(td) if objects is None else objects, where, sim_state_dim)
    n = td.batch_size[0]
    if n < 1:
        raise DatasetError(f"{where}: has no steps")
    if not bool((td.get(EPISODE) == index).all()):
        raise DatasetError(f"{where}: key {EPISODE!r} holds {td.get(EPISODE).unique().tolist()}, expected {index}")
    first = torch.zeros(n, dtype=torch.bool)
    first[0] = True
    last = torch.zeros(n, dtype=torch.bool)
    last[-1] = True
    if not torch.equal(td.get(IS_INIT).squeeze(-1), first):
        raise DatasetError(f"{where}: {IS_INIT!r} must be True at the first step only")
    if not torch.equal(td.get((NEXT, DONE)).squeeze(-1), last):
        raise DatasetError(f"{where}: ('next', 'done') must be True at the last step only")
    if bool((td.get((NEXT, TRUNCATED)) & ~td.get((NEXT, DONE))).any()):
        raise DatasetError(f"{where}: ('next', 'truncated') is set where ('next', 'done') is not")
    expected_t = torch.arange(n, dtype=torch.float64) * float(control_period)
    err = (td.get(TIME).squeeze(-1).double() - expected_t).abs().max().item()
    if err > TIME_TOL_S:
        raise DatasetError(
            f"{where}: {TIME!r} is not k * control_period ({control_period} s); off by up to {err:.3g} s"
        )
    check_values(td, where, obs_signals)
    check_derived(td, obs_signals, where)


def check_derived(td: TensorDictBase, obs_signals: Sequence[str], where: str) -> None:
    """Raise DatasetError unless OBSERVATION is the follower signals `obs_signals` concatenated and
    ACTION the leader's ACTION_SIGNALS (what a model trains on is what the robot recorded)."""
    if not torch.equal(td.get(OBSERVATION), observation_from(td, obs_signals)):
        raise DatasetError(f"{where}: {OBSERVATION!r} is not the follower signals {list(obs_signals)} concatenated")
    if not torch.equal(td.get(ACTION), action_from(td)):
        raise DatasetError(f"{where}: {ACTION!r} is not the leader signals {list(ACTION_SIGNALS)} concatenated")


def signal_envelope(signal: str) -> tuple[torch.Tensor, torch.Tensor, str, str] | None:
    """(low, high [8] float32, unit, what) of a physically possible recorded `signal`: angles (rad)
    within each joint range widened by ANGLE_MARGIN_RAD, torques (N*m) within (1 + TORQUE_MARGIN) x
    each servo limit; None for velocities (finite is all that is checked)."""
    from ssm_imitation.robot.limits import axis_limits  # the robot model (robosuite): only when data is checked

    lim = axis_limits()
    if signal == POS:
        return (torch.as_tensor(lim.angle_low - ANGLE_MARGIN_RAD, dtype=torch.float32),
                torch.as_tensor(lim.angle_high + ANGLE_MARGIN_RAD, dtype=torch.float32), "rad",
                f"its joint range widened by {ANGLE_MARGIN_RAD} rad")
    if signal == TORQUE:
        tau = torch.as_tensor((1.0 + TORQUE_MARGIN) * lim.torque, dtype=torch.float32)
        return -tau, tau, "N*m", f"{1 + TORQUE_MARGIN:g} x its servo limit"
    return None


def check_values(td: TensorDictBase, where: str, obs_signals: Sequence[str]) -> None:
    """Raise DatasetError unless every float is finite and every stored angle and torque is within
    `signal_envelope`, naming the first value outside: both arms' signals, and OBSERVATION (the
    follower's `obs_signals`) and ACTION (the leader's ACTION_SIGNALS) channel by channel."""
    for key in td.keys(include_nested=True, leaves_only=True):
        t = td.get(key)
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise DatasetError(f"{where}: {key_name(key)} has non-finite values")
    for side in (FOLLOWER, LEADER):
        for sig in (POS, TORQUE):
            _within(td, td.get((side, sig)), key_name((side, sig)), signal_envelope(sig), where)
    for key, signals in ((OBSERVATION, obs_signals), (ACTION, ACTION_SIGNALS)):
        x = td.get(key)
        for i, sig in enumerate(signals):
            bounds = signal_envelope(sig)
            if bounds is not None:
                _within(td, x[:, N_AXES * i: N_AXES * (i + 1)], f"{key} ({sig} part)", bounds, where)


def _within(td: TensorDictBase, x: torch.Tensor, name: str, bounds, where: str) -> None:
    """Raise DatasetError naming the first value of `x` [N, 8] outside `bounds` (`signal_envelope`)."""
    low, high, unit, what = bounds
    bad = (x < low) | (x > high)
    if not bool(bad.any()):
        return
    row, axis = (int(i) for i in bad.nonzero()[0])
    episode = td.get(EPISODE)
    ep = int(episode[row])
    step = row - int((episode == ep).nonzero()[0, 0])
    raise DatasetError(f"{where}: {name} of axis {axis + 1} is {float(x[row, axis]):.6g} {unit} at step {step} "
                       f"of episode {ep}, outside [{float(low[axis]):.4g}, {float(high[axis]):.4g}] {unit} ({what})")


def check_expected(meta: Mapping, expect: Mapping, path: str = "") -> None:
    """Raise DatasetError unless every leaf of `expect` equals the same path in `meta` (floats to 1e-9)."""
    for k, want in expect.items():
        where = f"{path}.{k}" if path else str(k)
        if k not in meta:
            raise DatasetError(f"metadata has no {where!r} (expected {want!r})")
        have = meta[k]
        if isinstance(want, Mapping):
            if not isinstance(have, Mapping):
                raise DatasetError(f"metadata {where!r} is {have!r}, expected a mapping {dict(want)!r}")
            check_expected(have, want, where)
        elif not _same(have, want):
            raise DatasetError(f"metadata {where!r} is {have!r}, expected {want!r}")


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b or a == b and type(a) is type(b)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return abs(float(a) - float(b)) <= 1e-9 * max(1.0, abs(float(a)), abs(float(b)))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b
