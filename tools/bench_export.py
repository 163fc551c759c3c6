"""Benchmark the torch.export step program against the encoder's TensorDict step mode.

    python tools/bench_export.py [--models mamba lstm transformer] [--steps 300] [--repeats 5]

For each encoder (untrained weights: the time does not depend on them), batch 1, one thread, it
times `--steps` control steps with the state carried, alternating the reference (the encoder's
step mode as the evaluation runs it: TensorDict in and out, Mamba's numba kernel) and the program
from `ssm_imitation.policy.export.export_step` (plain tensors, run by torch.export's module), and
prints the median time per step of each and their ratio. Compare rows of one run: load shows.
Writes benchmarks/export.json (`_records.py`) with the same figures (no targets).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from _records import row, write_record
from hydra.utils import instantiate
from tensordict import TensorDict

from ssm_imitation.config import compose
from ssm_imitation.keys import IS_INIT, NEXT, OBSERVATION
from ssm_imitation.policy.export import example_inputs, export_step


def _time_reference(enc, obs: torch.Tensor, steps: int) -> float:
    state = None
    t0 = time.perf_counter()
    with torch.no_grad():
        for k in range(steps):
            td = TensorDict({OBSERVATION: obs, IS_INIT: torch.tensor([[k == 0]])}, [1])
            if state is not None:
                td.update(state)
            state = enc(td).get(NEXT)
    return (time.perf_counter() - t0) / steps


def _time_program(step, enc, steps: int) -> float:
    obs, start, *state = example_inputs(enc)
    cont = ~start
    t0 = time.perf_counter()
    with torch.no_grad():
        for k in range(steps):
            _, *state = step(obs, start if k == 0 else cont, *state)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--models", nargs="+", default=["mamba", "lstm", "transformer"])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    torch.set_num_threads(1)
    print(f"{'encoder (window w20)':24s} {'step mode':>12s} {'exported':>12s} {'ratio':>8s}")
    records = []
    for model in args.models:
        enc = instantiate(compose([f"+model={model}", "window=w20"]).model).eval()
        step = export_step(enc).module()
        obs = torch.randn(1, enc.obs_dim)
        _time_reference(enc, obs, 20), _time_program(step, enc, 20)  # warm-up (numba, first calls)
        ref, ours = [], []
        for _ in range(args.repeats):
            ref.append(_time_reference(enc, obs, args.steps))
            ours.append(_time_program(step, enc, args.steps))
        r, o = statistics.median(ref), statistics.median(ours)
        print(f"{type(enc).__name__:24s} {r * 1e6:10.1f}us {o * 1e6:10.1f}us {o / r:7.2f}x")
        name = type(enc).__name__
        records += [row(f"{name} (w20): exported step, batch 1", o * 1e6, "us", "-", None, "one thread"),
                    row(f"{name} (w20): step mode (TensorDict), batch 1", r * 1e6, "us", "-", None, "one thread"),
                    row(f"{name} (w20): exported step / step mode", o / r, "x", "the step mode, same process")]
    write_record("export", records)


if __name__ == "__main__":
    main()
