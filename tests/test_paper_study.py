"""The paper study at scale=quick, end to end: every block runs, the report is built from the
runs alone and rebuilds byte-identically, and a killed study run again redoes no finished run.
Its 37 runs (one object task, one up-down task) take about 1.5 min on the 2-core machine (demos
collected afresh), the longest part of the default test run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ssm_imitation.config import compose
from ssm_imitation.study import study_jobs

REPO = Path(__file__).resolve().parents[1]


def _study(*args, sweep: Path, data: Path, **popen):
    cmd = [sys.executable, "-m", "ssm_imitation", "+experiment=paper", "scale=quick", *args,
           f"hydra.sweep.dir={sweep}"]
    env = {**os.environ, "SSM_IMITATION_DATA": str(data), "PYTHONPATH": str(REPO)}
    return subprocess.Popen(cmd, cwd=sweep.parent, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, **popen)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("paper")
    sweep, data = root / "paper", root / "demos"
    t0 = time.monotonic()
    proc = _study("hydra/launcher=local_parallel", sweep=sweep, data=data)
    _, err = proc.communicate(timeout=900)
    assert proc.returncode == 0, err[-3000:]
    return sweep, data, time.monotonic() - t0


def test_every_job_of_the_quick_study_finishes_and_the_report_rebuilds_the_same(quick_study):
    sweep, _, seconds = quick_study
    jobs = study_jobs(compose(["+experiment=paper", "scale=quick"]).study)
    assert all((sweep / j.name / "metrics.json").is_file() for j in jobs), "a job left no metrics"
    print(f"quick paper study: {len(jobs)} runs in {seconds:.0f} s")
    report = lambda: subprocess.run([sys.executable, "-m", "ssm_imitation.report", str(sweep)], check=True,  # noqa: E731
                                    capture_output=True, text=True, cwd=REPO)
    report()
    first = _files(sweep / "report")
    text = first["paper.md"].decode()
    for section in ("## Summary", "## Table I", "## Table II", "## Fixed A", "## State dimension", "## Gated MLP",
                    "## Execution effects"):
        assert section in text, section
    assert "checks agree with the paper" in text and "figures/fixed_a.png" in text
    report()
    assert _files(sweep / "report") == first  # byte-identical


def test_the_study_draws_a_runs_figures_only_where_its_report_shows_them(quick_study):
    sweep, _, _ = quick_study
    runs = [p for p in sweep.iterdir() if p.is_dir() and not p.name.startswith(".") and p.name != "report"]
    drawn = {p.name for p in runs if any(p.rglob("*.png"))}
    assert drawn == {p.name for p in runs if p.name.startswith("fixed_a-")} and drawn
    assert all((sweep / name / "figures" / "state_response.png").is_file() for name in drawn)
    assert all((p / "metrics.json").is_file() and (p / "online" / "summary.json").is_file()
               for p in runs if p.name.startswith("table2_"))  # the undrawn runs still evaluated


def test_its_results_page_is_the_report_with_a_header(quick_study, tmp_path):
    """`python -m ssm_imitation.report SWEEP --docs DIR`'s page (docs/results/paper.md): the
    report with its header inserted, the figures it shows beside it (written from the report the
    test above built, without drawing the figures again)."""
    from ssm_imitation.report.pages import figures_of, page_problems, split_page, write_page
    from ssm_imitation.report.paper import write_paper_report
    from ssm_imitation.report.study_runs import load_runs

    sweep, _, _ = quick_study
    runs = len(load_runs(sweep))
    report = sweep / "report" / "paper.md"
    if not report.is_file():
        write_paper_report(sweep)
    docs = tmp_path / "results"
    page = write_page(report, docs, f"python -m ssm_imitation.report {sweep.name} --docs results", sweep.name, runs)
    text = page.read_text()
    assert page.name == "paper.md" and page_problems(text) == []
    rows, body = split_page(text)
    assert body == report.read_text() and rows["sweep folder"] == f"`{sweep.name}` ({runs} finished runs)"
    assert figures_of(body) and all((docs / f).is_file() for f in figures_of(body))


def test_a_killed_study_run_again_redoes_no_finished_run(quick_study, tmp_path):
    """Kill a study (one block) once two of its runs finished; run it again: the finished runs are
    untouched (their checkpoints keep their bytes and times) and the others complete."""
    _, data, _ = quick_study  # the demos are collected
    sweep = tmp_path / "paper"
    only = "study.only=[fixed_a]"
    proc = _study(only, sweep=sweep, data=data, start_new_session=True)
    deadline = time.monotonic() + 300
    while len(list(sweep.glob("*/report.md"))) < 2:
        assert proc.poll() is None, "the study ended before it was killed"
        assert time.monotonic() < deadline, "two runs did not finish within 300 s"
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = {p.parent: (p.parent / "model.safetensors").stat().st_mtime_ns for p in sweep.glob("*/report.md")}
    again = _study(only, sweep=sweep, data=data)
    _, err = again.communicate(timeout=600)
    assert again.returncode == 0, err[-3000:]
    assert {d: (d / "model.safetensors").stat().st_mtime_ns for d in done} == done
    assert len(list(sweep.glob("*/report.md"))) == len(study_jobs(compose(["+experiment=paper", "scale=quick", only]).study))


def test_the_pace_of_a_row_pools_its_seeds_and_skips_trials_that_never_reached_a_phase(tmp_path):
    from ssm_imitation.report.paper import _pace
    from ssm_imitation.report.study_runs import StudyRun

    runs = []
    for seed, rows in enumerate((["3.0,4.0,", "5.0,,"], ["4.5,6.0,9.0"])):
        folder = tmp_path / f"run{seed}"
        (folder / "online").mkdir(parents=True)
        (folder / "online" / "trials.csv").write_text("t_reached,t_grasped,t_released\n" + "\n".join(rows) + "\n")
        runs.append(StudyRun(folder.name, folder, (), {}, {}))
    pace = _pace(runs)
    assert list(pace) == ["reached", "grasped", "released"]  # the phases' order, not alphabetical
    assert pace == {"reached": (4.5, 3), "grasped": (5.0, 2), "released": (9.0, 1)}
    assert _pace([StudyRun("none", tmp_path / "none", (), {}, {})]) == {}  # a run without trials


def test_the_misalignment_table_pools_a_rows_seeds_and_skips_runs_without_the_record(tmp_path):
    from ssm_imitation.report.paper import Report, _by_misalignment, _misaligned
    from ssm_imitation.report.study_runs import StudyRun

    def run(seed, parts, row="replay_mean"):
        online = {"successes": sum(k for k, _ in parts or []), "trials": 20}
        if parts is not None:
            online["success_by_misalignment"] = parts
        return StudyRun(f"t2-{seed}", tmp_path, (f"+experiment/table2_row={row}",),
                        {"task": {"name": "case_loading"}, "train": {"seed": seed}}, {"online": online})

    seeds = [run(0, [[5, 7], [1, 7], [0, 6]]), run(1, [[6, 7], [2, 7], [1, 6]])]
    assert _misaligned(seeds) == [[11, 14], [3, 14], [1, 12]]
    assert _misaligned(seeds + [run(2, None)]) is None  # a run recorded before the split
    rep = Report(tmp_path)
    _by_misalignment(rep, seeds, ["replay_mean"], ["case_loading", "cup_placing"])
    text = "\n".join(rep.lines)
    assert "| blind replay of the mean demonstration | case loading | 11/14 | 3/14 | 1/12 |" in text
    assert "cup placing" not in text.split("| model |")[1]  # a task without runs has no row
