"""A Mamba block on the CPU as one autograd op: the training path of `MambaBlock` with the numba scan.

The block (see `ssm_imitation.models.mamba`) is a dozen small torch ops and as many backward
nodes; at the paper's sizes (a window of 20 steps, a batch of 6, d_inner 32-64) each costs more
in dispatch and autograd bookkeeping than in arithmetic. Here the forward and the backward are
each written out by hand in one `torch.autograd.Function`: the projections as plain matrix
products (torch's, without autograd inside), the causal conv and the selective scan as numba
loops (`_conv_fwd` / `_conv_bwd`, and the scan kernels of `selective_scan`), softplus and SiLU in
torch. The numbers are those of the torch-op block up to float rounding (the sums in another
order); `tests/test_device.py` holds the two paths to each other, values and gradients.
"""

from __future__ import annotations

import numba
import numpy as np
import torch
import torch.nn.functional as F

from ssm_imitation.models.selective_scan import (_FASTMATH, _np, _scan_bwd, _scan_bwd_1, _scan_fwd, _scan_fwd_1,
                                                 _use_torch_threads)


@numba.njit(cache=True, fastmath=_FASTMATH)
def _conv_fwd(x, conv0, reset, w, bias, c, state):
    """Causal depthwise conv of x [B, T, C] with the inputs before t = 0 in conv0 [B, K-1, C] (step
    -(K-1) first), taps w [K, C] (tap K-1 on the current step) and bias [C]: the pre-activation c
    [B, T, C] and the conv state after each step, state [B, T, K-1, C] (the inputs of steps
    t-K+2..t). An input from before the last reset at or before t counts as zero (is_init resets
    the conv as it does the scan)."""
    nb, nt, nc = x.shape
    k = w.shape[0]
    zero = x.dtype.type(0.0)
    for b in range(nb):
        seg = -k  # the last reset at or before t; -k: none in this call
        for t in range(nt):
            if reset[b, t]:
                seg = t
            for d in range(nc):
                c[b, t, d] = bias[d]
            for j in range(k):
                i = t - (k - 1) + j  # the step that tap j reads
                if i < seg:
                    if j > 0:
                        for d in range(nc):
                            state[b, t, j - 1, d] = zero
                    continue
                src = x[b, i] if i >= 0 else conv0[b, i + k - 1]
                for d in range(nc):
                    c[b, t, d] += src[d] * w[j, d]
                if j > 0:
                    for d in range(nc):
                        state[b, t, j - 1, d] = src[d]


@numba.njit(cache=True, fastmath=_FASTMATH)
def _conv_bwd(dc, x, conv0, reset, w, dstate, has_dstate, dx, dconv0, dw, dbias):
    """The reverse of `_conv_fwd`: from dc [B, T, C] (dL/d pre-activation) and dstate [B, T, K-1, C]
    (dL/d state, when `has_dstate`), fills dx [B, T, C], dconv0 [B, K-1, C], dw [K, C], dbias [C]."""
    nb, nt, nc = x.shape
    k = w.shape[0]
    zero = x.dtype.type(0.0)
    dx[:] = zero
    dconv0[:] = zero
    dw[:] = zero
    dbias[:] = zero
    for b in range(nb):
        seg = -k
        for t in range(nt):
            if reset[b, t]:
                seg = t
            g = dc[b, t]
            for d in range(nc):
                dbias[d] += g[d]
            for j in range(k):
                i = t - (k - 1) + j
                if i < seg:
                    continue
                src = x[b, i] if i >= 0 else conv0[b, i + k - 1]
                dst = dx[b, i] if i >= 0 else dconv0[b, i + k - 1]
                for d in range(nc):
                    dw[j, d] += g[d] * src[d]
                for d in range(nc):
                    dst[d] += g[d] * w[j, d]
                if has_dstate and j > 0:
                    for d in range(nc):
                        dst[d] += dstate[b, t, j - 1, d]


class _MambaBlockOp(torch.autograd.Function):
    """u [B, T, d_model] -> (the block's output [B, T, d_model], the h trace [B, T, d_inner, d_state],
    the conv state trace [B, T, d_inner, K-1]); the arguments as `mamba_block_numba`'s."""

    @staticmethod
    def forward(ctx, u, reset, h0, conv0, w_in, conv_w, conv_b, w_x, w_dt, b_dt, a, d_skip, w_out, gmlp):
        nb, nt, dm = u.shape
        di, ns, k = a.shape[0], a.shape[1], conv_w.shape[-1]
        rank = w_dt.shape[1]
        u2 = u.reshape(nb * nt, dm)
        xz = u2 @ w_in.T
        xr = xz[:, :di].contiguous().view(nb, nt, di)
        z = xz[:, di:].view(nb, nt, di) if gmlp else None
        w = conv_w[:, 0, :].t().contiguous()  # [K, C]
        conv0_t = conv0.transpose(1, 2).contiguous()  # [B, K-1, C]
        reset = reset.contiguous()  # (saved so: the backward's kernels take it as it is)
        reset_np = reset.numpy()
        c = u.new_empty(nb, nt, di)
        state = u.new_empty(nb, nt, k - 1, di)
        _conv_fwd(xr.numpy(), conv0_t.numpy(), reset_np, w.numpy(), _np(conv_b), c.numpy(), state.numpy())
        xs = F.silu(c)
        dbc = xs.view(nb * nt, di) @ w_x.T
        dtr = dbc[:, :rank]
        bm = dbc[:, rank:rank + ns].contiguous().view(nb, nt, ns)
        cm = dbc[:, rank + ns:].contiguous().view(nb, nt, ns)
        dtp = torch.addmm(b_dt, dtr, w_dt.T).view(nb, nt, di)
        delta = F.softplus(dtp)
        a_k = a.t().contiguous()  # the scan kernels' layout: [N, D], h [B, N, D], hs [B, T, N, D]
        inv_a = 1.0 / a_k
        h0_k = h0.transpose(1, 2).contiguous()
        gate = F.silu(z) if gmlp else u.new_zeros(1, 1, 1)
        y = u.new_empty(nb, nt, di)
        hs = u.new_empty(nb, nt, ns, di)
        scan = _scan_fwd if _use_torch_threads() else _scan_fwd_1
        scan(xs.numpy(), delta.numpy(), a_k.numpy(), inv_a.numpy(), bm.numpy(), cm.numpy(), h0_k.numpy(),
             reset_np, _np(d_skip), _np(gate), gmlp, y.numpy(), hs.numpy(), u.new_empty(nb, ns + 1, di).numpy())
        out = (y.view(nb * nt, di) @ w_out.T).view(nb, nt, dm)
        ctx.save_for_backward(u2, xr, z, conv0_t, reset, w, c, xs, dtr, bm, cm, dtp, delta, a_k, inv_a, h0_k, gate,
                              y, hs, w_in, w_x, w_dt, d_skip, w_out)
        ctx.gmlp = gmlp
        ctx.set_materialize_grads(False)
        return out, hs.transpose(2, 3), state.transpose(2, 3)

    @staticmethod
    def backward(ctx, dout, dhs, dstate):
        (u2, xr, z, conv0_t, reset, w, c, xs, dtr, bm, cm, dtp, delta, a_k, inv_a, h0_k, gate, y, hs, w_in, w_x,
         w_dt, d_skip, w_out) = ctx.saved_tensors
        gmlp = ctx.gmlp
        nb, nt, di = xs.shape
        ns, dm = a_k.shape[0], u2.shape[1]
        if dout is None:
            dout = u2.new_zeros(nb, nt, dm)
        dout2 = dout.reshape(nb * nt, dm)
        d_w_out = dout2.T @ y.view(nb * nt, di)
        dy = (dout2 @ w_out).view(nb, nt, di)
        has_dhs = dhs is not None
        dhs_k = dhs.transpose(2, 3).contiguous().numpy() if has_dhs else np.zeros((1, 1, 1, 1), xs.numpy().dtype)
        dxs, ddelta = torch.empty_like(xs), torch.empty_like(xs)
        dbm, dcm = torch.empty_like(bm), torch.empty_like(cm)
        dh0_k = torch.empty_like(h0_k)
        da_b = xs.new_empty(nb, ns, di)
        dd_b = xs.new_empty(nb, di)
        dgate = torch.empty_like(xs) if gmlp else xs.new_empty(1, 1, 1)
        scan = _scan_bwd if _use_torch_threads() else _scan_bwd_1
        reset_np = reset.numpy()
        scan(xs.numpy(), delta.numpy(), a_k.numpy(), inv_a.numpy(), bm.numpy(), cm.numpy(), h0_k.numpy(), reset_np,
             hs.numpy(), dy.numpy(), dhs_k, has_dhs, _np(d_skip), gate.numpy(), gmlp, dxs.numpy(), ddelta.numpy(),
             da_b.numpy(), dbm.numpy(), dcm.numpy(), dh0_k.numpy(), dd_b.numpy(), dgate.numpy(),
             xs.new_empty(nb, 2 * ns + 7, di).numpy())
        ddtp = torch.ops.aten.softplus_backward(ddelta, dtp, 1.0, 20.0).view(nb * nt, di)
        d_w_dt = ddtp.T @ dtr
        d_b_dt = ddtp.sum(0)
        ddbc = torch.cat([ddtp @ w_dt, dbm.view(nb * nt, ns), dcm.view(nb * nt, ns)], dim=1)
        d_w_x = ddbc.T @ xs.view(nb * nt, di)
        dxs = dxs.view(nb * nt, di) + ddbc @ w_x
        dc = torch.ops.aten.silu_backward(dxs.view(nb, nt, di), c)
        dxr, dconv0_t = torch.empty_like(xr), torch.empty_like(conv0_t)
        d_w, d_conv_b = torch.empty_like(w), xs.new_empty(di)
        has_dstate = dstate is not None
        dstate_k = (dstate.transpose(2, 3).contiguous().numpy() if has_dstate
                    else np.zeros((1, 1, 1, 1), xs.numpy().dtype))
        _conv_bwd(dc.numpy(), xr.numpy(), conv0_t.numpy(), reset_np, w.numpy(), dstate_k, has_dstate, dxr.numpy(),
                  dconv0_t.numpy(), d_w.numpy(), d_conv_b.numpy())
        dxz = dxr.view(nb * nt, di)
        if gmlp:
            dxz = torch.cat([dxz, torch.ops.aten.silu_backward(dgate, z).view(nb * nt, di)], dim=1)
        d_w_in = dxz.T @ u2
        du = (dxz @ w_in).view(nb, nt, dm)
        return (du, None, dh0_k.transpose(1, 2), dconv0_t.transpose(1, 2), d_w_in, d_w.t()[:, None, :], d_conv_b,
                d_w_x, d_w_dt, d_b_dt, da_b.sum(0).t(), dd_b.sum(0), d_w_out, None)


def mamba_block_numba(block, u, reset, h0, conv0):
    """The branch of `MambaBlock.forward` (out_proj of the SSM, without the residual) with the numba
    scan as one autograd op: u [B, T, d_model] (what the block's in_proj sees), reset [B, T] bool,
    h0 [B, d_inner, d_state], conv0 [B, d_inner, K-1] -> (branch output, h trace, conv state trace)."""
    return _MambaBlockOp.apply(u, reset.to(torch.bool), h0, conv0, block.in_proj.weight, block.conv1d.weight,
                               block.conv1d.bias, block.x_proj.weight, block.dt_proj.weight, block.dt_proj.bias,
                               block.A, block.D, block.out_proj.weight, block.gmlp)
