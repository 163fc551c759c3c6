"""Encoder speed against the pure-PyTorch `mambapy` reference, in one process, on 1 and 2 threads:
main's code before issue 16 ("before", `tools/_before.py`) and the current code ("after") side by side.

    python tools/bench_encoders.py [--repeats 5] [--threads 1 2] [--before a3ac728]

Rows (each the median of `--repeats` timed rounds; ratio = reference time / before or after time):
- scan: selective scan forward + backward, x, delta, A, B, C for d_inner 32, d_state 4, B = 18,
  T = 200 and 600. Reference: mambapy's `pscan` on the same ZOH-discretised inputs (its output
  and input gradients are checked equal to ours), and mambapy's own `selective_scan` (Euler B).
- block: one Mamba block with the gated MLP, forward + backward, u [18, T, 16], against
  mambapy's `MambaBlock` of the same sizes (the same weights before and after).
- step: the policy call at batch 1 (no autograd, step mode): the Mamba encoder's TensorDict call
  and the `ExecutedPolicy` around it, against mambapy's `Mamba.step` (one layer).
- transformer step: the TensorDict call with a full context of 20, 200, 600 rows (O(context))
  against the Mamba TensorDict call (O(1)), current code only.
Needs the `bench` extra (mambapy). Writes benchmarks/encoders.json (`_records.py`): the "after"
CPU ratios, with the targets: policy call (TensorDict) >= 7x mambapy's step, block with gMLP
(T = 200) >= 4x mambapy's block at every thread count.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numba
import torch
from _before import BEFORE, load
from _records import row, write_record
from mambapy.mamba import Mamba as RefMamba
from mambapy.mamba import MambaBlock as RefBlock
from mambapy.mamba import MambaConfig
from mambapy.pscan import pscan
from tensordict import TensorDict

from ssm_imitation.keys import IS_INIT, MAMBA_CONV, MAMBA_SSM, OBSERVATION, TRANSFORMER_CONTEXT, TRANSFORMER_FILL
from ssm_imitation.models import Mamba, Transformer
from ssm_imitation.models.mamba import MambaBlock
from ssm_imitation.models.selective_scan import selective_scan
from ssm_imitation.policy.executed import make_policy

D_INNER, D_STATE, BATCH = 32, 4, 18
TARGETS = {"policy call B=1 Mamba TensorDict": ">= 7", "block (gmlp) fwd+bwd T=200": ">= 4"}  # ratio to mambapy
OLD: dict = {}  # module name -> main's module before issue 16 (filled in main())


def compare(ref_fn, *fns, repeats: int, min_s: float = 0.1) -> tuple[list[float], list[float], list[float]]:
    """Wall seconds per call of the reference and of each of `fns`, and the ratios ref/fn (wall, CPU).

    They are timed in alternation, `repeats` rounds of at least `min_s` each, so that load from
    other processes falls on all alike; each figure is the median over the rounds. The CPU ratio
    (process CPU time) is the one to trust on a loaded machine for single-thread rows.
    """
    def per_call(fn, n):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            fn()
        return (time.perf_counter() - w0) / n, (time.process_time() - c0) / n

    every = (ref_fn, *fns)
    for fn in every:  # warm up (numba cache load, allocator) before calibrating
        per_call(fn, 3)
    counts = [max(1, int(min_s / max(per_call(fn, 3)[0], 1e-7))) for fn in every]
    rounds = [[per_call(fn, n) for fn, n in zip(every, counts)] for _ in range(repeats)]
    med = statistics.median
    return ([med(r[i][0] for r in rounds) for i in range(len(every))],
            [med(r[0][0] / r[i][0] for r in rounds) for i in range(1, len(every))],
            [med(r[0][1] / r[i][1] for r in rounds) for i in range(1, len(every))])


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


def old_scan(x, delta, a, b, c):
    return OLD["ssm_imitation.models.selective_scan"].selective_scan(x, delta, a, b, c)[0]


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
        ours, old = fwd_bwd(ours_scan, inputs, grad), fwd_bwd(old_scan, inputs, grad)
        rows.append((f"scan fwd+bwd T={t} vs pscan (ZOH inputs)",
                     *compare(fwd_bwd(ref_scan_zoh, inputs, grad), old, ours, repeats=repeats)))
        rows.append((f"scan fwd+bwd T={t} vs mambapy selective_scan",
                     *compare(fwd_bwd(ref_scan_euler, inputs, grad), old, ours, repeats=repeats)))
    for t in (200, 600):
        torch.manual_seed(0)
        ref = RefBlock(MambaConfig(d_model=16, n_layers=1, d_state=D_STATE, expand_factor=2, d_conv=4))
        mine = MambaBlock(16, D_INNER, D_STATE, 4, 1, True, None)
        before = OLD["ssm_imitation.models.mamba"].MambaBlock(16, D_INNER, D_STATE, 4, 1, True, None)
        before.load_state_dict(mine.state_dict())
        u = torch.randn(BATCH, t, 16, requires_grad=True)
        reset = torch.zeros(BATCH, t, dtype=torch.bool)
        h0, c0 = torch.zeros(BATCH, D_INNER, D_STATE), torch.zeros(BATCH, D_INNER, 3)
        grad = torch.randn(BATCH, t, 16)
        rows.append((f"block (gmlp) fwd+bwd T={t} vs mambapy MambaBlock", *compare(
            lambda: ref(u).backward(grad), lambda: before(u, reset, h0, c0)[0].backward(grad),
            lambda: mine(u, reset, h0, c0)[0].backward(grad), repeats=repeats)))
    return rows


def _step_td() -> TensorDict:
    return TensorDict({OBSERVATION: torch.randn(1, 16), IS_INIT: torch.zeros(1, 1, dtype=torch.bool),
                       MAMBA_SSM: torch.zeros(1, 1, D_INNER, D_STATE), MAMBA_CONV: torch.zeros(1, 1, D_INNER, 3)}, [1])


def bench_step(repeats: int) -> tuple[list[tuple], list[tuple]]:
    """(policy-call rows: ref, before, after; transformer rows: transformer vs the current Mamba call)."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    ref = RefMamba(MambaConfig(d_model=16, n_layers=1, d_state=D_STATE, expand_factor=2, d_conv=4)).eval()
    x1 = torch.randn(1, 16)
    caches = [(torch.zeros(1, D_INNER, D_STATE), torch.zeros(1, D_INNER, 3))]

    def ref_step():
        with torch.inference_mode():
            ref.step(x1, caches)

    def call(module):
        td = _step_td()

        def run():
            with torch.no_grad():
                module(td)
        return run

    rows = []
    for gmlp in (False, True):
        enc = Mamba(gmlp=gmlp).eval()
        old = OLD["ssm_imitation.models.mamba"].Mamba(gmlp=gmlp).eval()
        old.load_state_dict(enc.state_dict())
        rows.append((f"policy call B=1 Mamba TensorDict (gmlp={gmlp}) vs mambapy Mamba.step",
                     *compare(ref_step, call(old), call(enc), repeats=repeats)))
        rows.append((f"policy call B=1 ExecutedPolicy (gmlp={gmlp}) vs mambapy Mamba.step",
                     *compare(ref_step, call(OLD["ssm_imitation.policy.executed"].make_policy(old)),
                              call(make_policy(enc)), repeats=repeats)))
    td_step = call(Mamba().eval())
    trows = []
    for cap in (20, 200, 600):
        tr = Transformer(context=cap).eval()
        ttd = TensorDict({OBSERVATION: x1, IS_INIT: torch.zeros(1, 1, dtype=torch.bool),
                          TRANSFORMER_CONTEXT: torch.randn(1, cap, 16), TRANSFORMER_FILL: torch.full((1, 1), cap)}, [1])

        def tr_step():
            with torch.no_grad():
                tr(ttd)

        trows.append((f"step B=1 Transformer context={cap} vs Mamba TensorDict call", *compare(tr_step, td_step, repeats=repeats)))
    return rows, trows


def _print(rows, unit: str, scale: float, threads: int) -> None:
    for name, times, wall, cpu in rows:
        ref, before, after = times
        print(f"{name:<62} {threads:>3} {ref * scale:>9.1f}{unit} {before * scale:>9.1f}{unit} {after * scale:>9.1f}{unit}"
              f" {wall[0]:>6.1f}x {cpu[0]:>5.1f}x {wall[1]:>6.1f}x {cpu[1]:>5.1f}x", flush=True)


def _rows(rows, unit: str, scale: float, threads: int, before: str) -> list[dict]:
    """Records of printed rows (name, times [ref, before, after], wall ratios, CPU ratios): the
    current code's CPU ratio, the target of the rows `TARGETS` names."""
    out = []
    for name, times, wall, cpu in rows:
        figure, _, reference = name.partition(" vs ")
        target = next((t for prefix, t in TARGETS.items() if figure.startswith(prefix)), None)
        out.append(row(f"{figure}, {threads} thread(s)", cpu[1], "x", f"{reference} (its time / ours, CPU)", target,
                       f"ours {times[2] * scale:.1f} {unit}; wall ratio {wall[1]:.1f}x; before ({before}) "
                       f"{cpu[0]:.1f}x"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=5, help="timed rounds per row (median reported)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch (and numba) thread counts")
    parser.add_argument("--before", default=BEFORE, help="git ref of the 'before' code (default: main before issue 16)")
    args = parser.parse_args()
    OLD.update(load(args.before, "ssm_imitation.models.selective_scan", "ssm_imitation.models.mamba",
                    "ssm_imitation.policy.executed"))
    records = []
    for t in (200, 600):
        for dtype in (torch.float32, torch.float64):
            err = check_scan_equal(t, dtype)
            print(f"check: scan T={t} {dtype}: output and gradients equal mambapy pscan (ZOH inputs), "
                  f"max rel err {err:.1e}")
            records.append(row(f"scan T={t} {str(dtype).removeprefix('torch.')}: output and gradients, max relative "
                               "error", err, "", "mambapy pscan on the same ZOH inputs", None,
                               "the bench stops where they differ beyond rtol 1e-3 (float32) or 1e-9 (float64)"))
    print(f"\nbefore = {args.before} (main before issue 16), after = this tree; ratio = reference time / ours "
          f"(wall, and process CPU time); numba threading layer (both): {numba.threading_layer()} "
          "(NUMBA_THREADING_LAYER=workqueue: the layer before 2026-12-20)")
    print(f"{'row (reference vs ours)':<62} {'thr':>3} {'reference':>11} {'before':>11} {'after':>11} "
          f"{'before wall':>7} {'CPU':>5} {'after wall':>7} {'CPU':>5}")
    for threads in args.threads:
        rows = bench_threads(threads, args.repeats)
        _print(rows, "ms", 1e3, threads)
        records += _rows(rows, "ms", 1e3, threads, args.before)
    rows, trows = bench_step(args.repeats)
    _print(rows, "us", 1e6, 1)
    records += _rows(rows, "us", 1e6, 1, args.before)
    print()
    for name, (tr, ours), (wall,), (cpu,) in trows:
        print(f"{name:<62} {1:>3} {tr * 1e6:>9.1f}us {ours * 1e6:>9.1f}us  {wall:>6.1f}x {cpu:>5.1f}x", flush=True)
        figure = name.partition(" vs ")[0]
        records.append(row(f"{figure}, 1 thread", cpu, "x", "the Mamba TensorDict call (its time / the Mamba call's, "
                           "CPU)", None, f"Transformer {tr * 1e6:.1f} us, Mamba {ours * 1e6:.1f} us; wall {wall:.1f}x"))
    write_record("encoders", records)


if __name__ == "__main__":
    main()
