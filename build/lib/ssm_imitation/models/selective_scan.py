"""Selective scan with exact zero-order-hold discretisation, as fused numba loops.

Per channel (batch b, inner channel d, state axis n), with z = delta * A:

    Abar = exp(z),   Bbar = (delta A)^-1 (exp(delta A) - 1) delta B = delta * phi(z) * B,
    phi(z) = expm1(z) / z  (-> 1 as z -> 0, evaluated by its series there),
    h_t = Abar_t * h_{t-1} * (1 - reset_t) + Bbar_t * x_t,   y_t = sum_n C_t[n] h_t[n].

This is the exact ZOH of the paper, not Mamba's Euler shortcut Bbar = delta * B. `reset_t`
(is_init) zeroes the carried state before step t, so one call can hold several episodes.
expm1(delta A) is evaluated by torch (SIMD); the forward and backward recursions are each one
compiled loop over time without transcendental functions, parallel over the batch (numba
`prange`, as many threads as torch), accumulating in float64.
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
import torch

if "NUMBA_THREADING_LAYER" not in os.environ:  # workqueue threads sleep when idle; OpenMP's spin
    numba.config.THREADING_LAYER = "workqueue"

_SMALL = 1e-3  # |z| below which phi = expm1(z)/z uses its Taylor series
_SMALL_D = 0.1  # |z| below which phi'(z) uses its Taylor series (no cancellation in float32)


@numba.njit(inline="always", cache=True)
def _phi(z, em1):
    """phi(z) = expm1(z)/z given em1 = expm1(z), stable at z -> 0."""
    return 1.0 + z * (0.5 + z * (1.0 / 6.0)) if abs(z) < _SMALL else em1 / z


@numba.njit(inline="always", cache=True)
def _dphi(z, em1):
    """phi'(z) = (z e^z - expm1(z)) / z^2 given em1 = expm1(z)."""
    if abs(z) < _SMALL_D:
        return 0.5 + z * (1.0 / 3.0 + z * (1.0 / 8.0 + z * (1.0 / 30.0 + z * (1.0 / 144.0 + z * (1.0 / 840.0)))))
    return (z * (em1 + 1.0) - em1) / (z * z)


@numba.njit(parallel=True, cache=True)
def _scan_fwd(x, delta, A, Bm, Cm, h0, reset, em1, y, hs):
    """em1 = expm1(delta A) [B, T, d_inner, d_state] (vectorised by torch); fills y and hs."""
    nb, nt, nd = x.shape
    nn_ = A.shape[1]
    for b in numba.prange(nb):
        h = h0[b].copy()
        for t in range(nt):
            keep = 0.0 if reset[b, t] else 1.0
            for d in range(nd):
                dt = delta[b, t, d]
                dtx = dt * x[b, t, d]
                acc = 0.0
                for n in range(nn_):
                    z = dt * A[d, n]
                    e = em1[b, t, d, n]
                    hn = (e + 1.0) * h[d, n] * keep + dtx * _phi(z, e) * Bm[b, t, n]
                    h[d, n] = hn
                    hs[b, t, d, n] = hn
                    acc += Cm[b, t, n] * hn
                y[b, t, d] = acc


@numba.njit(parallel=True, cache=True)
def _scan_bwd(x, delta, A, Bm, Cm, h0, reset, em1, hs, dy, dhs, has_dhs, dx, ddelta, dA_b, dB, dC, dh0):
    nb, nt, nd = x.shape
    nn_ = A.shape[1]
    for b in numba.prange(nb):
        g = np.zeros((nd, nn_))  # dL/dh_t flowing back from step t + 1
        dAacc = np.zeros((nd, nn_))
        dBacc = np.zeros(nn_)
        dCacc = np.zeros(nn_)
        for t in range(nt - 1, -1, -1):
            keep = 0.0 if reset[b, t] else 1.0
            dBacc[:] = 0.0
            dCacc[:] = 0.0
            for d in range(nd):
                dt = delta[b, t, d]
                xv = x[b, t, d]
                dyv = dy[b, t, d]
                gx = 0.0
                gdt = 0.0
                for n in range(nn_):
                    a = A[d, n]
                    bv = Bm[b, t, n]
                    hn = hs[b, t, d, n]
                    hp = (hs[b, t - 1, d, n] if t > 0 else h0[b, d, n]) * keep
                    gn = g[d, n] + Cm[b, t, n] * dyv
                    if has_dhs:
                        gn += dhs[b, t, d, n]
                    dCacc[n] += hn * dyv
                    z = dt * a
                    e = em1[b, t, d, n]
                    ea = e + 1.0
                    k = dt * _phi(z, e)  # Bbar / B; dk/ddt = exp(z), dk/dA = dt^2 phi'(z)
                    gx += gn * k * bv
                    dBacc[n] += gn * k * xv
                    gdt += gn * (hp * ea * a + ea * bv * xv)
                    dAacc[d, n] += gn * (hp * ea * dt + dt * dt * _dphi(z, e) * bv * xv)
                    g[d, n] = gn * ea * keep
                dx[b, t, d] = gx
                ddelta[b, t, d] = gdt
            for n in range(nn_):
                dB[b, t, n] = dBacc[n]
                dC[b, t, n] = dCacc[n]
        for d in range(nd):
            for n in range(nn_):
                dh0[b, d, n] = g[d, n]
                dA_b[b, d, n] = dAacc[d, n]


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


def _use_torch_threads() -> None:
    numba.set_num_threads(max(1, min(torch.get_num_threads(), numba.config.NUMBA_NUM_THREADS)))


class _SelectiveScan(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, delta, A, Bm, Cm, h0, reset):
        _use_torch_threads()
        nb, nt, nd = x.shape
        y = x.new_empty(nb, nt, nd)
        hs = x.new_empty(nb, nt, nd, A.shape[1])
        em1 = torch.expm1(delta.detach()[..., None] * A.detach())  # vectorised (SIMD) by torch
        _scan_fwd(_np(x), _np(delta), _np(A), _np(Bm), _np(Cm), _np(h0), _np(reset), em1.numpy(), y.numpy(), hs.numpy())
        ctx.save_for_backward(x, delta, A, Bm, Cm, h0, reset, em1, hs)
        ctx.set_materialize_grads(False)
        return y, hs

    @staticmethod
    def backward(ctx, dy, dhs):
        _use_torch_threads()
        x, delta, A, Bm, Cm, h0, reset, em1, hs = ctx.saved_tensors
        if dy is None:
            dy = torch.zeros_like(x)
        has_dhs = dhs is not None
        dhs_np = _np(dhs) if has_dhs else np.zeros((1, 1, 1, 1), dtype=_np(x).dtype)
        dx, ddelta = torch.empty_like(x), torch.empty_like(delta)
        dB, dC = torch.empty_like(Bm), torch.empty_like(Cm)
        dh0 = torch.empty_like(h0)
        dA_b = x.new_empty(x.shape[0], *A.shape)
        _scan_bwd(_np(x), _np(delta), _np(A), _np(Bm), _np(Cm), _np(h0), _np(reset), em1.numpy(), _np(hs), _np(dy), dhs_np,
                  has_dhs, dx.numpy(), ddelta.numpy(), dA_b.numpy(), dB.numpy(), dC.numpy(), dh0.numpy())
        return dx, ddelta, dA_b.sum(0), dB, dC, dh0, None


def selective_scan(x, delta, A, B, C, h0=None, reset=None):
    """Run the ZOH selective scan.

    Args:
        x: [batch, T, d_inner] SSM input u.
        delta: [batch, T, d_inner] step size (already softplus'ed, > 0).
        A: [d_inner, d_state] diagonal state matrix (negative entries).
        B, C: [batch, T, d_state] input-dependent input and output vectors.
        h0: [batch, d_inner, d_state] state before t = 0 (None = zeros).
        reset: [batch, T] bool, True zeroes the state before that step (None = no reset).

    Returns:
        y [batch, T, d_inner] (y_t = C_t . h_t, without the D skip) and the state trace
        hs [batch, T, d_inner, d_state] (h_t after step t). Differentiable in every tensor
        argument except `reset`.
    """
    nb, nt, nd = x.shape
    if A.shape[0] != nd or B.shape != (nb, nt, A.shape[1]) or C.shape != B.shape or delta.shape != x.shape:
        raise ValueError(f"selective_scan shapes disagree: x {tuple(x.shape)}, delta {tuple(delta.shape)}, "
                         f"A {tuple(A.shape)}, B {tuple(B.shape)}, C {tuple(C.shape)}")
    if h0 is None:
        h0 = x.new_zeros(nb, nd, A.shape[1])
    if reset is None:
        reset = torch.zeros(nb, nt, dtype=torch.bool)
    return _SelectiveScan.apply(x, delta, A, B, C, h0, reset.to(torch.bool))
