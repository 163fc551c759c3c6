"""Benchmark: the main job's first run against a run with warm caches, in one script run.

    python tools/bench_first_run.py [--repeats 1] [OVERRIDE ...]      (default: the main job's command)

Clones this repository (its committed state) into a temporary folder and runs
`python -m ssm_imitation +model=mamba task=case_loading` there twice, timing each:

- cold: a fresh clone, and empty caches: numba's (`NUMBA_CACHE_DIR`, every package's kernels,
  robosuite's too), matplotlib's (`MPLCONFIGDIR`, its font cache) and the demonstration cache;
- warm: the same clone right after, numba's and matplotlib's caches as the cold run left them,
  an empty demonstration cache (so both runs collect, train and evaluate alike).

It prints both wall times, their ratio (target: cold <= 1.15 x warm) and each run's stage times
from its log, and writes benchmarks/first_run.json.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _records import ROOT, row, write_record  # noqa: E402

MAIN_JOB = ["+model=mamba", "task=case_loading"]
TARGET = "<= 1.15"
STAGE_LINES = {"collect": r"\] - demos: ", "train": r"trained \d+ epochs", "offline": r"offline RMSE",
               "online": r"online \S+: \S+ successes", "report": r"\] - report: "}


def _run(clone: Path, work: Path, caches: Path, overrides: list[str], tag: str) -> tuple[float, dict]:
    """One main job in `work` with `caches`' numba and matplotlib folders; (wall s, stage end times s)."""
    env = {**os.environ, "PYTHONPATH": str(clone), "NUMBA_CACHE_DIR": str(caches / "numba"),
           "MPLCONFIGDIR": str(caches / "matplotlib"), "SSM_IMITATION_DATA": str(work / f"demos_{tag}"),
           "TQDM_DISABLE": "1"}
    env.pop("NUMBA_DISABLE_JIT", None)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "ssm_imitation", *overrides, f"hydra.run.dir={work / tag}"],
                         cwd=work, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise SystemExit(f"the {tag} run failed ({out.returncode}):\n{out.stderr[-3000:]}")
    stamps = {}
    first = None
    for line in (out.stdout + out.stderr).splitlines():  # Hydra's job log goes to stdout
        m = re.match(r"\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\]", line)
        if not m:
            continue
        t = datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
        first = t if first is None else first
        for stage, pattern in STAGE_LINES.items():
            if stage not in stamps and re.search(pattern, line):
                stamps[stage] = t - first
    return wall, stamps


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=1, help="cold/warm pairs (each in a fresh clone)")
    p.add_argument("overrides", nargs="*", help=f"the job's overrides (default: {' '.join(MAIN_JOB)})")
    args = p.parse_args()
    overrides = args.overrides or MAIN_JOB
    pairs = []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="first_run_") as tmp:
            tmp = Path(tmp)
            clone = tmp / "clone"
            subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
            cold = _run(clone, tmp, tmp / "caches", overrides, "cold")
            warm = _run(clone, tmp, tmp / "caches", overrides, "warm")
            pairs.append((cold, warm))
            print(f"cold {cold[0]:.1f} s, warm {warm[0]:.1f} s: {cold[0] / warm[0]:.2f}x", flush=True)
            for tag, (_, stamps) in (("cold", cold), ("warm", warm)):
                print(f"  {tag} stages end at: " + ", ".join(f"{k} {v:.1f} s" for k, v in stamps.items()))
    ratios = sorted(c[0] / w[0] for c, w in pairs)
    ratio = ratios[len(ratios) // 2]
    cold_s = sorted(c[0] for c, _ in pairs)[len(pairs) // 2]
    warm_s = sorted(w[0] for _, w in pairs)[len(pairs) // 2]
    print(f"main job `python -m ssm_imitation {' '.join(overrides)}`: cold {cold_s:.1f} s, warm {warm_s:.1f} s, "
          f"cold / warm {ratio:.2f}x (target {TARGET})")
    write_record("first_run", [
        row("main job, first run (fresh clone, empty caches) / warm caches", ratio, "x", "the same job, warm caches",
            TARGET, f"median of {len(pairs)} pair(s)"),
        row("main job, warm caches (empty demo cache)", warm_s, "s", "-", None, " ".join(overrides)),
        row("main job, first run", cold_s, "s", "-", None, " ".join(overrides)),
    ], sys.argv[1:])


if __name__ == "__main__":
    main()
