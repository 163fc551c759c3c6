"""Rebuild a study's report from its finished runs: `python -m ssm_imitation.report SWEEP_FOLDER`.

A paper (or table2) study writes `SWEEP_FOLDER/report/paper.md`; the selection study
`SWEEP_FOLDER/report/selection.md`. Nothing is run: the report reads the run folders only, and the
same runs give the same bytes.

With `--docs DIR` (e.g. docs/results) the report is also written as a results page of the
documentation, `DIR/paper.md` or `DIR/selection.md`, with a header naming this command, the sweep
folder, the commit, the date and the machine, and the figures it shows in `DIR/figures`
(`ssm_imitation.report.pages`).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def _shown(path: Path) -> str:
    """A path as the page's header shows it: relative to the working folder, or ".../<name>" for
    one outside it (a committed page names no folder outside the repository)."""
    absolute = Path(os.path.abspath(path))  # symbolic links kept: the path as the user named it
    try:
        return absolute.relative_to(Path.cwd()).as_posix()
    except ValueError:
        return f".../{absolute.name}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m ssm_imitation.report", description=__doc__.split("\n")[0])
    p.add_argument("sweep", type=Path, help="a study's sweep folder, e.g. multirun/paper")
    p.add_argument("--docs", type=Path, default=None, metavar="DIR",
                   help="also write the report as a results page in DIR (e.g. docs/results), with its header")
    args = p.parse_args(argv)
    from ssm_imitation.report.study_runs import load_runs, study_name

    if not args.sweep.is_dir():
        print(f"error: no sweep folder at {args.sweep}", file=sys.stderr)
        return 2
    runs = load_runs(args.sweep)
    name = study_name(args.sweep, runs)
    if name == "select":
        from ssm_imitation.report.selection import write_selection_report as write
    else:
        from ssm_imitation.report.paper import write_paper_report as write
    try:
        report = write(args.sweep)
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(report)
    if args.docs is not None:
        from ssm_imitation.report.pages import write_page

        command = f"python -m ssm_imitation.report {_shown(args.sweep)} --docs {_shown(args.docs)}"
        print(write_page(report, args.docs, command, Path(os.path.abspath(args.sweep)).name, len(runs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
