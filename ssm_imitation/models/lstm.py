"""LSTM baseline: TorchRL's `LSTMModule` (num_layers, dropout between layers) + a linear head.

State: `recurrent_state_h`, `recurrent_state_c` [num_layers, hidden]. Step mode runs the module's
`torch.nn.LSTM` directly, as LSTMModule's own step mode does. In sequence mode TorchRL's
`LSTMModule` writes the true ("next", state) at the last step of each row only (zeros before,
its documented convention), which is what truncated BPTT carries to the next chunk.
"""

from __future__ import annotations

from tensordict import TensorDict
from torch import nn
from torchrl.modules import LSTMModule, set_recurrent_mode

from ssm_imitation.keys import FEATURES, IS_INIT, LSTM_C, LSTM_H, NEXT
from ssm_imitation.models.base import Encoder


class LSTM(Encoder):
    """LSTM encoder; kwargs are conf/model/lstm.yaml (`hidden` units, `num_layers`, `dropout`; `chunk` and
    `ensemble_decay`: `Encoder`)."""

    carries_state = True

    def __init__(self, obs_dim: int = 16, act_dim: int = 16, hidden: int = 50, num_layers: int = 2,
                 dropout: float = 0.25, chunk: int = 1, ensemble_decay: float = 0.0):
        self.hidden, self.num_layers = int(hidden), int(num_layers)
        super().__init__(obs_dim, act_dim, chunk, ensemble_decay)
        self.lstm = LSTMModule(input_size=self.obs_dim, hidden_size=self.hidden, num_layers=self.num_layers,
                               dropout=dropout if self.num_layers > 1 else 0.0,
                               in_keys=[FEATURES, LSTM_H, LSTM_C], out_keys=[FEATURES, (NEXT, LSTM_H), (NEXT, LSTM_C)])
        self.head = nn.Linear(self.hidden, self.out_dim)

    def state_spec(self):
        shape = (self.num_layers, self.hidden)
        return {LSTM_H: (shape, None), LSTM_C: (shape, None)}

    def _sequence(self, x, reset, state):
        nb, nt = reset.shape
        keep = (~reset[:, 0]).to(x.dtype)[:, None, None]
        # LSTMModule reads each trajectory's state at its first step: the carried state at t = 0
        # (zeroed where is_init), zeros where is_init starts a new episode inside the row.
        hc = {}
        for k in (LSTM_H, LSTM_C):
            s = x.new_zeros(nb, nt, self.num_layers, self.hidden)
            s[:, 0] = state[k] * keep
            hc[k] = s
        td = TensorDict({FEATURES: x, IS_INIT: reset[..., None], **hc}, [nb, nt])
        with set_recurrent_mode(True):
            td = self.lstm(td)
        return self.head(td.get(FEATURES)), {k: td.get((NEXT, k)) for k in (LSTM_H, LSTM_C)}

    def _step(self, x, reset, state):
        # What LSTMModule's step mode does (the state zeroed where is_init, one step of its
        # torch.nn.LSTM), without its TensorDict round trip: that costs twice the LSTM at batch 1.
        keep = (~reset).to(x.dtype)[:, None, None]
        h, c = ((state[k] * keep).transpose(0, 1).contiguous() for k in (LSTM_H, LSTM_C))
        y, (h, c) = self.lstm.lstm(x[:, None], (h, c))
        return self.head(y[:, 0]), {LSTM_H: h.transpose(0, 1), LSTM_C: c.transpose(0, 1)}
