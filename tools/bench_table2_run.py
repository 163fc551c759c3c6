"""Benchmark: the core time of one paper-scale Table II run, before and after, in one script run.

    python tools/bench_table2_run.py [--before 0edf791] [--repeats 1] [OVERRIDE ...]

One Table II run is `python -m ssm_imitation +model=mamba task=case_loading` with its demonstrations
cached: the stages train (200 epochs), evaluate_offline and evaluate_online (20 test trials, the
loop-gain probes). It runs on the tree of commit `--before` (tools/_before.tree) and twice on this
tree: with the run's figures, like the code before (which drew them in every run, the studies'
included), and as the paper study and the selection run it now (`figures=false`: a study draws a
run's figures only where its report shows them). Each is its own process and its own run folder;
each tree collects its demonstration set first, untimed. The three alternate, `--repeats` times;
the script prints the core time (user + system CPU seconds of the run's processes) and the wall
time of each, and after / before for both. The runs compute the same model (`model.d_model=32
model.dropout=0.0`, absolute targets, the configuration of the main job at 0edf791), so the ratio
is the code's, not the configuration's; the figures change no result. Target: the study's run
<= 0.5 x before. Writes benchmarks/table2_run.json.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _before import tree  # noqa: E402
from _records import ROOT, row, write_record  # noqa: E402

RUN = ["+model=mamba", "task=case_loading", "model.d_model=32", "model.dropout=0.0"]
STAGES = "stages=[train,evaluate_offline,evaluate_online]"
TARGET = "<= 0.5"


def _job(root: Path, work: Path, demos: str, overrides: list[str], stages: str) -> tuple[float, float]:
    """One app process on the code at `root` with the demonstration set `demos` (a tag); (core s,
    wall s) of it and its children."""
    env = {**os.environ, "PYTHONPATH": str(root), "SSM_IMITATION_DATA": str(work / f"demos_{demos}"),
           "TQDM_DISABLE": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "ssm_imitation", *overrides, stages,
                          f"hydra.run.dir={work / f'run_{demos}_{time.time_ns()}'}"],
                         cwd=root, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise SystemExit(f"the {demos} run failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--before", default="0edf791", help="the commit to compare with (default: main before issue 31)")
    p.add_argument("--repeats", type=int, default=1)
    p.add_argument("overrides", nargs="*", help="more overrides for both runs")
    args = p.parse_args()
    old = tree(args.before)
    after = [*RUN, "objective=absolute", *args.overrides]
    sides = {"before": (old, "before", [*RUN, *args.overrides]), "after": (ROOT, "after", after),
             "study": (ROOT, "after", [*after, "figures=false"])}  # tag: (tree, its demo set's tag, overrides)
    with tempfile.TemporaryDirectory(prefix="table2_run_") as tmp:
        work = Path(tmp)
        trees: dict[str, tuple[Path, list[str]]] = {}
        for root, demos, overrides in sides.values():
            trees.setdefault(demos, (root, overrides))
        for demos, (root, overrides) in trees.items():  # one demonstration set per tree, untimed
            _job(root, work, demos, overrides, "stages=[collect]")
        times: dict[str, list[tuple[float, float]]] = {tag: [] for tag in sides}
        for _ in range(args.repeats):
            for tag, (root, demos, overrides) in sides.items():
                times[tag].append(_job(root, work, demos, overrides, STAGES))
                core, wall = times[tag][-1]
                print(f"{tag:6s} core {core:6.1f} s  wall {wall:6.1f} s", flush=True)
    med = {tag: sorted(v)[len(v) // 2] for tag, v in times.items()}
    ratio = {tag: med[tag][0] / med["before"][0] for tag in ("after", "study")}
    print(f"one Table II run ({' '.join(RUN)}, {STAGES}): core {med['before'][0]:.1f} s at {args.before} -> "
          f"{med['after'][0]:.1f} s now with its figures ({ratio['after']:.2f}x), {med['study'][0]:.1f} s as the "
          f"studies run it ({ratio['study']:.2f}x; target {TARGET})")
    write_record("table2_run", [
        row("one Table II run (Mamba, case loading) as the studies run it, core time now / before", ratio["study"], "x",
            f"the same run on the code at {args.before} (figures drawn, as its studies did), same machine, alternating",
            TARGET, f"median of {args.repeats}; train + offline + 20 trials, demos cached; figures=false"),
        row("the same run with its figures, core time now / before", ratio["after"], "x",
            f"the same run on the code at {args.before}", None, f"median of {args.repeats}; like for like"),
        row("one Table II run as the studies run it, core time now", med["study"][0], "s", "-"),
        row("one Table II run with its figures, core time now", med["after"][0], "s", "-"),
        row(f"one Table II run, core time at {args.before}", med["before"][0], "s", "-"),
    ], sys.argv[1:])


if __name__ == "__main__":
    main()
