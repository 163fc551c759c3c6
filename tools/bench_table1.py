"""Benchmark: the paper's Table I workload (train + offline evaluation) on cached demos.

    python tools/bench_table1.py [--jobs 2] [OVERRIDE ...]     e.g. scale=quick, train.epochs=50

Runs the four Table I rows (Mamba w=20, Transformer w=T, Transformer w=20, LSTM) on the four
tasks, `--jobs` runs at a time (one torch thread each, as `hydra/launcher=local_parallel`), and
prints the wall time of every run, its ratio to the Mamba w=20 run of the same task, the offline
RMSE, and the total against the 10-minute budget. Missing demonstration sets are collected first;
that time is printed apart and not counted. Writes benchmarks/table1.json (`_records.py`): the
total wall time (target <= 600 s) and each run's time.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _records import row, write_record  # noqa: E402

ROWS = ("mamba_w20", "transformer_full", "transformer_w20", "lstm_w20")
TASKS = ("up_down_repetitive", "up_down_twice", "cup_placing", "case_loading")
BUDGET_S = 600.0


def _cfg(row: str, task: str, overrides: list[str]):
    from ssm_imitation.config import compose

    return compose([f"+experiment/table1_row={row}", f"task={task}", *overrides])


def _one(row: str, task: str, cfg, folder: Path, out: Path) -> dict:
    """Train and evaluate one run in this (worker) process; returns its timings and RMSE."""
    from ssm_imitation.config import resolved
    from ssm_imitation.data import load_demos
    from ssm_imitation.evaluate.offline import evaluate_offline
    from ssm_imitation.train import train, train_key

    demos = load_demos(folder)
    t0, c0 = time.perf_counter(), time.process_time()
    result = train(cfg.train, cfg.model, cfg.window, demos, out, seed=int(cfg.seed), key=train_key(cfg),
                   record=resolved(cfg))
    t1 = time.perf_counter()
    offline = evaluate_offline(result.model, demos, out, horizon=int(cfg.train.horizon))
    t2 = time.perf_counter()
    return {"row": row, "task": task, "epochs": len(result.history), "train_s": t1 - t0, "eval_s": t2 - t1,
            "cpu_s": time.process_time() - c0, "rmse": offline["rmse"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time (default 2, this machine's cores)")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run")
    args = parser.parse_args()

    from ssm_imitation.data import demo_folder, is_finalized

    cfgs = {(row, task): _cfg(row, task, args.overrides) for task in TASKS for row in ROWS}
    folders = {}
    for task in TASKS:  # collect what is missing (not timed)
        cfg = cfgs[ROWS[0], task]
        folders[task] = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
        if not is_finalized(folders[task]):
            from ssm_imitation.teleop.collection import collect

            t0 = time.perf_counter()
            folders[task] = collect(cfg.task, cfg.collect, cfg.bilateral, folders[task], seed=int(cfg.seed))
            print(f"collected {task} demos in {time.perf_counter() - t0:.0f} s (not counted): {folders[task]}")

    root = Path("outputs") / "bench_table1" / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(_one, row, task, cfg, folders[task], root / f"{row}_{task}")
                   for (row, task), cfg in cfgs.items()]
        results = []
        for f in futures:
            results.append(f.result())
            r = results[-1]
            print(f"done {r['row']} {r['task']}: {r['train_s'] + r['eval_s']:.1f} s", flush=True)
    total = time.perf_counter() - t0

    ref = {r["task"]: r["train_s"] + r["eval_s"] for r in results if r["row"] == "mamba_w20"}
    print(f"\nTable I workload, {args.jobs} run(s) at a time, overrides {args.overrides or 'none'}; runs in {root}")
    print(f"{'row':<18}{'task':<20}{'epochs':>7}{'train s':>9}{'eval s':>8}{'cpu s':>8}{'s/epoch':>9}"
          f"{'vs mamba':>9}  RMSE (rad and N*m)")
    for r in results:
        wall = r["train_s"] + r["eval_s"]
        print(f"{r['row']:<18}{r['task']:<20}{r['epochs']:>7}{r['train_s']:>9.1f}{r['eval_s']:>8.2f}{r['cpu_s']:>8.1f}"
              f"{r['train_s'] / r['epochs']:>9.3f}{wall / ref[r['task']]:>8.2f}x  "
              f"{r['rmse']['mean']:.3f} ± {r['rmse']['std'] or 0:.3f}")
    busy = sum(r["train_s"] + r["eval_s"] for r in results)
    cpu = sum(r["cpu_s"] for r in results)
    print(f"total wall {total:.1f} s for {len(results)} runs (sum of run times {busy:.1f} s, CPU {cpu:.1f} s); "
          f"budget {BUDGET_S:.0f} s: {total / BUDGET_S:.2f}x of it")
    over = " ".join(args.overrides) or "none"
    records = [row(f"Table I workload: {len(results)} runs, {args.jobs} at a time", total, "s", "-",
                   f"<= {BUDGET_S:.0f}", f"overrides {over}; sum of run times {busy:.1f} s, CPU {cpu:.1f} s")]
    for r in results:
        wall = r["train_s"] + r["eval_s"]
        records.append(row(f"{r['row']} on {r['task']}: train and offline evaluation", wall, "s", "-", None,
                           f"{r['epochs']} epochs, {wall / ref[r['task']]:.2f}x the Mamba w=20 run; "
                           f"RMSE {r['rmse']['mean']:.3f} (rad and N*m)"))
    write_record("table1", records)


if __name__ == "__main__":
    main()
