"""Results pages for the documentation: a study's report with a header that says where it came from.

    python -m ssm_imitation.report multirun/paper --docs docs/results     -> docs/results/paper.md
    python -m ssm_imitation.report multirun/select --docs docs/results    -> docs/results/selection.md

The page is the report the sweep folder's `report/` gets (`paper.py`, `selection.py`), with a
header inserted after its title: the command, the sweep folder's name and its number of finished
runs, the commit of the code that wrote it, the date (UTC) and the machine. The figures the page
shows are copied beside it (`figures/`); figures no page there shows any more are removed. Nothing
in a page is written by hand: `split_page` takes the header off again, and what is left is the
report, byte for byte (`tests/test_docs.py` checks the committed pages).
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import subprocess
from datetime import datetime, timezone
from pathlib import Path

from ssm_imitation.files import atomic_path, atomic_write_text

PAGES = {"paper": "paper.md", "select": "selection.md"}  # study name -> the page (and report) it writes
FIGURES = "figures"
HEADER_START = "<!-- generated: do not edit by hand; `python -m ssm_imitation.report SWEEP --docs DIR` rewrites it -->"
HEADER_END = "<!-- end of the generated header -->"
HEADER_ROWS = ("command", "sweep folder", "commit", "date", "machine")
_IMAGE = re.compile(r"!\[[^\]]*\]\((" + FIGURES + r"/[^)\s]+)\)")


def machine_info() -> dict:
    """The CPU, its core count and the versions the results depend on."""
    import mujoco
    import numba
    import torch

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "torch": torch.__version__,
            "numba": numba.__version__, "mujoco": mujoco.__version__}


def machine() -> str:
    """`machine_info` in one line."""
    m = machine_info()
    return (f"{m['cpu']}, {m['cores']} cores; Python {m['python']}, torch {m['torch']}, numba {m['numba']}, "
            f"MuJoCo {m['mujoco']}")


def commit() -> str:
    """The commit of this package's source tree (short hash, "+changes" when tracked files differ
    from it), or "unknown (not a git checkout)"."""
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return sha + ("+changes" if dirty else "")


def header(command: str, sweep_name: str, runs: int) -> list[str]:
    """The header's lines (a two-column table between HEADER_START and HEADER_END)."""
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    rows = {"command": f"`{command}`", "sweep folder": f"`{sweep_name}` ({runs} finished runs)",
            "commit": f"`{commit()}`", "date": date, "machine": machine()}
    first, *rest = HEADER_ROWS
    return [HEADER_START, f"| {first} | {rows[first]} |", "|---|---|",
            *(f"| {k} | {rows[k]} |" for k in rest), HEADER_END]


def compose_page(report: str, header_lines: list[str]) -> str:
    """The page: the report's title line, a blank line, the header, then the rest of the report
    (from its line break after the title on)."""
    title, sep, rest = report.partition("\n")
    if not sep:
        raise ValueError("a report starts with its title line")
    return title + "\n\n" + "\n".join(header_lines) + "\n" + rest


def split_page(page: str) -> tuple[dict[str, str], str]:
    """(header rows, the report) of a page `compose_page` wrote; ValueError if it has no header."""
    start, end = page.find("\n\n" + HEADER_START + "\n"), page.find("\n" + HEADER_END + "\n")
    if start < 0 or end < start:
        raise ValueError("no generated header (the page was not written by `python -m ssm_imitation.report --docs`)")
    block = page[start + 2 + len(HEADER_START) + 1:end]
    rows = {}
    for line in block.splitlines():
        cells = table_cells(line)
        if len(cells) == 2 and set(line) - set("|-: "):
            rows[cells[0]] = cells[1]
    return rows, page[:start] + "\n" + page[end + 1 + len(HEADER_END) + 1:]


def table_cells(line: str) -> list[str]:
    """The cells of a Markdown table row (pipes inside backticks or escaped do not split)."""
    cells, cell, code = [], "", False
    body = line.strip()
    body = body[1:] if body.startswith("|") else body
    body = body[:-1] if body.endswith("|") and not body.endswith("\\|") else body
    i = 0
    while i < len(body):
        ch = body[i]
        if ch == "\\" and i + 1 < len(body):
            cell += body[i:i + 2]
            i += 2
            continue
        if ch == "`":
            code = not code
        if ch == "|" and not code:
            cells.append(cell.strip())
            cell = ""
        else:
            cell += ch
        i += 1
    return [*cells, cell.strip()]


def table_problems(text: str) -> list[str]:
    """Every Markdown table of `text` whose separator or rows do not have its header's cell count."""
    problems, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        if lines[i].lstrip().startswith("|") and i + 1 < len(lines) and re.fullmatch(r"\s*\|?[\s:|-]+\|?\s*", lines[i + 1]) \
                and "-" in lines[i + 1]:
            width = len(table_cells(lines[i]))
            j = i + 1
            while j < len(lines) and lines[j].lstrip().startswith("|"):
                n = len(table_cells(lines[j]))
                if n != width:
                    problems.append(f"line {j + 1}: {n} cells in a table of {width} columns: {lines[j][:80]}")
                j += 1
            i = j
        else:
            i += 1
    return problems


def page_problems(page: str) -> list[str]:
    """What is wrong with a results page: a missing or empty header row, a table that does not parse."""
    try:
        rows, body = split_page(page)
    except ValueError as e:
        return [str(e)]
    problems = [f"header row {k!r} is missing or empty" for k in HEADER_ROWS if not rows.get(k)]
    if rows.get("commit") and not re.fullmatch(r"`[0-9a-f]{7,40}(\+changes)?`", rows["commit"]):
        problems.append(f"header commit {rows['commit']!r} is not a commit hash")
    if rows.get("date") and not re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d UTC", rows["date"]):
        problems.append(f"header date {rows['date']!r} is not 'YYYY-MM-DD HH:MM UTC'")
    return problems + table_problems(page)


def figures_of(text: str) -> list[str]:
    """The figures (paths `figures/...`) a page shows."""
    return _IMAGE.findall(text)


def write_page(report_path: Path, docs_dir: Path, command: str, sweep_name: str, runs: int) -> Path:
    """Write `docs_dir/<report's name>` from the report at `report_path` with the header, copy the
    figures it shows into `docs_dir/figures` and remove those no page in `docs_dir` shows."""
    report = report_path.read_text()
    docs_dir.mkdir(parents=True, exist_ok=True)
    page = docs_dir / report_path.name
    for figure in figures_of(report):
        src, dst = report_path.parent / figure, docs_dir / figure
        dst.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(dst) as tmp:
            shutil.copyfile(src, tmp)
    atomic_write_text(page, compose_page(report, header(command, sweep_name, runs)))
    shown = {f for p in docs_dir.glob("*.md") for f in figures_of(p.read_text())}
    for f in sorted((docs_dir / FIGURES).glob("*")) if (docs_dir / FIGURES).is_dir() else []:
        if f.is_file() and f"{FIGURES}/{f.name}" not in shown:
            f.unlink()
    return page
