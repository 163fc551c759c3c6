"""The Mamba block's causal depthwise convolution as one numba loop forward and one backward (CPU).

Per batch row b, step t, channel c, with the K - 1 carried inputs before the row's first step:

    y[b, t, c] = bias[c] + sum_j w[c, j] * ext[b, t + j, c]     (ext = [carried inputs, x], [B, K-1+T, C])

where tap j reads the input of step s = t - K + 1 + j, and a tap whose step lies before the last
episode start at or before t (`reset`) reads nothing: no input crosses an episode boundary. The
torch path (`MambaBlock._conv`'s shifted multiply-adds) computes the same numbers; this op runs the
four taps, their masks and their gradients in two passes instead of a dozen tensor ops.
"""

from __future__ import annotations

import numba
import torch

from ssm_imitation.models.selective_scan import _FASTMATH, _np, _use_torch_threads


@numba.njit(parallel=True, cache=True, fastmath=_FASTMATH)
def _conv_fwd(ext, w_t, bias, reset, y):
    """ext [B, K-1+T, C]; w_t [K, C] (the weights transposed); bias [C]; reset [B, T]; fills y [B, T, C]."""
    nb, nt, nc = y.shape
    k = w_t.shape[0]
    for b in numba.prange(nb):
        seg = -k  # step of the last episode start so far (none: every carried input counts)
        for t in range(nt):
            if reset[b, t]:
                seg = t
            for c in range(nc):
                y[b, t, c] = bias[c]
            for j in range(k):
                if t - k + 1 + j >= seg:
                    for c in range(nc):
                        y[b, t, c] += w_t[j, c] * ext[b, t + j, c]


@numba.njit(parallel=True, cache=True, fastmath=_FASTMATH)
def _conv_bwd(ext, w_t, reset, dy, dext, dw_b, dbias_b):
    """Gradients of `_conv_fwd`: dext [B, K-1+T, C] (zeroed by the caller), and per batch row
    dw_b [B, K, C] and dbias_b [B, C] (summed over rows by the caller)."""
    nb, nt, nc = dy.shape
    k = w_t.shape[0]
    for b in numba.prange(nb):
        for j in range(k):
            for c in range(nc):
                dw_b[b, j, c] = 0.0
        for c in range(nc):
            dbias_b[b, c] = 0.0
        seg = -k
        for t in range(nt):
            if reset[b, t]:
                seg = t
            for c in range(nc):
                dbias_b[b, c] += dy[b, t, c]
            for j in range(k):
                if t - k + 1 + j >= seg:
                    for c in range(nc):
                        g = dy[b, t, c]
                        dext[b, t + j, c] += w_t[j, c] * g
                        dw_b[b, j, c] += ext[b, t + j, c] * g


class _CausalConv(torch.autograd.Function):
    @staticmethod
    def forward(ctx, ext, weight, bias, reset):
        _use_torch_threads()
        nb, n_ext, nc = ext.shape
        k = weight.shape[1]
        y = ext.new_empty(nb, n_ext - k + 1, nc)
        w_t = weight.detach().t().contiguous()
        _conv_fwd(_np(ext), w_t.numpy(), _np(bias), _np(reset), y.numpy())
        ctx.save_for_backward(ext, w_t, reset)
        return y

    @staticmethod
    def backward(ctx, dy):
        _use_torch_threads()
        ext, w_t, reset = ctx.saved_tensors
        nb, _, nc = ext.shape
        k = w_t.shape[0]
        dext = torch.zeros_like(ext)
        dw_b = ext.new_empty(nb, k, nc)
        dbias_b = ext.new_empty(nb, nc)
        _conv_bwd(_np(ext), w_t.numpy(), _np(reset), _np(dy), dext.numpy(), dw_b.numpy(), dbias_b.numpy())
        return dext, dw_b.sum(0).t(), dbias_b.sum(0), None


def causal_conv(ext: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor, reset: torch.Tensor) -> torch.Tensor:
    """y [B, T, C] from ext [B, K-1+T, C] (the K - 1 carried inputs, then x), weight [C, K] (tap j
    multiplies the input of step t - K + 1 + j), bias [C] and reset [B, T] (bool, an episode starts
    at that step). Differentiable in ext, weight and bias; CPU tensors."""
    if ext.device.type != "cpu":
        raise RuntimeError(f"causal_conv (numba) runs on the CPU only, got tensors on {ext.device}")
    return _CausalConv.apply(ext, weight, bias, reset.to(torch.bool))
