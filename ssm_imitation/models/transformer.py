"""Causal Transformer baseline with a bounded context.

    observation -> Linear(16, d_model) + sinusoidal position -> n_layers pre-LN encoder layers
    (causal) -> LayerNorm -> Linear(d_model, 16) -> action

Each output at step t is the last output of the Transformer run on the window of inputs
[max(episode start, t - capacity + 1), t], positions counted 0, 1, ... from the window's oldest
row. capacity = `context` (e.g. 20) or, with `context=None`, `max_len` + 1 (`max_len` is the
episode limit in control periods; an episode of that many periods records one observation more,
the initial one, so the whole episode fits and no window is cut).

Step mode's state, and what one step costs:

- a window of `context` steps slides, so every row's position changes at every step: the state is
  the window of inputs (`recurrent_state_context` [capacity, obs], normalised, newest last) and
  the Transformer reruns on it, O(capacity) rows per step;
- a whole episode's rows keep their positions (counted from the episode start), so what each
  layer's attention reads its keys and values from never changes once written: the state is
  those rows (`recurrent_state_rows` [n_layers, capacity, d_model], each layer's normalised
  input, newest last; a key/value cache) and a step runs the new row alone through the layers.
  A row of an episode longer than the capacity (never, with capacity = max_len + 1) would see
  the last `capacity` rows at their positions in the episode (clamped to capacity - 1).

Both keep `recurrent_state_fill` [1], how many rows are valid. Sequence mode computes the same
numbers: one causal pass when no row needs the state's rows and no window is cut by the
capacity, otherwise one pass per window (context) or the new rows against the cached ones
(whole episode). The last encoder layer, the final LayerNorm and the head run only for the rows
whose output is used (a window's last row; a step's one row), with keys and values from every row.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from ssm_imitation.keys import TRANSFORMER_CONTEXT, TRANSFORMER_FILL, TRANSFORMER_ROWS
from ssm_imitation.models.base import Encoder


def sinusoidal_positions(n: int, d: int) -> torch.Tensor:
    """[n, d] sine/cosine position table (Vaswani et al.)."""
    pos = torch.arange(n, dtype=torch.float64)[:, None]
    freq = torch.exp(torch.arange(0, d, 2, dtype=torch.float64) * (-math.log(10000.0) / d))
    table = torch.zeros(n, d, dtype=torch.float64)
    table[:, 0::2] = torch.sin(pos * freq)
    table[:, 1::2] = torch.cos(pos * freq)[:, : d // 2]
    return table.float()


def _layer_rows(layer: nn.TransformerEncoderLayer, h: torch.Tensor, q: torch.Tensor, kv: torch.Tensor,
                mask: torch.Tensor | None, causal: bool = False) -> torch.Tensor:
    """What the pre-LN `layer` outputs for the rows h [N, R, d] whose normalised inputs are
    q = layer.norm1(h), with keys and values from the normalised rows kv [N, S, d]: `mask`
    (additive, [N * heads, R, S]) or, with `causal`, the causal mask (R = S) or none. The same
    weights, dropouts and activation as `nn.TransformerEncoderLayer`."""
    attn = layer.self_attn(q, kv, kv, attn_mask=mask, need_weights=False, is_causal=causal)[0]
    x = h + layer.dropout1(attn)
    return x + layer.dropout2(layer.linear2(layer.dropout(layer.activation(layer.linear1(layer.norm2(x))))))


def _attention(attn: nn.MultiheadAttention, q: torch.Tensor, kv: torch.Tensor, allowed: torch.Tensor) -> torch.Tensor:
    """`attn` (batch first, keys = values) of the query rows q [N, R, d] on the rows kv [N, S, d],
    `allowed` [N, 1, R, S] bool: its projections around one SDPA call (the ops of
    nn.MultiheadAttention without its checks)."""
    d, heads = q.shape[-1], attn.num_heads
    w, b = attn.in_proj_weight, attn.in_proj_bias
    k, v = F.linear(kv, w[d:], b[d:]).chunk(2, dim=-1)
    split = lambda t: t.unflatten(-1, (heads, d // heads)).transpose(1, 2)  # noqa: E731  [N, heads, rows, d / heads]
    out = F.scaled_dot_product_attention(split(F.linear(q, w[:d], b[:d])), split(k), split(v), attn_mask=allowed,
                                         dropout_p=attn.dropout if attn.training else 0.0)
    return attn.out_proj(out.transpose(1, 2).flatten(-2))


def _additive(allowed: torch.Tensor, heads: int, dtype: torch.dtype) -> torch.Tensor:
    """[N, R, S] bool (may attend) -> the additive mask [N * heads, R, S] as nn.TransformerEncoder
    makes it from a bool one: -inf = may not attend."""
    mask = torch.zeros(allowed.shape, dtype=dtype, device=allowed.device).masked_fill_(~allowed, float("-inf"))
    return mask.repeat_interleave(heads, dim=0)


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
        self.whole_episode = context is None  # the state caches each layer's rows (see the module docstring)
        self.d_model, self.n_layers = int(d_model), int(n_layers)
        super().__init__(obs_dim, act_dim, chunk, ensemble_decay)
        self.inp = nn.Linear(self.obs_dim, d_model)
        self.register_buffer("positions", sinusoidal_positions(self.capacity, d_model), persistent=False)
        layer = nn.TransformerEncoderLayer(d_model, n_heads, d_ff, dropout, batch_first=True, norm_first=True)
        self.layers = nn.TransformerEncoder(layer, n_layers, norm=nn.LayerNorm(d_model), enable_nested_tensor=False)
        self.head = nn.Linear(d_model, self.out_dim)

    def state_spec(self):
        fill = {TRANSFORMER_FILL: ((1,), torch.int64)}
        if self.whole_episode:
            return {TRANSFORMER_ROWS: ((self.n_layers, self.capacity, self.d_model), None), **fill}
        return {TRANSFORMER_CONTEXT: ((self.capacity, self.obs_dim), None), **fill}

    def _attend(self, rows: torch.Tensor, row_start: torch.Tensor, n_out: int,
                trace: list | None = None) -> torch.Tensor:
        """rows [N, L, obs], row_start [N, L] (index of the first row of each row's window).

        A row is valid when its index >= its row_start; it attends to earlier valid rows with
        the same row_start, at positions index - row_start. Returns the head output of the last
        `n_out` rows [N, n_out, act]: the rows before them only serve as keys and values.
        `trace` (a list, n_out = L): gets each layer's normalised input rows [N, L, d_model].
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
                if trace is not None:
                    trace.append(layer.norm1(h))
                h = layer(h, src_mask=causal, is_causal=True)
            kv = last.norm1(h)
            if trace is not None:
                trace.append(kv)
            out = _layer_rows(last, h[:, -n_out:], kv[:, -n_out:], kv, None if n_out == 1 else causal, n_out > 1)
            return self.head(self.layers.norm(out))
        valid = idx >= row_start
        allowed = (idx[None, :, None] >= idx[None, None, :]) & valid[:, None, :] & (row_start[:, :, None] == row_start[:, None, :])
        allowed = allowed | torch.eye(length, dtype=torch.bool, device=rows.device)  # invalid rows see themselves: no NaN
        mask = _additive(allowed, self.n_heads, h.dtype)
        for layer in early:
            if trace is not None:
                trace.append(layer.norm1(h))
            h = layer(h, src_mask=mask)
        kv = last.norm1(h)
        if trace is not None:
            trace.append(kv)
        return self.head(self.layers.norm(_layer_rows(last, h[:, -n_out:], kv[:, -n_out:], kv, mask[:, -n_out:])))

    def _sequence(self, x, reset, state):
        nb, nt, _ = x.shape
        cap = self.capacity
        fill = state[TRANSFORMER_FILL][:, 0].clamp(0, cap)
        e_t = cap + torch.arange(nt, device=x.device)  # the new rows' indices after the state's cap rows
        seg = torch.where(reset, e_t, -1).cummax(dim=1).values  # last reset at or before t
        first = torch.maximum(seg, (cap - fill)[:, None])  # first row of t's episode still in reach
        start = torch.maximum(first, e_t - cap + 1)  # first row of t's window
        new_fill = (e_t - first + 1).clamp(max=cap)[..., None]
        if self.whole_episode:
            y, rows = self._sequence_rows(x, state[TRANSFORMER_ROWS].to(x.dtype), e_t, first, start)
            return y, {TRANSFORMER_ROWS: rows, TRANSFORMER_FILL: new_fill}
        ext = torch.cat([state[TRANSFORMER_CONTEXT].to(x.dtype), x], dim=1)  # [B, cap + T, obs]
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
        return y, {TRANSFORMER_CONTEXT: windows, TRANSFORMER_FILL: new_fill}

    def _sequence_rows(self, x, cached, e_t, first, start):
        """The whole-episode pass: the new rows x [B, T, obs] after the cached rows [B, n_layers, cap,
        d_model] (indices 0 .. cap - 1; e_t [T], first and start [B, T]: the new rows' indices, the
        first row of their episode and of their window). Returns the output [B, T, out] and the state
        after every step [B, T, n_layers, cap, d_model] (a view)."""
        nt, cap = x.shape[1], self.capacity
        trace: list = []
        if not torch.compiler.is_compiling() and bool((first >= cap).all() and (start == first).all()):
            y = self._attend(x, first - cap, nt, trace)  # no row reads a cached one: the causal pass
        else:  # the new rows against the cached ones and each other
            h = self.inp(x) + self.positions[(e_t - first).clamp(0, cap - 1)].to(x.dtype)
            lo = 0 if torch.compiler.is_compiling() else min(int(start.min()), cap)  # rows before: no one reads
            j = torch.arange(lo, cap + nt, device=x.device)
            allowed = ((j >= start[..., None]) & (j <= e_t[:, None]))[:, None]  # [B, 1, T, rows]
            for i, layer in enumerate(self.layers.layers):
                q = layer.norm1(h)
                trace.append(q)
                attn = _attention(layer.self_attn, q, torch.cat([cached[:, i, lo:], q], dim=1), allowed)
                x = h + layer.dropout1(attn)
                h = x + layer.dropout2(layer.linear2(layer.dropout(layer.activation(layer.linear1(layer.norm2(x))))))
            y = self.head(self.layers.norm(h))
        ext = torch.cat([cached, torch.stack(trace, dim=1)], dim=2)  # [B, n_layers, cap + T, d_model]
        return y, ext.unfold(2, cap, 1)[:, :, 1:].permute(0, 2, 1, 4, 3)
