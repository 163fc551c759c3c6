"""Replay a finished pick's validation trials under the race of `evaluate/pick.py`: how many trials
the race runs, against every trial of every candidate.

    python tools/race_replay.py RUN_DIR [RUN_DIR ...]

Reads each run's `metrics.json` (`train.pick`: the candidates in the order they ran and their
counts) and each candidate's `online/trials.csv` (`<run>/member<i>/[epoch<E>/]online/`), then
runs the race on those outcomes: a candidate stops once its successes plus its trials left fall
below the most successes of the candidates before it. Prints the candidates, the trials of the
full pick and of the race, their ratio, and whether the race keeps every candidate with the most
successes at its full count (then the pick's choice, which breaks ties among them, is the same).
A pick that ran with the race already has fewer trials per candidate than `train.pick.trials`; it
is replayed as it ran.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from ssm_imitation.evaluate.pick import cannot_tie  # noqa: E402
from ssm_imitation.models.ensemble import member_key  # noqa: E402
from ssm_imitation.policy.checkpoint import snapshot_dir  # noqa: E402


def _outcomes(run: Path, member: int, epoch: int) -> list[bool]:
    """The candidate's validation trials in order (its snapshot's folder, else its member's best)."""
    folder = run / member_key(member)
    path = snapshot_dir(folder, epoch) / "online" / "trials.csv"
    if not path.is_file():
        path = folder / "online" / "trials.csv"
    with open(path, newline="") as f:
        return [row["success"] == "True" for row in csv.DictReader(f)]


def replay(run: Path) -> dict:
    pick = json.loads((run / "metrics.json").read_text())["train"]["pick"]
    n, best, counts, full, raced = int(pick["trials"]), -1, [], 0, 0
    for (member, epoch), k in zip(pick["candidates"], pick["successes"]):
        trials = _outcomes(run, member, epoch)
        if sum(trials) != k:
            raise SystemExit(f"{run}: member {member} epoch {epoch} has {sum(trials)} successes in trials.csv, "
                             f"metrics.json says {k}")
        s, used = 0, len(trials)
        for i, success in enumerate(trials):
            s += success
            if cannot_tie(s, i + 1, n, best):
                used = i + 1
                break
        counts.append(sum(trials[:used]))
        full, raced, best = full + len(trials), raced + used, max(best, k)
    top = max(pick["successes"])
    return {"candidates": len(counts), "full": full, "raced": raced,
            "same": [c == top for c in counts] == [k == top for k in pick["successes"]]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    for run in p.parse_args().runs:
        r = replay(run)
        print(f"{run.name}: {r['candidates']} candidates, {r['full']} trials, raced {r['raced']} "
              f"({r['raced'] / r['full']:.2f}), same choice: {r['same']}")


if __name__ == "__main__":
    main()
