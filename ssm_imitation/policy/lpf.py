"""First-order low-pass filter on the policy output (the paper smooths the Transformer, 0.3 s).

Continuous filter tau * dy/dt = u - y. With the command u_k held over each period h, the exact
discretisation is y_k = a * y_{k-1} + (1 - a) * u_k with a = exp(-h / tau): y_k is the
continuous filter's output at the end of the period over which u_k is applied, so sampled step
responses coincide for every period h (no Euler error, no dependence on the period).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Unbounded
from torchrl.envs.transforms import TensorDictPrimer

from ssm_imitation.keys import ACTION, IS_INIT, LPF_STATE, NEXT


class LowPassFilter(TensorDictModuleBase):
    """Filter `action` in place, per batch element; the filter starts at the first command.

    in_keys [ACTION, IS_INIT, LPF_STATE]; out_keys [ACTION, (NEXT, LPF_STATE)]. At a step with
    IS_INIT True (a new trial) the output equals the input, so no trial inherits another's state
    and a trial does not start with a jump from zero.
    """

    def __init__(self, tau_s: float, period_s: float, size: int = 16):
        super().__init__()
        if not tau_s > 0 or not period_s > 0:
            raise ValueError(f"LowPassFilter needs tau_s > 0 and period_s > 0 (s), got {tau_s}, {period_s}")
        self.tau_s, self.period_s, self.size = float(tau_s), float(period_s), int(size)
        self.alpha = math.exp(-self.period_s / self.tau_s)  # weight of the previous output
        self.in_keys = [ACTION, IS_INIT, LPF_STATE]
        self.out_keys = [ACTION, (NEXT, LPF_STATE)]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        u = td.get(ACTION)
        prev = td.get(LPF_STATE, None)
        if prev is None:
            y = u
        else:
            init = td.get(IS_INIT, None)
            if init is None:  # no InitTracker: every step starts afresh
                init = torch.ones(*u.shape[:-1], 1, dtype=torch.bool)
            y = torch.where(init.expand_as(u), u, self.alpha * prev + (1.0 - self.alpha) * u)
        td.set(ACTION, y)
        td.set((NEXT, LPF_STATE), y.clone())
        return td

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """Primer adding the filter state (zeros at reset; IS_INIT makes the first step exact)."""
        return TensorDictPrimer({LPF_STATE: Unbounded(shape=(self.size,))}, expand_specs=True)
