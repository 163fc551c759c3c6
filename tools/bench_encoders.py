"""Encoder speed against the pure-PyTorch `mambapy` reference, in one process, on 1 and 2 threads.

    python tools/bench_encoders.py [--repeats 5] [--threads 1 2]

Rows (each the median of `--repeats` timed repeats; ratio = reference time / ours):
- scan: selective scan forward + backward, x, delta, A, B, C for d_inner 32, d_state 4, B = 18,
  T = 200 and 600. Reference: mambapy's `pscan` on the same ZOH-discretised inputs (its output
  and input gradients are checked equal to ours), and mambapy's own `selective_scan` (Euler B).
- block: one Mamba block with the gated MLP, forward + backward, u [18, T, 16], against
  mambapy's `MambaBlock` of the same sizes.
- step: one control step at batch 1 (no autograd): our encoder's `Mamba.step` (input linear,
  block, 3 output layers) and its TensorDict call, against mambapy's `Mamba.step` (one layer).
- transformer step: the TensorDict call with a full context of 20, 200, 600 rows (O(context))
  beside the Mamba TensorDict call (O(1)).
Needs the `bench` extra (mambapy).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from mambapy.mamba import Mamba as RefMamba
from mambapy.mamba import MambaBlock as RefBlock
from mambapy.mamba import MambaConfig
from mambapy.pscan import pscan
from tensordict import TensorDict

from ssm_imitation.keys import IS_INIT, MAMBA_CONV, MAMBA_SSM, OBSERVATION, TRANSFORMER_CONTEXT, TRANSFORMER_FILL
from ssm_imitation.models import Mamba, Transformer
from ssm_imitation.models.mamba import MambaBlock
from ssm_imitation.models.selective_scan import selective_scan

D_INNER, D_STATE, BATCH = 32, 4, 18


def compare(ref_fn, our_fn, repeats: int, min_s: float = 0.1) -> tuple[float, float, float, float]:
    """Wall seconds per call of the reference and of ours, and the ratios ref/ours (wall, CPU).

    The two are timed in alternation, `repeats` pairs of at least `min_s` each, so that load
    from other processes falls on both alike; each figure is the median over the pairs. The CPU
    ratio (process CPU time) is the one to trust on a loaded machine for single-thread rows.
    """
    def per_call(fn, n):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            fn()
        return (time.perf_counter() - w0) / n, (time.process_time() - c0) / n

    for fn in (ref_fn, our_fn):  # warm up (numba cache load, allocator) before calibrating
        per_call(fn, 3)
    counts = [max(1, int(min_s / max(per_call(fn, 3)[0], 1e-7))) for fn in (ref_fn, our_fn)]
    pairs = [(per_call(ref_fn, counts[0]), per_call(our_fn, counts[1])) for _ in range(repeats)]
    return (statistics.median(r[0] for r, _ in pairs), statistics.median(o[0] for _, o in pairs),
            statistics.median(r[0] / o[0] for r, o in pairs), statistics.median(r[1] / o[1] for r, o in pairs))


def scan_inputs(t: int, dtype=torch.float32):
    g = torch.Generator().manual_seed(0)
    x = torch.randn(BATCH, t, D_INNER, generator=g)
    delta = torch.nn.functional.softplus(torch.randn(BATCH, t, D_INNER, generator=g) - 2.0)
    a = -torch.exp(torch.randn(D_INNER, D_STATE, generator=g))
    b, c = torch.randn(BATCH, t, D_STATE, generator=g), torch.randn(BATCH, t, D_STATE, generator=g)
    return [v.to(dtype).requires_grad_() for v in (x, delta, a, b, c)]


def ref_scan_zoh(x, delta, a, b, c):
    """mambapy's pscan on the exact ZOH inputs: y [B, T, d_inner]."""
    z = delta.unsqueeze(-1) * a
    hs = pscan(torch.exp(z), torch.expm1(z) / a * b.unsqueeze(2) * x.unsqueeze(-1))
    return (hs @ c.unsqueeze(-1)).squeeze(3)


def ref_scan_euler(x, delta, a, b, c):
    """mambapy's own selective_scan (Euler B), without the D term."""
    return RefBlock.selective_scan(None, x, delta, a, b, c, torch.zeros(x.shape[-1]))  # does not use self


def ours_scan(x, delta, a, b, c):
    return selective_scan(x, delta, a, b, c)[0]


def fwd_bwd(fn, inputs, grad):
    def run():
        for v in inputs:
            v.grad = None
        fn(*inputs).backward(grad)
    return run


def check_scan_equal(t: int, dtype) -> float:
    """Max relative error of our y and input gradients against mambapy's pscan (ZOH inputs)."""
    inputs = scan_inputs(t, dtype)
    grad = torch.randn(BATCH, t, D_INNER, generator=torch.Generator().manual_seed(1), dtype=dtype)
    outs = []
    for fn in (ours_scan, ref_scan_zoh):
        for v in inputs:
            v.grad = None
        y = fn(*inputs)
        y.backward(grad)
        outs.append([y.detach()] + [v.grad.clone() for v in inputs])
    worst = 0.0
    for ours, ref in zip(*outs):
        err = float(((ours - ref).abs() / (ref.abs() + 1e-3)).max())
        worst = max(worst, err)
        tol = 1e-3 if dtype == torch.float32 else 1e-9
        if not torch.allclose(ours, ref, rtol=tol, atol=tol / 10):
            raise SystemExit(f"selective scan differs from mambapy's pscan at T={t}: max rel err {err:.2e}")
    return worst


def bench_threads(threads: int, repeats: int) -> list[tuple]:
    torch.set_num_threads(threads)
    rows = []
    for t in (200, 600):
        inputs = scan_inputs(t)
        grad = torch.randn(BATCH, t, D_INNER)
        ours = fwd_bwd(ours_scan, inputs, grad)
        rows.append((f"scan fwd+bwd T={t} vs pscan (ZOH inputs)", *compare(fwd_bwd(ref_scan_zoh, inputs, grad), ours, repeats)))
        rows.append((f"scan fwd+bwd T={t} vs mambapy selective_scan", *compare(fwd_bwd(ref_scan_euler, inputs, grad), ours, repeats)))
    for t in (200, 600):
        torch.manual_seed(0)
        ref = RefBlock(MambaConfig(d_model=16, n_layers=1, d_state=D_STATE, expand_factor=2, d_conv=4))
        mine = MambaBlock(16, D_INNER, D_STATE, 4, 1, True, None)
        u = torch.randn(BATCH, t, 16, requires_grad=True)
        reset = torch.zeros(BATCH, t, dtype=torch.bool)
        h0, c0 = torch.zeros(BATCH, D_INNER, D_STATE), torch.zeros(BATCH, D_INNER, 3)
        grad = torch.randn(BATCH, t, 16)
        rows.append((f"block (gmlp) fwd+bwd T={t} vs mambapy MambaBlock", *compare(
            lambda: ref(u).backward(grad), lambda: mine(u, reset, h0, c0)[0].backward(grad), repeats)))
    return rows


def bench_step(repeats: int) -> list[tuple]:
    torch.set_num_threads(1)
    torch.manual_seed(0)
    ref = RefMamba(MambaConfig(d_model=16, n_layers=1, d_state=D_STATE, expand_factor=2, d_conv=4)).eval()
    x1 = torch.randn(1, 16)
    caches = [(torch.zeros(1, D_INNER, D_STATE), torch.zeros(1, D_INNER, 3))]

    def ref_step():
        with torch.inference_mode():
            ref.step(x1, caches)

    rows = []
    for gmlp in (False, True):
        enc = Mamba(gmlp=gmlp).eval()
        ssm, conv = torch.zeros(1, 1, D_INNER, D_STATE), torch.zeros(1, 1, D_INNER, 3)
        rows.append((f"step B=1 Mamba.step (gmlp={gmlp}) vs mambapy Mamba.step",
                     *compare(ref_step, lambda: enc.step(x1, ssm, conv), repeats)))
    enc = Mamba().eval()
    td = TensorDict({OBSERVATION: x1, IS_INIT: torch.zeros(1, 1, dtype=torch.bool),
                     MAMBA_SSM: torch.zeros(1, 1, D_INNER, D_STATE), MAMBA_CONV: torch.zeros(1, 1, D_INNER, 3)}, [1])

    def td_step():
        with torch.no_grad():
            enc(td)

    rows.append(("step B=1 Mamba TensorDict call vs mambapy Mamba.step", *compare(ref_step, td_step, repeats)))
    for cap in (20, 200, 600):
        tr = Transformer(context=cap).eval()
        ttd = TensorDict({OBSERVATION: x1, IS_INIT: torch.zeros(1, 1, dtype=torch.bool),
                          TRANSFORMER_CONTEXT: torch.randn(1, cap, 16), TRANSFORMER_FILL: torch.full((1, 1), cap)}, [1])

        def tr_step():
            with torch.no_grad():
                tr(ttd)

        rows.append((f"step B=1 Transformer context={cap} vs Mamba TensorDict call", *compare(tr_step, td_step, repeats)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per row (median reported)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch (and numba) thread counts")
    args = parser.parse_args()
    for t in (200, 600):
        for dtype in (torch.float32, torch.float64):
            print(f"check: scan T={t} {dtype}: output and gradients equal mambapy pscan (ZOH inputs), "
                  f"max rel err {check_scan_equal(t, dtype):.1e}")
    print(f"\n{'row (reference vs ours)':<62} {'threads':>7} {'ref wall':>11} {'ours wall':>11} "
          f"{'ratio wall':>10} {'ratio CPU':>9}")
    for threads in args.threads:
        for name, ref, ours, ratio, ratio_cpu in bench_threads(threads, args.repeats):
            print(f"{name:<62} {threads:>7} {ref * 1e3:>9.3f}ms {ours * 1e3:>9.3f}ms {ratio:>9.1f}x {ratio_cpu:>8.1f}x",
                  flush=True)
    for name, ref, ours, ratio, ratio_cpu in bench_step(args.repeats):
        print(f"{name:<62} {1:>7} {ref * 1e6:>9.1f}us {ours * 1e6:>9.1f}us {ratio:>9.1f}x {ratio_cpu:>8.1f}x",
              flush=True)


if __name__ == "__main__":
    main()
