"""Causal Transformer baseline with a bounded context.

    observation -> Linear(16, d_model) + sinusoidal position -> n_layers pre-LN encoder layers
    (causal) -> LayerNorm -> Linear(d_model, 16) -> action

Each output at step t is the last output of the Transformer run on the window of inputs
[max(episode start, t - capacity + 1), t], positions counted 0, 1, ... from the window's oldest
row. capacity = `context` (e.g. 20) or, with `context=None`, `max_len` + 1 (`max_len` is the
episode limit in control periods; an episode of that many periods records one observation more,
the initial one, so the whole episode fits and no window is cut). Step mode keeps that window
as state (`recurrent_state_context` [capacity, obs], normalised inputs, newest last, and
`recurrent_state_fill` [1], how many of its rows are valid) and reruns the Transformer on it:
O(capacity) per step. Sequence mode computes the same
numbers: one causal pass when no window is cut by the capacity, otherwise one pass per window.
The last encoder layer, the final LayerNorm and the head run only for the rows whose output is
used (a window's last row; a step's one row), with keys and values from every row.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from ssm_imitation.keys import TRANSFORMER_CONTEXT, TRANSFORMER_FILL
from ssm_imitation.models.base import Encoder


def sinusoidal_positions(n: int, d: int) -> torch.Tensor:
    """[n, d] sine/cosine position table (Vaswani et al.)."""
    pos = torch.arange(n, dtype=torch.float64)[:, None]
    freq = torch.exp(torch.arange(0, d, 2, dtype=torch.float64) * (-math.log(10000.0) / d))
    table = torch.zeros(n, d, dtype=torch.float64)
    table[:, 0::2] = torch.sin(pos * freq)
    table[:, 1::2] = torch.cos(pos * freq)[:, : d // 2]
    return table.float()


def _last_rows(layer: nn.TransformerEncoderLayer, h: torch.Tensor, mask: torch.Tensor | None, n_out: int,
               causal: bool = False) -> torch.Tensor:
    """What the pre-LN `layer` outputs for the last `n_out` rows of h [N, L, d]: keys and values are
    all L rows, `mask` (additive, [N * heads, n_out, L]) or, with `causal`, the causal mask (n_out = L)
    or none (n_out = 1: the last row sees every row). The same weights, dropouts and activation as
    `layer(h, src_mask=full mask)[:, -n_out:]`."""
    kv = layer.norm1(h)
    attn = layer.self_attn(kv[:, -n_out:], kv, kv, attn_mask=mask, need_weights=False,
                           is_causal=causal and n_out > 1)[0]
    x = h[:, -n_out:] + layer.dropout1(attn)
    return x + layer.dropout2(layer.linear2(layer.dropout(layer.activation(layer.linear1(layer.norm2(x))))))


class Transformer(Encoder):
    """Transformer encoder; kwargs are conf/model/transformer.yaml (`context` steps or None, `max_len`
    control periods: the whole-episode capacity is max_len + 1 observations)."""

    carries_state = False

    def __init__(self, obs_dim: int = 16, act_dim: int = 16, d_model: int = 32, n_heads: int = 4, n_layers: int = 2,
                 d_ff: int = 128, dropout: float = 0.25, context: int | None = 20, max_len: int | None = None,
                 chunk: int = 1, ensemble_decay: float = 0.0):
        capacity = context if context is not None else (None if max_len is None else int(max_len) + 1)
        if capacity is None or int(capacity) < 1:
            raise ValueError(f"Transformer needs context >= 1 or, for the whole episode, max_len >= 1; got "
                             f"context={context}, max_len={max_len}")
        self.capacity, self.n_heads = int(capacity), int(n_heads)
        super().__init__(obs_dim, act_dim, chunk, ensemble_decay)
        self.inp = nn.Linear(self.obs_dim, d_model)
        self.register_buffer("positions", sinusoidal_positions(self.capacity, d_model), persistent=False)
        layer = nn.TransformerEncoderLayer(d_model, n_heads, d_ff, dropout, batch_first=True, norm_first=True)
        self.layers = nn.TransformerEncoder(layer, n_layers, norm=nn.LayerNorm(d_model), enable_nested_tensor=False)
        self.head = nn.Linear(d_model, self.out_dim)

    def state_spec(self):
        return {TRANSFORMER_CONTEXT: ((self.capacity, self.obs_dim), None), TRANSFORMER_FILL: ((1,), torch.int64)}

    def _attend(self, rows: torch.Tensor, row_start: torch.Tensor, n_out: int) -> torch.Tensor:
        """rows [N, L, obs], row_start [N, L] (index of the first row of each row's window).

        A row is valid when its index >= its row_start; it attends to earlier valid rows with
        the same row_start, at positions index - row_start. Returns the head output of the last
        `n_out` rows [N, n_out, act]: the rows before them only serve as keys and values.
        """
        n, length, _ = rows.shape
        idx = torch.arange(length, device=rows.device)
        pos = (idx - row_start).clamp(0, self.capacity - 1)
        h = self.inp(rows) + self.positions[pos].to(rows.dtype)
        *early, last = self.layers.layers
        if (n_out in (1, length) and not torch.compiler.is_compiling()
                and not bool(row_start.any())):  # every row valid, one window from row 0: plain causal
            # attention, which SDPA applies itself (is_causal: no mask built, masked blocks skipped)
            causal = torch.ones(length, length, dtype=torch.bool, device=rows.device).tril_().logical_not_()
            for layer in early:
                h = layer(h, src_mask=causal, is_causal=True)
            return self.head(self.layers.norm(_last_rows(last, h, None if n_out == 1 else causal, n_out, True)))
        valid = idx >= row_start
        allowed = (idx[None, :, None] >= idx[None, None, :]) & valid[:, None, :] & (row_start[:, :, None] == row_start[:, None, :])
        allowed = allowed | torch.eye(length, dtype=torch.bool, device=rows.device)  # invalid rows see themselves: no NaN
        # additive mask as nn.TransformerEncoder makes it from a bool one: -inf = may not attend
        mask = torch.zeros(allowed.shape, dtype=h.dtype, device=rows.device).masked_fill_(~allowed, float("-inf"))
        mask = mask.repeat_interleave(self.n_heads, dim=0)
        for layer in early:
            h = layer(h, src_mask=mask)
        return self.head(self.layers.norm(_last_rows(last, h, mask[:, -n_out:], n_out)))

    def _sequence(self, x, reset, state):
        nb, nt, _ = x.shape
        cap = self.capacity
        fill = state[TRANSFORMER_FILL][:, 0].clamp(0, cap)
        ext = torch.cat([state[TRANSFORMER_CONTEXT].to(x.dtype), x], dim=1)  # [B, cap + T, obs]
        e_t = cap + torch.arange(nt, device=x.device)
        seg = torch.where(reset, e_t, -1).cummax(dim=1).values  # last reset (ext index) at or before t
        first = torch.maximum(seg, (cap - fill)[:, None])  # first row of t's episode still in reach
        start = torch.maximum(first, e_t - cap + 1)  # first row of t's window
        new_fill = (e_t - first + 1).clamp(max=cap)
        windows = ext.unfold(1, cap, 1)[:, 1:].transpose(2, 3)  # [B, T, cap, obs]: rows e_t - cap + 1 .. e_t
        # no window is cut by the capacity: one causal pass (a data-dependent branch: torch.export
        # traces the general one below, which gives the same numbers)
        if not torch.compiler.is_compiling() and bool((start == first).all()):
            m = int((cap - first[:, 0]).clamp(min=0).max())  # buffer rows any row still needs
            rows = ext[:, cap - m:]
            buf_start = (cap - fill - (cap - m)).expand(m, nb).T
            row_start = torch.cat([buf_start, first - (cap - m)], dim=1)
            y = self._attend(rows, row_start, nt)
        else:  # one pass per window of at most `cap` rows
            y = self._attend(windows.reshape(nb * nt, cap, -1),
                             (start - (e_t - cap + 1)).reshape(-1, 1).expand(-1, cap), 1).reshape(nb, nt, -1)
        return y, {TRANSFORMER_CONTEXT: windows, TRANSFORMER_FILL: new_fill[..., None]}
