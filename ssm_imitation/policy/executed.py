"""The executed policy: `TensorDictSequential(encoder[, TemporalEnsemble][, LowPassFilter])` that
counts its calls and time.

It follows TorchRL's recurrent-module conventions (`torchrl.modules.LSTMModule`): the encoder reads
`observation`, `is_init` and its state keys and writes `action` and ("next", state); an encoder
with chunked prediction (`chunk` > 1) is followed by its temporal ensembling; the ensemble's and
the filter's states are more keys. `policy_primers(policy)` is TorchRL's `get_primers_from_module`, the
`TensorDictPrimer`s an env needs so that a rollout carries every state key.
"""

from __future__ import annotations

import time

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.modules.utils import get_primers_from_module

from ssm_imitation.policy.ensemble import TemporalEnsemble
from ssm_imitation.policy.lpf import LowPassFilter


def execution_period(task_period_s: float, override_s: float | None = None) -> float:
    """Model period at execution (s): `override_s` (evaluate.control_period) or the task's period."""
    period = float(task_period_s if override_s is None else override_s)
    if not period > 0:
        raise ValueError(f"the execution period must be > 0 s, got {period}")
    return period


class ExecutedPolicy(TensorDictSequential):
    """The encoder, then its temporal ensemble and the low-pass filter when there are; `calls` and
    `seconds` (wall time of all calls, s) say what the policy cost a control loop."""

    def __init__(self, encoder: TensorDictModuleBase, lpf: LowPassFilter | None = None,
                 ensemble: TemporalEnsemble | None = None):
        super().__init__(encoder, *[m for m in (ensemble, lpf) if m is not None])
        self.calls, self.seconds = 0, 0.0

    @property
    def encoder(self) -> TensorDictModuleBase:
        return self.module[0]

    def forward(self, tensordict: TensorDictBase, *args, **kwargs) -> TensorDictBase:
        t0 = time.perf_counter()
        if args or kwargs or self._select_before_return or self.inplace is not None:
            out = super().forward(tensordict, *args, **kwargs)
        else:  # what TensorDictSequential does here (each module in place), without its per-call overhead
            out = tensordict
            for module in self.module:
                out = module(out)
        stats = self.__dict__  # plain attributes: skips nn.Module.__setattr__ (microseconds per call)
        stats["seconds"] += time.perf_counter() - t0
        stats["calls"] += 1
        return out


def make_policy(encoder: TensorDictModuleBase, lpf_tau_s: float | None = None,
                period_s: float | None = None) -> ExecutedPolicy:
    """The executed policy of `encoder` (put in eval mode): its chunks temporally ensembled when it
    predicts several periods (`encoder.chunk`, `encoder.ensemble_decay`), low-pass filtered with time
    constant `lpf_tau_s` (s, None = off) at the execution period `period_s` (s)."""
    lpf = None
    if lpf_tau_s is not None:
        if period_s is None:
            raise ValueError("a low-pass filter needs the execution period (s)")
        lpf = LowPassFilter(lpf_tau_s, period_s, size=encoder.act_dim)
    chunk = int(getattr(encoder, "chunk", 1))
    ensemble = TemporalEnsemble(chunk, encoder.ensemble_decay, size=encoder.act_dim) if chunk > 1 else None
    return ExecutedPolicy(encoder.eval(), lpf, ensemble)


def policy_primers(policy: TensorDictModuleBase) -> list:
    """The `TensorDictPrimer`s of every state key of `policy` (TorchRL's `get_primers_from_module`),
    as a list for `Compose(InitTracker(), *policy_primers(policy))`; empty for a stateless policy."""
    primers = get_primers_from_module(policy, warn=False)
    return [] if primers is None else [primers]
