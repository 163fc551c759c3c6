"""The pieces of the config schema: the base class of a group's schema, value types with their
ranges, `Problem` (one line of a report) and the registry of rules between groups."""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Annotated, Any, NamedTuple

from omegaconf import DictConfig, OmegaConf
from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from ssm_imitation.config import SIM_DT_S, ConfigError, conf_dir
from ssm_imitation.keys import N_AXES


class InvalidConfig(ConfigError):
    """A config that fails the schema; `problems` holds one line per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class _Absent:
    def __repr__(self) -> str:
        return "<absent>"


ABSENT = _Absent()  # the value of a key that is not there


def show(value: Any, limit: int = 80) -> str:
    """A value as a command line would write it: null, true, 1.5, 'abc', [pos, torque]."""
    if value is None:
        text = "null"
    elif isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = repr(value)
    elif isinstance(value, Mapping):
        text = "{" + ", ".join(f"{k}: {show(v)}" for k, v in value.items()) + "}"
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v) for v in value) + "]"
    else:
        text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class Problem(NamedTuple):
    """One problem: the key (dotted), its value (ABSENT if missing) and what is wrong or allowed."""

    key: str
    value: Any
    reason: str

    def __str__(self) -> str:
        return f"{self.key}: {self.reason}" if self.value is ABSENT else f"{self.key}={show(self.value)}: {self.reason}"


class RuleError(ValueError):
    """Raised by a schema's own rule, naming the key (relative to the group) it is about."""

    def __init__(self, key: str, value: Any, reason: str):
        self.key, self.value, self.reason = key, value, reason
        super().__init__(f"{key}={show(value)}: {reason}")


# ---------------------------------------------------------------- value types


class Group(BaseModel):
    """A config group's schema: strict types, finite numbers, no unknown keys."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


def ordered(v: list) -> list:
    if v[0] > v[1]:
        raise ValueError("must be [low, high] with low <= high")
    return v


def unique(v: list) -> list:
    if len(set(v)) != len(v):
        raise ValueError("must not name an entry twice")
    return v


def Size(most: int):  # noqa: N802 (a type)
    """An integer in [1, `most`]: a count, width, length or number of steps. Every size has a
    generous but finite upper bound, so an absurd one is a config error, never a MemoryError."""
    return Annotated[int, Field(ge=1, le=most)]


def UpTo(most: int):  # noqa: N802 (a type)
    """An integer in [0, `most`] (a count that may be zero)."""
    return Annotated[int, Field(ge=0, le=most)]


def Seconds(most: float, *, zero: bool = False):  # noqa: N802 (a type)
    """A duration (s) > 0 (>= 0 with `zero`) and at most `most`."""
    return Annotated[float, Field(ge=0, le=most) if zero else Field(gt=0, le=most)]


def interval(item):
    """The type of [low, high] with low <= high, each of type `item`."""
    return Annotated[list[item], Field(min_length=2, max_length=2), AfterValidator(ordered)]


Index = Annotated[int, Field(ge=0)]  # an integer >= 0 (a seed, an index)
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, lt=1)]  # dropout, timing variation (share)
OpenUnit = Annotated[float, Field(gt=0, lt=1)]
Period = Annotated[float, Field(ge=SIM_DT_S)]  # s, at least one simulation step
XY = Annotated[list[float], Field(min_length=2, max_length=2)]  # m, on the table top, robot base frame
Axes = Annotated[list[NonNegative], Field(min_length=N_AXES, max_length=N_AXES)]  # one per axis 1-7 + gripper
Interval = interval(NonNegative)  # [lo, hi]
PositiveInterval = interval(Positive)
HalfRange = Annotated[list[NonNegative], Field(min_length=2, max_length=2)]  # [x, y] half-widths
Name = Annotated[str, Field(min_length=1)]


@dataclass(frozen=True)
class Dispatch:
    """A group whose schema depends on one of its keys; `consumed`: that key is no argument (`_target_`)."""

    key: str
    options: Mapping[str, type[Group]]
    consumed: bool = False


# ---------------------------------------------------------------- rules between groups

RULES: list[tuple[tuple[str, ...], Callable[[dict, dict], Iterator[Problem]]]] = []


def rule(*groups: str):
    """Register a check over `groups` ("run" = the top-level keys); it runs when they all passed."""
    def register(fn):
        RULES.append((groups, fn))
        return fn
    return register


@functools.cache
def default_choice(group: str) -> str | None:
    """The option of `group` in the primary config's defaults list."""
    for entry in OmegaConf.load(conf_dir() / "config.yaml").defaults:
        if isinstance(entry, DictConfig) and group in entry:
            return entry[group]
    return None
