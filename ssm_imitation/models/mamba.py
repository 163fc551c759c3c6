"""Mamba motion encoder (paper section III).

    observation [16] -> Linear(16, d_model) -> n_blocks x MambaBlock -> Linear -> Dropout ->
    Linear -> Dropout -> Linear(d_model, 16) -> action [16]

A `MambaBlock` is a residual: u + out_proj(SSM(SiLU(causal depthwise conv(in_proj(u))))), with
the selective SSM of `selective_scan` (diagonal A, input-dependent B, C and delta = softplus(.),
exact zero-order hold) and Mamba's D skip. With `gmlp=True` the block also has Mamba's gate
branch: in_proj gives (x, z) and the SSM output is multiplied by SiLU(z) before out_proj.
`skips=False` (a diagnostic) removes the residual and the D skip, the block's linear paths from
its input to its output: what reaches the head has passed through the SSM state. `norm=True` adds
Mamba's RMSNorm (Gu and Dao 2023): each block sees norm(u) (the residual adds to u itself) and the
head sees norm(the last block's output), so what reaches the head is bounded whatever the input.

State per block: h [d_inner, d_state] (`recurrent_state_ssm`) and the last d_conv - 1 conv
inputs [d_inner, d_conv - 1] (`recurrent_state_conv`). In sequence mode, ("next",
`recurrent_state_ssm`) is the per-step trace of h, [B, T, n_blocks, d_inner, d_state]: the
state the paper plots.

The TensorDict call in step mode, eval, without autograd (a control loop, a TorchRL rollout) is
one compiled numba kernel from the physical observation to the bounded physical action and the
next state, on numpy views of the weights (shared memory, so always in sync); with autograd or
in training step mode runs the torch sequence path with T = 1. Both give the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numba
import numpy as np
import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn

from torchrl.modules import recurrent_mode

from ssm_imitation.keys import ACTION, ACTION_CHUNK, IS_INIT, MAMBA_CONV, MAMBA_SSM, NEXT, OBSERVATION
from ssm_imitation.models.base import Encoder
from ssm_imitation.models.block_op import mamba_block_numba
from ssm_imitation.models.selective_scan import _phi, ssm_torch

NORM_EPS = 1e-5  # RMSNorm's epsilon, as Mamba's
SCANS = ("auto", "numba", "torch")  # the `scan` choices, see Mamba._scan_fn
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
                 a_init: Mapping | None, dt_min: float = 1e-3, dt_max: float = 0.1, skips: bool = True,
                 norm: bool = False):
        super().__init__()
        self.d_inner, self.d_state, self.d_conv, self.dt_rank, self.gmlp = d_inner, d_state, d_conv, dt_rank, gmlp
        self.skips = bool(skips)
        self.norm = nn.RMSNorm(d_model, eps=NORM_EPS) if norm else nn.Identity()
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
        if self.skips:
            self.D = nn.Parameter(torch.ones(d_inner))
        else:  # no D skip: a zero buffer (the kernels keep one code path)
            self.register_buffer("D", torch.zeros(d_inner))
        self.out_proj = nn.Linear(d_inner, d_model, bias=False)

    @property
    def A(self) -> torch.Tensor:
        """The diagonal state matrix [d_inner, d_state] (negative; Abar = exp(delta A), delta per model step)."""
        return -torch.exp(self.A_log) if hasattr(self, "A_log") else self.A_fixed

    def _conv(self, x, reset, conv0):
        """Causal depthwise conv that sees no input from before a reset, then SiLU; also the next conv state.

        x [B, T, C], conv0 [B, C, K-1] -> SiLU(conv output) [B, T, C] and the last K-1 inputs after
        each step [B, T, C, K-1]. Written as K shifted multiply-adds (faster than conv1d at these sizes).
        """
        nb, nt, _ = x.shape
        k = self.d_conv
        conv0 = conv0 * (~reset[:, 0]).to(x.dtype)[:, None, None]
        ext = torch.cat([conv0.transpose(1, 2), x], dim=1)  # [B, K-1+T, C]
        taps = [ext[:, j:j + nt] for j in range(k)]  # tap j holds the input of step t-K+1+j
        if nt > 1 and bool(reset[:, 1:].any()):  # an episode starts inside a row: hide the inputs before it
            t_idx = torch.arange(nt, device=x.device)
            seg_start = torch.where(reset, t_idx, -k).cummax(dim=1).values  # last reset at or before t
            taps = [tap * (t_idx - (k - 1) + j >= seg_start).to(x.dtype)[..., None] for j, tap in enumerate(taps)]
            state = torch.stack(taps[1:], dim=-1)
        else:
            state = ext.unfold(1, k, 1)[..., 1:]  # a view
        w = self.conv1d.weight[:, 0, :].t().contiguous()  # [K, C]: contiguous rows (a strided column is 4x slower)
        y = self.conv1d.bias + taps[0] * w[0]
        for j in range(1, k):
            y = y + taps[j] * w[j]
        return F.silu(y), state

    def forward(self, u, reset, h0, conv0, ssm=None):
        """u [B, T, d_model] -> (u + block(u) [B, T, d_model] (block(u) alone without `skips`), h trace
        [B, T, C, N], conv state [B, T, C, K-1]). `ssm` None: the block's branch as one numba op (CPU,
        `block_op.mamba_block_numba`); `ssm_torch`: in torch ops (any device, torch.export)."""
        v = self.norm(u)
        if ssm is None:
            out, hs, conv_next = mamba_block_numba(self, v, reset, h0, conv0)
        else:
            xz = self.in_proj(v)
            x, z = (xz.chunk(2, dim=-1) if self.gmlp else (xz, None))
            x, conv_next = self._conv(x, reset, conv0)
            dt, b, c = self.x_proj(x).split([self.dt_rank, self.d_state, self.d_state], dim=-1)
            y, hs = ssm(x, self.dt_proj(dt), self.A, b, c, h0, reset, self.D, z)
            out = self.out_proj(y)
        return (u + out if self.skips else out), hs, conv_next


class Mamba(Encoder):
    """Mamba motion encoder; kwargs are conf/model/mamba.yaml (dims, `gmlp`, `dropout`, `a_init`, `scan`:
    the selective scan of sequence mode, see `_scan_fn`; `skips`: the blocks' residual and D skip;
    `norm`: Mamba's RMSNorm before each block and before the head)."""

    carries_state = True

    def __init__(self, obs_dim: int = 16, act_dim: int = 16, d_model: int = 16, n_blocks: int = 1, d_state: int = 4,
                 d_conv: int = 4, expand: int = 2, gmlp: bool = False, dropout: float = 0.25,
                 a_init: Mapping | None = None, dt_rank: int | str = "auto", scan: str = "auto", skips: bool = True,
                 chunk: int = 1, ensemble_decay: float = 0.0, norm: bool = False):
        if scan not in SCANS:
            raise ValueError(f"scan must be one of {', '.join(SCANS)}, got {scan!r}")
        if min(d_model, n_blocks, d_state, d_conv, expand) < 1:
            raise ValueError("d_model, n_blocks, d_state, d_conv and expand must be >= 1")
        self.n_blocks, self.d_state, self.d_conv = int(n_blocks), int(d_state), int(d_conv)
        self.scan = scan
        self.d_inner = int(expand * d_model)
        super().__init__(obs_dim, act_dim, chunk, ensemble_decay)
        rank = math.ceil(d_model / 16) if dt_rank == "auto" else int(dt_rank)
        self.inp = nn.Linear(self.obs_dim, d_model)
        self.blocks = nn.ModuleList(MambaBlock(d_model, self.d_inner, self.d_state, self.d_conv, rank, bool(gmlp),
                                               a_init, skips=skips, norm=norm) for _ in range(self.n_blocks))
        self.norm_f = nn.RMSNorm(d_model, eps=NORM_EPS) if norm else nn.Identity()
        self.head = nn.Sequential(nn.Linear(d_model, d_model), nn.Dropout(dropout), nn.Linear(d_model, d_model),
                                  nn.Dropout(dropout), nn.Linear(d_model, self.out_dim))
        self._ssm_shape = torch.Size((self.n_blocks, self.d_inner, self.d_state))
        self._conv_shape = torch.Size((self.n_blocks, self.d_inner, self.d_conv - 1))
        self._np_cache = None

    def state_spec(self):
        return {MAMBA_SSM: ((self.n_blocks, self.d_inner, self.d_state), None),
                MAMBA_CONV: ((self.n_blocks, self.d_inner, self.d_conv - 1), None)}

    def _scan_fn(self, device: torch.device):
        """The blocks' `ssm` for tensors on `device`: `scan` = numba (None: each block one numba op,
        CPU only), torch (`ssm_torch`, the chunked torch scan, any device) or auto (numba on the CPU,
        torch elsewhere)."""
        if self.scan == "torch" or (self.scan == "auto" and device.type != "cpu"):
            return ssm_torch
        if device.type != "cpu":
            raise RuntimeError(f"model.scan=numba runs on the CPU only, the model is on {device}; use scan=auto or torch")
        return None

    def _sequence(self, x, reset, state, scan=None):
        scan = scan or self._scan_fn(x.device)
        u = self.inp(x)
        hs, convs = [], []
        for i, block in enumerate(self.blocks):
            u, h, c = block(u, reset, state[MAMBA_SSM][:, i], state[MAMBA_CONV][:, i], scan)
            hs.append(h)
            convs.append(c)
        if self.n_blocks == 1:  # a view: no copy of the traces (the training step reads their last step only)
            return self.head(self.norm_f(u)), {MAMBA_SSM: hs[0].unsqueeze(2), MAMBA_CONV: convs[0].unsqueeze(2)}
        return self.head(self.norm_f(u)), {MAMBA_SSM: torch.stack(hs, 2), MAMBA_CONV: torch.stack(convs, 2)}

    def export_step(self, x, reset, state):
        """Step mode in plain torch (the torch scan, no numba): what `torch.export` traces."""
        y, nxt = self._sequence(x[:, None], reset[:, None], state, scan=ssm_torch)
        return y[:, 0], {k: v[:, 0] for k, v in nxt.items()}

    # -- fused step for control loops ---------------------------------------------------
    def forward(self, td):
        """The TensorDict call. Step mode in eval without autograd (a control loop, a TorchRL
        rollout) runs one compiled kernel from the physical observation to the bounded physical
        action and the next state (`_fused_step`); otherwise `Encoder.forward` (torch)."""
        if self.training or torch.is_grad_enabled() or recurrent_mode():
            return super().forward(td)
        args = self._kernel_args()
        plain = type(td) is TensorDict and td.device is None  # TensorDict's private fast get/set apply
        get = td._get_str if plain else td.get
        obs, is_init = get(OBSERVATION, None), get(IS_INIT, None)
        ssm, conv = get(MAMBA_SSM, None), get(MAMBA_CONV, None)
        nd = len(td.batch_size)
        if (args is None or obs is None or is_init is None or obs.shape[-1] != self.obs_dim or obs.device != _CPU
                or (ssm is not None and ssm.shape[nd:] != self._ssm_shape)
                or (conv is not None and conv.shape[nd:] != self._conv_shape)):
            return super().forward(td)  # another device, or a malformed input: its errors
        shape = td.batch_size
        nb = shape.numel()
        dtype, np_dtype = args[0], args[1]
        x = _array(obs, (nb, self.obs_dim), dtype)
        reset = _array(is_init, (nb,), torch.bool)
        h_in = np.zeros((nb, *self._ssm_shape), np_dtype) if ssm is None else _array(ssm, (nb, *self._ssm_shape), dtype)
        c_in = np.zeros((nb, *self._conv_shape), np_dtype) if conv is None else _array(conv, (nb, *self._conv_shape), dtype)
        act = np.empty((nb, self.out_dim), np_dtype)
        h_out, c_out = np.empty_like(h_in), np.empty_like(c_in)
        _fused_step(x, reset, h_in, c_in, *args[2:], act, h_out, c_out)
        chunk = torch.from_numpy(act.reshape(*shape, self.chunk, self.act_dim))
        act = chunk[..., 0, :]
        h_out = torch.from_numpy(h_out.reshape(*shape, *self._ssm_shape))
        c_out = torch.from_numpy(c_out.reshape(*shape, *self._conv_shape))
        nxt = get(NEXT, None) if plain else None
        if plain and type(nxt) is TensorDict and nxt.device is None and nxt.batch_size == shape:
            td._set_str(ACTION, act, inplace=False, validated=True)
            nxt._set_str(MAMBA_SSM, h_out, inplace=False, validated=True)
            nxt._set_str(MAMBA_CONV, c_out, inplace=False, validated=True)
        else:
            td.set(ACTION, act)
            td.set((NEXT, MAMBA_SSM), h_out)
            td.set((NEXT, MAMBA_CONV), c_out)
        if self.chunk > 1:
            td.set(ACTION_CHUNK, chunk)
        return td

    def _kernel_args(self) -> tuple | None:
        """(torch dtype, numpy dtype, then `_fused_step`'s weight arguments: numpy views sharing the
        tensors' memory, so the kernel always sees the current values), or None off the CPU.

        Rebuilt after `.to()`/`.double()` (`_apply`) and `load_state_dict`, which may replace tensors.
        """
        if self._np_cache is None:
            if self.obs_mean.device.type != "cpu":
                return None
            v = lambda t: t.detach().contiguous().numpy()  # noqa: E731
            blocks = self.blocks
            learned = hasattr(blocks[0], "A_log")
            per_block = [tuple(v(f(b)) for b in blocks) for f in (
                lambda b: b.in_proj.weight, lambda b: b.conv1d.weight[:, 0, :], lambda b: b.conv1d.bias,
                lambda b: b.x_proj.weight, lambda b: b.dt_proj.weight, lambda b: b.dt_proj.bias,
                lambda b: b.A_log if learned else b.A_fixed, lambda b: b.D, lambda b: b.out_proj.weight)]
            normed = isinstance(self.norm_f, nn.RMSNorm)
            ones = np.ones(self.inp.out_features, dtype=v(self.inp.weight).dtype)
            norms = (tuple(v(b.norm.weight) if normed else ones for b in blocks),
                     v(self.norm_f.weight) if normed else ones)
            norm = tuple(v(t) for t in (self.obs_mean, self.obs_std, self.obs_clip.reshape(1), self.act_mean,
                                        self.act_std, self.act_lo, self.act_hi, self.act_base))
            head = tuple(v(t) for m in self.head if isinstance(m, nn.Linear) for t in (m.weight, m.bias))
            self._np_cache = (self.float_dtype, norm[0].dtype, norm, bool(self.act_base.any()), v(self.inp.weight),
                              v(self.inp.bias), *per_block, learned, bool(blocks[0].gmlp),
                              1.0 if blocks[0].skips else 0.0, normed, *norms, head)
        return self._np_cache

    def _apply(self, fn, *args, **kwargs):
        self._np_cache = None
        return super()._apply(fn, *args, **kwargs)

    def _load_from_state_dict(self, *args, **kwargs):
        self._np_cache = None
        return super()._load_from_state_dict(*args, **kwargs)


_CPU = torch.device("cpu")


def _array(value: torch.Tensor, shape: tuple, dtype: torch.dtype) -> np.ndarray:
    """A CPU tensor as a C-contiguous numpy array of `shape` and `dtype` (a view where it can be)."""
    if value.dtype != dtype:
        value = value.to(dtype)
    if value.requires_grad:
        value = value.detach()
    return np.ascontiguousarray(value.numpy().reshape(shape))


@numba.njit(cache=True)
def _fused_step(obs, reset, h_in, c_in, norm, has_base, inp_w, inp_b, in_w, conv_w, conv_b, x_w, dt_w, dt_b, a_raw,
                d_skip, out_w, a_learned, gmlp, residual, normed, norm_w, norm_f_w, head, act, h_out, c_out):
    """One eval step of `Mamba` for every batch row, the physical observation to the physical action.

    obs [B, obs] physical; reset [B] bool; h_in / h_out [B, n_blocks, d_inner, d_state]; c_in / c_out
    [B, n_blocks, d_inner, d_conv - 1]; act [B, chunk * act] is filled (physical units, rad and N*m,
    chunk rows then channels). `norm`: obs_mean, obs_std, obs_clip [1], act_mean, act_std [chunk * act],
    act_lo, act_hi [act], act_base [act, obs] (added to every chunk row where `has_base`). The
    per-block arguments are tuples over the blocks (A as A_log when `a_learned`); `residual`: 1.0
    with the blocks' residual, 0.0 without; where `normed`, RMSNorm with the weights `norm_w` (a
    tuple over the blocks) before each block and `norm_f_w` before the head; `head`: 3 x (weight,
    bias). The normalisation and the bounds are `Encoder`'s ops in the model's dtype; the layers (and
    the base) accumulate in float64.
    """
    obs_mean, obs_std, obs_clip, act_mean, act_std, act_lo, act_hi, act_base = norm
    n_act = act_lo.shape[0]
    clip = obs_clip[0]
    nb = obs.shape[0]
    d_model = inp_w.shape[0]
    nd, ns = d_skip[0].shape[0], h_in.shape[3]
    k = conv_w[0].shape[1]
    rank = dt_w[0].shape[1]
    xn = np.empty(obs.shape[1], dtype=obs.dtype)
    u = np.empty(d_model)
    un = np.empty(d_model)  # RMSNorm(u) where `normed`
    xz = np.empty(in_w[0].shape[0])
    xs = np.empty(nd)
    dbc = np.empty(x_w[0].shape[0])
    y = np.empty(nd)
    v1 = np.empty(d_model)
    v2 = np.empty(d_model)
    w1, b1, w2, b2, w3, b3 = head
    for b in range(nb):
        keep = 0.0 if reset[b] else 1.0
        for j in range(xn.shape[0]):  # Encoder.normalize_observation (eval): ops in the model's dtype
            xv = (obs[b, j] - obs_mean[j]) / obs_std[j]
            xn[j] = max(min(xv, clip), -clip)
        _dense(inp_w, inp_b, xn, u)
        for i in range(len(in_w)):
            iw, cw, cb, xw, dw, db, ar, dsk, ow = (in_w[i], conv_w[i], conv_b[i], x_w[i], dt_w[i], dt_b[i], a_raw[i],
                                                   d_skip[i], out_w[i])
            seen = _rms_norm(u, norm_w[i], un) if normed else u  # what the block's in_proj sees
            for e in range(iw.shape[0]):
                acc = 0.0
                for j in range(d_model):
                    acc += iw[e, j] * seen[j]
                xz[e] = acc
            for d in range(nd):  # causal conv over (state, new input), then SiLU
                acc = cb[d] + cw[d, k - 1] * xz[d]
                for j in range(k - 1):
                    acc += cw[d, j] * c_in[b, i, d, j] * keep
                for j in range(k - 2):
                    c_out[b, i, d, j] = c_in[b, i, d, j + 1] * keep
                if k > 1:
                    c_out[b, i, d, k - 2] = xz[d]
                xs[d] = acc / (1.0 + math.exp(-acc))
            for e in range(xw.shape[0]):
                acc = 0.0
                for d in range(nd):
                    acc += xw[e, d] * xs[d]
                dbc[e] = acc
            for d in range(nd):
                acc = db[d]
                for r in range(rank):
                    acc += dw[d, r] * dbc[r]
                dt = acc if acc > 20.0 else math.log1p(math.exp(acc))  # softplus as torch (threshold 20)
                yd = dsk[d] * xs[d]
                for n in range(ns):
                    an = -math.exp(ar[d, n]) if a_learned else np.float64(ar[d, n])
                    z = dt * an
                    em1 = math.expm1(z)
                    hn = (em1 + 1.0) * h_in[b, i, d, n] * keep + dt * _phi(z, em1) * dbc[rank + n] * xs[d]
                    h_out[b, i, d, n] = hn
                    yd += dbc[rank + ns + n] * hn
                if gmlp:
                    zg = xz[nd + d]
                    yd *= zg / (1.0 + math.exp(-zg))
                y[d] = yd
            for j in range(d_model):
                acc = 0.0
                for d in range(nd):
                    acc += ow[j, d] * y[d]
                u[j] = residual * u[j] + acc
        _dense(w1, b1, _rms_norm(u, norm_f_w, un) if normed else u, v1)
        _dense(w2, b2, v1, v2)
        for o in range(act.shape[1]):  # the head's last layer in the model's dtype, then denormalize_action
            acc = 0.0
            for j in range(d_model):
                acc += w3[o, j] * v2[j]
            act[b, o] = acc + b3[o]
            r = o % n_act
            act[b, o] = act[b, o] * act_std[o] + act_mean[o]
            if has_base:
                s = 0.0
                for j in range(obs.shape[1]):
                    s += act_base[r, j] * obs[b, j]
                act[b, o] = act[b, o] + s
            act[b, o] = max(min(act[b, o], act_hi[r]), act_lo[r])


@numba.njit(inline="always", cache=True)
def _rms_norm(x, weight, out):
    """out = x / sqrt(mean(x**2) + NORM_EPS) * weight (float64); returns out."""
    ms = 0.0
    for j in range(x.shape[0]):
        ms += x[j] * x[j]
    r = 1.0 / math.sqrt(ms / x.shape[0] + NORM_EPS)
    for j in range(x.shape[0]):
        out[j] = x[j] * r * weight[j]
    return out


@numba.njit(inline="always", cache=True)
def _dense(w, bias, x, out):
    """out = w @ x + bias, accumulated in float64."""
    for o in range(w.shape[0]):
        acc = 0.0
        for j in range(w.shape[1]):
            acc += w[o, j] * x[j]
        out[o] = acc + bias[o]
