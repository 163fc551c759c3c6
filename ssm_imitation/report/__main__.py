"""Rebuild a study's report from its finished runs: `python -m ssm_imitation.report SWEEP_FOLDER`.

A paper (or table2) study writes `SWEEP_FOLDER/report/paper.md`; the selection study
`SWEEP_FOLDER/report/selection.md`. Nothing is run: the report reads the run folders only, and the
same runs give the same bytes.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ssm_imitation.report", description=__doc__.split("\n")[0])
    p.add_argument("sweep", type=Path, help="a study's sweep folder, e.g. multirun/paper")
    args = p.parse_args(argv)
    from ssm_imitation.report.study_runs import load_runs, study_name

    if not args.sweep.is_dir():
        print(f"error: no sweep folder at {args.sweep}", file=sys.stderr)
        return 2
    name = study_name(args.sweep, load_runs(args.sweep))
    if name == "select":
        from ssm_imitation.report.selection import write_selection_report as write
    else:
        from ssm_imitation.report.paper import write_paper_report as write
    try:
        print(write(args.sweep))
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
