"""Benchmark records: each bench under tools/ writes what it measured as one JSON file,
`benchmarks/<bench>.json` (the latest run; earlier ones are in git), and `python
tools/performance_page.py` writes docs/performance.md from them.

A record: {"bench", "command", "commit", "date" (UTC, ISO), "machine" {cpu, cores, python, torch,
numba, mujoco}, "rows": [{"figure" (what), "value", "unit", "reference" (what it is measured
against, in the same run), "target" (e.g. "<= 1.15", or null), "met" (bool or null), "note"}]}.
"""

from __future__ import annotations

import json
import re
import sys
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RECORDS = ROOT / "benchmarks"
_TARGET = re.compile(r"^\s*(<=|>=|<|>)\s*([-+0-9.eE]+)\s*$")


def met(value: float, target: str | None) -> bool | None:
    """Whether `value` meets `target` ("<= 1.15", ">= 20", ...); None without a target."""
    if target is None:
        return None
    m = _TARGET.match(target)
    if not m:
        raise ValueError(f"a target is an operator and a number, e.g. '<= 1.15', got {target!r}")
    op, bound = m.group(1), float(m.group(2))
    return {"<=": value <= bound, ">=": value >= bound, "<": value < bound, ">": value > bound}[op]


def row(figure: str, value: float, unit: str, reference: str, target: str | None = None, note: str = "") -> dict:
    """One measured figure of a record."""
    return {"figure": figure, "value": float(value), "unit": unit, "reference": reference, "target": target,
            "met": met(float(value), target), "note": note}


def write_record(bench: str, rows: list[dict], argv: list[str] | None = None) -> Path:
    """Write benchmarks/<bench>.json (atomically) and print where."""
    from ssm_imitation.files import atomic_write_text
    from ssm_imitation.report.pages import commit, machine_info  # the results pages' own header facts

    argv = sys.argv[1:] if argv is None else argv
    record = {"bench": bench, "command": " ".join(["python", f"tools/{Path(sys.argv[0]).name}", *argv]),
              "commit": commit(), "date": datetime.now(timezone.utc).replace(microsecond=0).isoformat(),
              "machine": machine_info(), "rows": rows}
    path = atomic_write_text(RECORDS / f"{bench}.json", json.dumps(record, indent=1) + "\n")
    print(f"record: {path.relative_to(ROOT)}")
    return path
