"""Selective scan with exact zero-order-hold discretisation, as fused numba loops.

Per channel (batch b, inner channel d, state axis n), with z = delta * A:

    Abar = exp(z),   Bbar = (delta A)^-1 (exp(delta A) - 1) delta B = expm1(z) / A * B,
    (= delta phi(z) B with phi(z) = expm1(z)/z -> 1: no 0/0 as delta A -> 0 for A != 0),
    h_t = Abar_t * h_{t-1} * (1 - reset_t) + Bbar_t * x_t,   y_t = sum_n C_t[n] h_t[n].

This is the exact ZOH of the paper, not Mamba's Euler shortcut Bbar = delta * B. `reset_t`
(is_init) zeroes the carried state before step t, so one call can hold several episodes.
The forward and backward recursions are each one compiled loop over time, parallel over the
batch (numba `prange`, as many threads as torch), computing in the inputs' dtype (float32 in
training: twice the SIMD width of float64; every constant is cast to it so nothing widens).
Both evaluate expm1(delta A) in the loop with `_expm1`, a polynomial that LLVM vectorises (libm's
expm1 does not vectorise, and torch's over a materialised [B, T, N, D] product took longer than
the forward recursion itself).

The kernels also take a Mamba block's D skip and gate SiLU(z) (`block_op`, the block as one
autograd op on the CPU); `selective_scan` is the plain scan on them. `selective_scan_torch` /
`ssm_torch` are the same in plain torch ops, a chunked parallel scan: any device (a GPU),
`torch.export`.
"""

from __future__ import annotations

import os

import numba
import numpy as np
import torch
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

if not {"NUMBA_THREADING_LAYER", "NUMBA_THREADING_LAYER_PRIORITY"} & set(os.environ):
    # OpenMP first: torch's CPU build runs its ops on the same libgomp pool, so the kernels' threads and
    # torch's take turns (with numba's own workqueue threads the two pools fought over the cores: the
    # scan gained 1.06x from a second thread). workqueue where no OpenMP runtime loads.
    numba.config.THREADING_LAYER_PRIORITY = ["omp", "workqueue", "tbb"]

_SMALL_D = 0.1  # |z| below which phi'(z) uses its Taylor series (no cancellation in float32)
_FASTMATH = {"reassoc", "contract", "arcp"}  # lets LLVM vectorise the loops over d_inner; no nnan/ninf


@intrinsic
def _pow2(typingctx, kf):
    """2.0 ** kf for an integral float32/float64 kf in the normal exponent range, from its bits."""
    if kf not in (types.float32, types.float64):
        return None
    width, mantissa, bias = (32, 23, 127) if kf == types.float32 else (64, 52, 1023)

    def codegen(context, builder, sig, args):
        it = ir.IntType(width)
        k = builder.add(builder.fptosi(args[0], it), ir.Constant(it, bias))
        return builder.bitcast(builder.shl(k, ir.Constant(it, mantissa)), context.get_value_type(sig.return_type))
    return kf(kf), codegen


@numba.njit(cache=True)  # no fastmath: the range reduction's two-part ln 2 must not be reassociated
def _expm1(z):
    """expm1(z) in z's dtype, branch-free so that loops over it vectorise: z = k ln2 + r with
    |r| <= ln2 / 2, expm1(r) by its Taylor series to r^13 (the rest is below float64's rounding), and
    expm1(z) = 2^k expm1(r) + (2^k - 1). z is clamped to [-87, 88], float32's range (exp(-87) =
    2e-38, so expm1 is -1 to rounding below it); NaN stays NaN, so a diverged training still shows."""
    f = type(z)
    z = min(max(z, f(-87.0)), f(88.0))
    k = np.floor(z * f(1.4426950408889634) + f(0.5))
    r = (z - k * f(0.693145751953125)) - k * f(1.4286068203094172e-06)  # ln 2 = hi + lo, k * hi exact
    p = r * (f(1.0) + r * (f(1 / 2) + r * (f(1 / 6) + r * (f(1 / 24) + r * (f(1 / 120) + r * (f(1 / 720) + r * (
        f(1 / 5040) + r * (f(1 / 40320) + r * (f(1 / 362880) + r * (f(1 / 3628800) + r * (f(1 / 39916800) + r * (
            f(1 / 479001600) + r * f(1 / 6227020800)))))))))))))
    s = _pow2(k)
    return s * p + (s - f(1.0))


@numba.njit(inline="always", cache=True)
def _phi(z, em1):
    """phi(z) = expm1(z)/z given em1 = expm1(z), stable at z -> 0 (step kernel)."""
    return 1.0 + z * (0.5 + z * (1.0 / 6.0)) if abs(z) < 1e-3 else em1 / z


@numba.njit(parallel=True, cache=True, fastmath=_FASTMATH)
def _scan_fwd(x, delta, a, inv_a, bm, cm, h0, reset, d_skip, gate, gated, y, hs, scratch):
    """Layout with d_inner last: x, delta [B,T,D]; a = A and inv_a = 1/A [N,D]; bm, cm [B,T,N];
    h0 [B,N,D]. With em1 = expm1(delta A), Bbar x = delta phi(z) B x = em1 / A * B * x. Fills hs
    [B,T,N,D] and y = (C . h + d_skip * x) * (gate [B,T,D] when `gated`). The batch rows in
    parallel (`_scan_fwd_1`: one after another, for one thread). `scratch` [B, N + 1, D]: working
    memory given by the caller, aligned as torch aligns (memory allocated in the kernel is not, and
    the vectorised sums' order then changed from call to call)."""
    for b in numba.prange(x.shape[0]):
        _fwd_row(b, x, delta, a, inv_a, bm, cm, h0, reset, d_skip, gate, gated, y, hs, scratch[b])


@numba.njit(cache=True, fastmath=_FASTMATH)
def _scan_fwd_1(x, delta, a, inv_a, bm, cm, h0, reset, d_skip, gate, gated, y, hs, scratch):
    """`_scan_fwd` on one thread (the same numbers, half its compile time)."""
    for b in range(x.shape[0]):
        _fwd_row(b, x, delta, a, inv_a, bm, cm, h0, reset, d_skip, gate, gated, y, hs, scratch[b])


@numba.njit(inline="always", cache=True, fastmath=_FASTMATH)
def _fwd_row(b, x, delta, a, inv_a, bm, cm, h0, reset, d_skip, gate, gated, y, hs, scratch):
    """Batch row b of `_scan_fwd`; scratch [N + 1, D]."""
    _, nt, nd = x.shape
    ns = inv_a.shape[0]
    zero, one = x.dtype.type(0.0), x.dtype.type(1.0)
    h, yacc = scratch[:ns], scratch[ns]
    for n in range(ns):
        for d in range(nd):
            h[n, d] = h0[b, n, d]
    for t in range(nt):
        keep = zero if reset[b, t] else one
        for d in range(nd):
            yacc[d] = d_skip[d] * x[b, t, d]
        for n in range(ns):
            bn = bm[b, t, n]
            cn = cm[b, t, n]
            for d in range(nd):
                e = _expm1(delta[b, t, d] * a[n, d])
                hn = (e + one) * h[n, d] * keep + e * inv_a[n, d] * bn * x[b, t, d]
                h[n, d] = hn
                hs[b, t, n, d] = hn
                yacc[d] += cn * hn
        if gated:
            for d in range(nd):
                y[b, t, d] = yacc[d] * gate[b, t, d]
        else:
            for d in range(nd):
                y[b, t, d] = yacc[d]


@numba.njit(parallel=True, cache=True, fastmath=_FASTMATH)
def _scan_bwd(x, delta, a, inv_a, bm, cm, h0, reset, hs, dy, dhs, has_dhs, d_skip, gate, gated,
              dx, ddelta, da_b, db, dc, dh0, dd_b, dgate, scratch):
    """Reverse pass in the layout of `_scan_fwd`; with k = Bbar/B = em1/A:
    dk/ddelta = exp(z), dk/dA = delta^2 phi'(z), dAbar/ddelta = A exp(z), dAbar/dA = delta exp(z).
    The batch rows in parallel (`_scan_bwd_1`: one after another, for one thread); `scratch`
    [B, 2 N + 7, D] as `_scan_fwd`'s."""
    for b in numba.prange(x.shape[0]):
        _bwd_row(b, x, delta, a, inv_a, bm, cm, h0, reset, hs, dy, dhs, has_dhs, d_skip, gate, gated,
                 dx, ddelta, da_b, db, dc, dh0, dd_b, dgate, scratch[b])


@numba.njit(cache=True, fastmath=_FASTMATH)
def _scan_bwd_1(x, delta, a, inv_a, bm, cm, h0, reset, hs, dy, dhs, has_dhs, d_skip, gate, gated,
                dx, ddelta, da_b, db, dc, dh0, dd_b, dgate, scratch):
    """`_scan_bwd` on one thread (the same numbers, half its compile time)."""
    for b in range(x.shape[0]):
        _bwd_row(b, x, delta, a, inv_a, bm, cm, h0, reset, hs, dy, dhs, has_dhs, d_skip, gate, gated,
                 dx, ddelta, da_b, db, dc, dh0, dd_b, dgate, scratch[b])


@numba.njit(inline="always", cache=True, fastmath=_FASTMATH)
def _bwd_row(b, x, delta, a, inv_a, bm, cm, h0, reset, hs, dy, dhs, has_dhs, d_skip, gate, gated,
             dx, ddelta, da_b, db, dc, dh0, dd_b, dgate, scratch):
    """Batch row b of `_scan_bwd`; scratch [2 N + 7, D]. The work of a state axis n is split into
    loops over d that each store to one or two arrays: written as one loop with all seven stores,
    LLVM left it scalar (its run-time alias checks between the stores and the loads), and the
    kernel took 2-3x as long."""
    _, nt, nd = x.shape
    ns = a.shape[0]
    f = x.dtype.type
    zero, one, small = f(0.0), f(1.0), f(_SMALL_D)
    c2, c3, c8, c30, c144, c840 = f(0.5), f(1.0 / 3.0), f(1.0 / 8.0), f(1.0 / 30.0), f(1.0 / 144.0), f(1.0 / 840.0)
    g, da_acc = scratch[:ns], scratch[ns:2 * ns]  # dL/dh_t flowing back from step t + 1; dL/dA's sum
    dd_acc, gx, gdt = scratch[2 * ns], scratch[2 * ns + 1], scratch[2 * ns + 2]
    gy, ysc = scratch[2 * ns + 3], scratch[2 * ns + 4]  # dL/d(C . h + d_skip x); C . h (for the gate's gradient)
    gn, em1 = scratch[2 * ns + 5], scratch[2 * ns + 6]  # state axis n's dL/dh_t; expm1(delta A)
    for n in range(ns):
        for d in range(nd):
            g[n, d] = zero
            da_acc[n, d] = zero
    for d in range(nd):
        dd_acc[d] = zero
    for t in range(nt - 1, -1, -1):
        keep = zero if reset[b, t] else one
        prev = hs[b, t - 1] if t > 0 else h0[b]
        gx[:] = 0.0
        gdt[:] = 0.0
        ysc[:] = 0.0
        if gated:
            for d in range(nd):
                gy[d] = dy[b, t, d] * gate[b, t, d]
        else:
            for d in range(nd):
                gy[d] = dy[b, t, d]
        for n in range(ns):
            bn = bm[b, t, n]
            cn = cm[b, t, n]
            db_acc = zero
            dc_acc = zero
            hrow, grow, prow, arow, iarow, darow = hs[b, t, n], g[n], prev[n], a[n], inv_a[n], da_acc[n]
            for d in range(nd):
                gn[d] = grow[d] + cn * gy[d]
                dc_acc += hrow[d] * gy[d]
            if has_dhs:
                drow = dhs[b, t, n]
                for d in range(nd):
                    gn[d] += drow[d]
            if gated:
                for d in range(nd):
                    ysc[d] += cn * hrow[d]
            for d in range(nd):
                e = _expm1(delta[b, t, d] * arow[d])
                em1[d] = e
                db_acc += gn[d] * e * iarow[d] * x[b, t, d]
            for d in range(nd):
                gx[d] += gn[d] * em1[d] * iarow[d] * bn
            for d in range(nd):
                gdt[d] += gn[d] * (em1[d] + one) * (prow[d] * keep * arow[d] + bn * x[b, t, d])
            # dk/dA = delta^2 phi'(z): its series near z = 0, else (delta exp(z) - k) / A with 1/A given
            # (a divide here took the whole kernel to twice the time)
            for d in range(nd):
                dt = delta[b, t, d]
                e = em1[d]
                ea = e + one
                ia = iarow[d]
                zz = dt * arow[d]
                series = dt * dt * (c2 + zz * (c3 + zz * (c8 + zz * (c30 + zz * (c144 + zz * c840)))))
                dk = series if abs(zz) < small else (dt * ea - e * ia) * ia
                darow[d] += gn[d] * (prow[d] * keep * dt * ea + dk * bn * x[b, t, d])
            for d in range(nd):
                grow[d] = gn[d] * (em1[d] + one) * keep
            db[b, t, n] = db_acc
            dc[b, t, n] = dc_acc
        for d in range(nd):
            xv = x[b, t, d]
            dx[b, t, d] = gx[d] + gy[d] * d_skip[d]
            dd_acc[d] += gy[d] * xv
            ddelta[b, t, d] = gdt[d]
        if gated:
            for d in range(nd):
                dgate[b, t, d] = dy[b, t, d] * (ysc[d] + d_skip[d] * x[b, t, d])
    for n in range(ns):
        for d in range(nd):
            dh0[b, n, d] = g[n, d]
            da_b[b, n, d] = da_acc[n, d]
    for d in range(nd):
        dd_b[b, d] = dd_acc[d]


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


_POOL_STARTED = []  # numba's thread pool has started in this process (and torch's thread count was kept)


def _use_torch_threads() -> bool:
    """numba's threads as torch's; True when that is more than one (the parallel kernels).

    numba starts its pool on first use, and with the OpenMP layer (torch's libgomp) that sets
    OpenMP's thread count to numba's maximum: torch's count (`train.num_threads`) is set back."""
    n = torch.get_num_threads()
    if not _POOL_STARTED:
        numba.get_num_threads()  # starts the pool
        torch.set_num_threads(n)
        _POOL_STARTED.append(True)
    k = max(1, min(n, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(k)
    return k > 1


class _SelectiveScan(torch.autograd.Function):
    """The plain scan (`selective_scan`) on the kernels: tensors in their layout (d_inner last), A
    [N, D], h0 [B, N, D], hs [B, T, N, D]; no D skip, no gate. (A Mamba block's SSM, with softplus,
    D skip and gate, runs on the same kernels inside `block_op._MambaBlockOp`.)"""

    @staticmethod
    def forward(ctx, x, delta, a, bm, cm, h0, reset):
        scan = _scan_fwd if _use_torch_threads() else _scan_fwd_1
        nb, nt, nd = x.shape
        y = x.new_empty(nb, nt, nd)
        hs = x.new_empty(nb, nt, a.shape[0], nd)
        a_c = a.detach().contiguous()
        inv_a = 1.0 / a_c
        no_skip, no_gate = x.new_zeros(nd), x.new_zeros(1, 1, 1)
        scan(_np(x), _np(delta), a_c.numpy(), _np(inv_a), _np(bm), _np(cm), _np(h0), _np(reset), no_skip.numpy(),
             no_gate.numpy(), False, y.numpy(), hs.numpy(), x.new_empty(nb, a.shape[0] + 1, nd).numpy())
        ctx.save_for_backward(x, delta, a_c, inv_a, bm, cm, h0, reset, hs, no_skip, no_gate)
        ctx.set_materialize_grads(False)
        return y, hs

    @staticmethod
    def backward(ctx, dy, dhs):
        scan = _scan_bwd if _use_torch_threads() else _scan_bwd_1
        x, delta, a, inv_a, bm, cm, h0, reset, hs, no_skip, no_gate = ctx.saved_tensors
        if dy is None:
            dy = torch.zeros_like(x)
        has_dhs = dhs is not None
        dhs_np = _np(dhs) if has_dhs else np.zeros((1, 1, 1, 1), dtype=_np(x).dtype)
        dx, ddelta = torch.empty_like(x), torch.empty_like(x)
        db, dc = torch.empty_like(bm), torch.empty_like(cm)
        dh0 = torch.empty_like(h0)
        da_b = x.new_empty(x.shape[0], *a.shape)
        dd_b = x.new_empty(x.shape[0], x.shape[2])
        scan(_np(x), _np(delta), _np(a), _np(inv_a), _np(bm), _np(cm), _np(h0), _np(reset), _np(hs), _np(dy),
             dhs_np, has_dhs, no_skip.numpy(), no_gate.numpy(), False, dx.numpy(), ddelta.numpy(), da_b.numpy(),
             db.numpy(), dc.numpy(), dh0.numpy(), dd_b.numpy(), no_gate.numpy(),
             x.new_empty(x.shape[0], 2 * a.shape[0] + 7, x.shape[2]).numpy())
        return dx, ddelta, da_b.sum(0), db, dc, dh0, None


def _check_shapes(x, delta, A, B, C):
    nb, nt, nd = x.shape
    if A.shape[0] != nd or B.shape != (nb, nt, A.shape[1]) or C.shape != B.shape or delta.shape != x.shape:
        raise ValueError(f"selective_scan shapes disagree: x {tuple(x.shape)}, delta {tuple(delta.shape)}, "
                         f"A {tuple(A.shape)}, B {tuple(B.shape)}, C {tuple(C.shape)}")
    if x.device.type != "cpu":
        raise RuntimeError(f"selective_scan (numba) runs on the CPU only, got tensors on {x.device}; use selective_scan_torch")
    if bool((A == 0).any()):
        raise ValueError("selective_scan needs A != 0 (Bbar = expm1(delta A) / A * B)")


def selective_scan(x, delta, A, B, C, h0=None, reset=None):
    """Run the ZOH selective scan.

    Args:
        x: [batch, T, d_inner] SSM input u.
        delta: [batch, T, d_inner] step size (already softplus'ed, > 0).
        A: [d_inner, d_state] diagonal state matrix (negative entries; none may be 0).
        B, C: [batch, T, d_state] input-dependent input and output vectors.
        h0: [batch, d_inner, d_state] state before t = 0 (None = zeros).
        reset: [batch, T] bool, True zeroes the state before that step (None = no reset).

    Returns:
        y [batch, T, d_inner] (y_t = C_t . h_t, without the D skip) and the state trace
        hs [batch, T, d_inner, d_state] (h_t after step t). Differentiable in every tensor
        argument except `reset`.
    """
    _check_shapes(x, delta, A, B, C)
    nb, nt, nd = x.shape
    h0 = x.new_zeros(nb, nd, A.shape[1]) if h0 is None else h0
    reset = torch.zeros(nb, nt, dtype=torch.bool) if reset is None else reset
    y, hs = _SelectiveScan.apply(x, delta, A.T, B, C, h0.transpose(1, 2), reset.to(torch.bool))
    return y, hs.transpose(2, 3)


def ssm_torch(x, dt, A, B, C, h0, reset, d_skip, z=None):
    """The SSM of a Mamba block in torch ops: y = (scan(x, softplus(dt)) + d_skip * x) * SiLU(z) (no
    gate when z is None) with the chunked `selective_scan_torch`, and the state trace; arguments as
    `selective_scan`'s, `dt` before the softplus, d_skip [d_inner], z [batch, T, d_inner]. Any
    device, `torch.export`; on the CPU the block runs as one numba op (`block_op`) instead."""
    y, hs = selective_scan_torch(x, torch.nn.functional.softplus(dt), A, B, C, h0, reset)
    y = y + d_skip * x
    return (y * torch.nn.functional.silu(z) if z is not None else y), hs


SCAN_CHUNK = 16  # steps per chunk of the torch scan: a [chunk, chunk] decay matrix per channel, T / chunk serial steps


def selective_scan_torch(x, delta, A, B, C, h0=None, reset=None, chunk: int = SCAN_CHUNK):
    """`selective_scan` in plain torch ops (any device, autograd, `torch.export`): a chunked
    parallel scan. Same arguments and returns; the same numbers up to rounding.

    Within a chunk of `chunk` steps h_t = sum_s exp(Z_t - Z_s) Bbar_s x_s over the steps s <= t of
    t's episode (Z = cumsum of delta A; no reset in (s, t]), plus exp(Z_t) times the state carried
    in from the chunk before where no reset came since the chunk's start: exponents <= 0, so
    nothing overflows however negative A is. The chunks run one after another (T / chunk steps).
    """
    nb, nt, nd = x.shape
    ns = A.shape[1]
    if h0 is None:
        h0 = x.new_zeros(nb, nd, ns)
    if reset is None:
        reset = torch.zeros(nb, nt, dtype=torch.bool, device=x.device)
    size = max(1, min(int(chunk), nt))
    pad = (-nt) % size  # padded steps: delta = 0 and x = 0 (h unchanged), after the last real one
    if pad:
        x, delta, B = (torch.nn.functional.pad(v, (0, 0, 0, pad)) for v in (x, delta, B))
        reset = torch.nn.functional.pad(reset, (0, pad))
    nc = (nt + pad) // size
    z = delta[..., None] * A  # [B, T', D, N], <= 0
    bx = torch.expm1(z) / A * B[:, :, None, :] * x[..., None]  # Bbar x (exact ZOH)
    z, bx = z.reshape(nb, nc, size, nd, ns), bx.reshape(nb, nc, size, nd, ns)
    cum = z.cumsum(2)  # Z_t within the chunk
    seg = reset.reshape(nb, nc, size).long().cumsum(2)  # resets in the chunk up to t
    causal = torch.ones(size, size, dtype=torch.bool, device=x.device).tril()
    same = causal & (seg[..., :, None] == seg[..., None, :])  # [B, nc, t, s]: s reaches t
    decay = (cum[:, :, :, None] - cum[:, :, None, :]).masked_fill(~same[..., None, None], -torch.inf).exp()
    local = torch.einsum("bctsdn,bcsdn->bctdn", decay, bx)  # the chunk's own inputs
    carry = cum.exp() * (seg == 0).to(x.dtype)[..., None, None]  # weight of the state entering the chunk
    h, parts = h0, []
    for c in range(nc):
        hc = local[:, c] + carry[:, c] * h[:, None]
        parts.append(hc)
        h = hc[:, -1]
    hs = torch.cat(parts, 1)[:, :nt]
    return (hs * C[:, :, None, :]).sum(-1), hs
