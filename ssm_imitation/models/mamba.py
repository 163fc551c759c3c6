"""Mamba motion encoder (paper section III).

    observation [16] -> Linear(16, d_model) -> n_blocks x MambaBlock -> Linear -> Dropout ->
    Linear -> Dropout -> Linear(d_model, 16) -> action [16]

A `MambaBlock` is a residual: u + out_proj(SSM(SiLU(causal depthwise conv(in_proj(u))))), with
the selective SSM of `selective_scan` (diagonal A, input-dependent B, C and delta = softplus(.),
exact zero-order hold) and Mamba's D skip. With `gmlp=True` the block also has Mamba's gate
branch: in_proj gives (x, z) and the SSM output is multiplied by SiLU(z) before out_proj.

State per block: h [d_inner, d_state] (`recurrent_state_ssm`) and the last d_conv - 1 conv
inputs [d_inner, d_conv - 1] (`recurrent_state_conv`). In sequence mode, ("next",
`recurrent_state_ssm`) is the per-step trace of h, [B, T, n_blocks, d_inner, d_state]: the
state the paper plots.

Step mode in eval without autograd (a control loop) runs a compiled numba kernel on numpy views
of the weights (shared memory, so always in sync); with autograd or in training it runs the
torch sequence path with T = 1. Both give the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numba
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ssm_imitation.keys import MAMBA_CONV, MAMBA_SSM
from ssm_imitation.models.base import Encoder
from ssm_imitation.models.selective_scan import _phi, selective_scan, selective_scan_torch

A_GEOMETRIC_RATIO = 0.4  # default ratio between successive fixed A entries over the state axes


def initial_a(a_init: Mapping | None, d_state: int) -> tuple[torch.Tensor, bool]:
    """A's initial diagonal [d_state] and whether it is learned, from an `a_init` config entry.

    `init`: constant (every entry `value`), s4d_real (-(n + 1)), geometric (`value` * ratio**n,
    `ratio` default 0.4: -12.5 gives -12.5, -5, -2, -0.8). `learn`: trained or a fixed buffer.
    """
    cfg = dict(a_init if a_init is not None else {"learn": True, "init": "constant", "value": -1.0})
    cfg.pop("name", None)
    unknown = set(cfg) - {"learn", "init", "value", "ratio"}
    if unknown:
        raise ValueError(f"unknown a_init keys {sorted(unknown)}; known: learn, init, value, ratio")
    init = cfg.get("init", "constant")
    n = torch.arange(d_state, dtype=torch.float64)
    if init == "s4d_real":
        a = -(n + 1.0)
    elif init in ("constant", "geometric"):
        value = cfg.get("value")
        if value is None or not float(value) < 0:
            raise ValueError(f"a_init.value must be a negative number for init={init!r}, got {value!r}")
        ratio = float(cfg.get("ratio") or A_GEOMETRIC_RATIO)
        if init == "geometric" and not 0 < ratio:
            raise ValueError(f"a_init.ratio must be > 0, got {ratio}")
        a = torch.full((d_state,), float(value), dtype=torch.float64)
        if init == "geometric":
            a = a * ratio**n
    else:
        raise ValueError(f"a_init.init must be constant, s4d_real or geometric, got {init!r}")
    return a.float(), bool(cfg.get("learn", True))


class MambaBlock(nn.Module):
    """One residual Mamba block (see the module docstring); weights follow Mamba's layout."""

    def __init__(self, d_model: int, d_inner: int, d_state: int, d_conv: int, dt_rank: int, gmlp: bool,
                 a_init: Mapping | None, dt_min: float = 1e-3, dt_max: float = 0.1):
        super().__init__()
        self.d_inner, self.d_state, self.d_conv, self.dt_rank, self.gmlp = d_inner, d_state, d_conv, dt_rank, gmlp
        self.in_proj = nn.Linear(d_model, d_inner * (2 if gmlp else 1), bias=False)
        self.conv1d = nn.Conv1d(d_inner, d_inner, d_conv, groups=d_inner, bias=True)  # its weights; see _conv
        self.x_proj = nn.Linear(d_inner, dt_rank + 2 * d_state, bias=False)
        self.dt_proj = nn.Linear(dt_rank, d_inner, bias=True)
        std = dt_rank**-0.5
        nn.init.uniform_(self.dt_proj.weight, -std, std)
        dt = torch.exp(torch.rand(d_inner) * (math.log(dt_max) - math.log(dt_min)) + math.log(dt_min)).clamp(min=1e-4)
        with torch.no_grad():  # softplus(bias) = delta in [dt_min, dt_max] (per model step), as in Mamba
            self.dt_proj.bias.copy_(dt + torch.log(-torch.expm1(-dt)))
        a, learn = initial_a(a_init, d_state)
        a = a.expand(d_inner, d_state).clone()
        if learn:
            self.A_log = nn.Parameter(torch.log(-a))  # A = -exp(A_log) stays negative
        else:
            self.register_buffer("A_fixed", a)
        self.D = nn.Parameter(torch.ones(d_inner))
        self.out_proj = nn.Linear(d_inner, d_model, bias=False)

    @property
    def A(self) -> torch.Tensor:
        """The diagonal state matrix [d_inner, d_state] (negative; Abar = exp(delta A), delta per model step)."""
        return -torch.exp(self.A_log) if hasattr(self, "A_log") else self.A_fixed

    def _conv(self, x, reset, conv0):
        """Causal depthwise conv that sees no input from before a reset; also the next conv state.

        x [B, T, C], conv0 [B, C, K-1] -> conv output [B, T, C] and the last K-1 inputs after each
        step [B, T, C, K-1]. Written as K shifted multiply-adds (faster than conv1d at these sizes).
        """
        nb, nt, _ = x.shape
        k = self.d_conv
        conv0 = conv0 * (~reset[:, 0]).to(x.dtype)[:, None, None]
        ext = torch.cat([conv0.transpose(1, 2), x], dim=1)  # [B, K-1+T, C]
        taps = [ext[:, j:j + nt] for j in range(k)]  # tap j holds the input of step t-K+1+j
        if nt > 1 and bool(reset[:, 1:].any()):  # an episode starts inside a row: hide the inputs before it
            t_idx = torch.arange(nt)
            seg_start = torch.where(reset, t_idx, -k).cummax(dim=1).values  # last reset at or before t
            taps = [tap * (t_idx - (k - 1) + j >= seg_start).to(x.dtype)[..., None] for j, tap in enumerate(taps)]
            state = torch.stack(taps[1:], dim=-1)
        else:
            state = ext.unfold(1, k, 1)[..., 1:]  # a view
        w = self.conv1d.weight[:, 0, :]  # [C, K]
        y = self.conv1d.bias + taps[0] * w[:, 0]
        for j in range(1, k):
            y = y + taps[j] * w[:, j]
        return y, state

    def forward(self, u, reset, h0, conv0, scan=selective_scan):
        """u [B, T, d_model] -> (u + block(u) [B, T, d_model], h trace [B, T, C, N], conv state [B, T, C, K-1]).
        `scan`: the selective scan (`selective_scan_torch` for torch.export)."""
        xz = self.in_proj(u)
        x, z = (xz.chunk(2, dim=-1) if self.gmlp else (xz, None))
        x, conv_next = self._conv(x, reset, conv0)
        x = F.silu(x)
        dt, b, c = self.x_proj(x).split([self.dt_rank, self.d_state, self.d_state], dim=-1)
        delta = F.softplus(self.dt_proj(dt))
        y, hs = scan(x, delta, self.A, b, c, h0, reset)
        y = y + self.D * x
        if self.gmlp:
            y = y * F.silu(z)
        return u + self.out_proj(y), hs, conv_next


class Mamba(Encoder):
    """Mamba motion encoder; kwargs are conf/model/mamba.yaml (dims, `gmlp`, `dropout`, `a_init`)."""

    carries_state = True

    def __init__(self, obs_dim: int = 16, act_dim: int = 16, d_model: int = 16, n_blocks: int = 1, d_state: int = 4,
                 d_conv: int = 4, expand: int = 2, gmlp: bool = False, dropout: float = 0.25,
                 a_init: Mapping | None = None, dt_rank: int | str = "auto"):
        if min(d_model, n_blocks, d_state, d_conv, expand) < 1:
            raise ValueError("d_model, n_blocks, d_state, d_conv and expand must be >= 1")
        self.n_blocks, self.d_state, self.d_conv = int(n_blocks), int(d_state), int(d_conv)
        self.d_inner = int(expand * d_model)
        super().__init__(obs_dim, act_dim)
        rank = math.ceil(d_model / 16) if dt_rank == "auto" else int(dt_rank)
        self.inp = nn.Linear(self.obs_dim, d_model)
        self.blocks = nn.ModuleList(MambaBlock(d_model, self.d_inner, self.d_state, self.d_conv, rank, bool(gmlp), a_init)
                                    for _ in range(self.n_blocks))
        self.head = nn.Sequential(nn.Linear(d_model, d_model), nn.Dropout(dropout), nn.Linear(d_model, d_model),
                                  nn.Dropout(dropout), nn.Linear(d_model, self.act_dim))
        self._np_cache = None

    def state_spec(self):
        return {MAMBA_SSM: ((self.n_blocks, self.d_inner, self.d_state), None),
                MAMBA_CONV: ((self.n_blocks, self.d_inner, self.d_conv - 1), None)}

    def _sequence(self, x, reset, state, scan=selective_scan):
        u = self.inp(x)
        hs, convs = [], []
        for i, block in enumerate(self.blocks):
            u, h, c = block(u, reset, state[MAMBA_SSM][:, i], state[MAMBA_CONV][:, i], scan)
            hs.append(h)
            convs.append(c)
        return self.head(u), {MAMBA_SSM: torch.stack(hs, 2), MAMBA_CONV: torch.stack(convs, 2)}

    def export_step(self, x, reset, state):
        """Step mode in plain torch (the torch scan, no numba): what `torch.export` traces."""
        y, nxt = self._sequence(x[:, None], reset[:, None], state, scan=selective_scan_torch)
        return y[:, 0], {k: v[:, 0] for k, v in nxt.items()}

    def _step(self, x, reset, state):
        if self.training or torch.is_grad_enabled():
            return super()._step(x, reset, state)
        y, h, c = self.step(x, state[MAMBA_SSM], state[MAMBA_CONV], reset)
        return y, {MAMBA_SSM: h, MAMBA_CONV: c}

    # -- lean step for control loops ----------------------------------------------------
    def _numpy_weights(self) -> list:
        """Numpy views (shared memory) of the weights, so step() always sees the current values.

        Rebuilt after `.to()`/`.double()` (`_apply`) and `load_state_dict`, which may replace tensors.
        """
        if self._np_cache is None:
            tensors = [self.inp.weight, self.inp.bias]
            for blk in self.blocks:
                tensors += [blk.in_proj.weight, blk.conv1d.weight[:, 0, :], blk.conv1d.bias, blk.x_proj.weight,
                            blk.dt_proj.weight, blk.dt_proj.bias, blk.A_log if hasattr(blk, "A_log") else blk.A_fixed,
                            blk.D, blk.out_proj.weight]
            linears = [m for m in self.head if isinstance(m, nn.Linear)]
            tensors += [m.weight for m in linears] + [m.bias for m in linears]
            self._np_cache = [t.detach().numpy() for t in tensors]
        return self._np_cache

    def _apply(self, fn, *args, **kwargs):
        self._np_cache = None
        return super()._apply(fn, *args, **kwargs)

    def _load_from_state_dict(self, *args, **kwargs):
        self._np_cache = None
        return super()._load_from_state_dict(*args, **kwargs)

    def step(self, x: torch.Tensor, ssm: torch.Tensor, conv: torch.Tensor, reset: torch.Tensor | None = None):
        """One control step on normalised inputs, no autograd, eval semantics (no dropout).

        x [B, obs] normalised observation, ssm [B, n_blocks, d_inner, d_state], conv
        [B, n_blocks, d_inner, d_conv - 1], reset [B] bool (None = no reset). Returns the
        normalised action [B, act] and the next ssm and conv states (new tensors).
        """
        w = self._numpy_weights()  # numpy only from here: no autograd graph is built
        xn = x.detach().numpy()
        h_in, c_in = ssm.detach().numpy(), conv.detach().numpy()
        h_out, c_out = np.empty_like(h_in), np.empty_like(c_in)
        rs = np.zeros(xn.shape[0], dtype=np.bool_) if reset is None else reset.detach().numpy()
        u = _linear(xn, w[0], w[1])
        for i, blk in enumerate(self.blocks):
            in_w, conv_w, conv_b, x_w, dt_w, dt_b, a, d_skip, out_w = w[2 + 9 * i: 11 + 9 * i]
            a = -np.exp(a) if hasattr(blk, "A_log") else a
            _block_step(u, in_w, conv_w, conv_b, x_w, dt_w, dt_b, a, d_skip, out_w, h_in[:, i], c_in[:, i],
                        rs, blk.gmlp, h_out[:, i], c_out[:, i])
        ws, bs = w[-6:-3], w[-3:]
        y = _linear(_linear(_linear(u, ws[0], bs[0]), ws[1], bs[1]), ws[2], bs[2])
        return torch.from_numpy(y), torch.from_numpy(h_out), torch.from_numpy(c_out)


@numba.njit(cache=True)
def _linear(x, w, b):
    """x [B, n_in] @ w.T [n_in, n_out] + b (one compiled call: tiny matrices, no numpy overhead)."""
    out = np.empty((x.shape[0], w.shape[0]), dtype=x.dtype)
    for i in range(x.shape[0]):
        for o in range(w.shape[0]):
            acc = b[o]
            for j in range(w.shape[1]):
                acc += w[o, j] * x[i, j]
            out[i, o] = acc
    return out


@numba.njit(cache=True)
def _block_step(u, in_w, conv_w, conv_b, x_w, dt_w, dt_b, a, d_skip, out_w, h_in, c_in, reset, gmlp, h_out, c_out):
    """One step of a MambaBlock for every batch row; u [B, d_model] is updated in place (residual)."""
    nb, d_model = u.shape
    nd, ns = a.shape
    k = conv_w.shape[1]
    rank = dt_w.shape[1]
    xz = np.empty(in_w.shape[0])
    xs = np.empty(nd)
    dbc = np.empty(x_w.shape[0])
    y = np.empty(nd)
    for b in range(nb):
        keep = 0.0 if reset[b] else 1.0
        for e in range(in_w.shape[0]):
            acc = 0.0
            for j in range(d_model):
                acc += in_w[e, j] * u[b, j]
            xz[e] = acc
        for d in range(nd):  # causal conv over (state, new input), then SiLU
            acc = conv_b[d] + conv_w[d, k - 1] * xz[d]
            for j in range(k - 1):
                acc += conv_w[d, j] * c_in[b, d, j] * keep
            for j in range(k - 2):
                c_out[b, d, j] = c_in[b, d, j + 1] * keep
            if k > 1:
                c_out[b, d, k - 2] = xz[d]
            xs[d] = acc / (1.0 + math.exp(-acc))
        for e in range(x_w.shape[0]):
            acc = 0.0
            for d in range(nd):
                acc += x_w[e, d] * xs[d]
            dbc[e] = acc
        for d in range(nd):
            acc = dt_b[d]
            for r in range(rank):
                acc += dt_w[d, r] * dbc[r]
            dt = acc if acc > 20.0 else math.log1p(math.exp(acc))  # softplus as torch (threshold 20)
            yd = d_skip[d] * xs[d]
            for n in range(ns):
                z = dt * np.float64(a[d, n])
                em1 = math.expm1(z)
                hn = (em1 + 1.0) * h_in[b, d, n] * keep + dt * _phi(z, em1) * dbc[rank + n] * xs[d]
                h_out[b, d, n] = hn
                yd += dbc[rank + ns + n] * hn
            if gmlp:
                zg = xz[nd + d]
                yd *= zg / (1.0 + math.exp(-zg))
            y[d] = yd
        for j in range(d_model):
            acc = 0.0
            for d in range(nd):
                acc += out_w[j, d] * y[d]
            u[b, j] += acc
