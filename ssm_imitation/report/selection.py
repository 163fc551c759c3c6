"""The selection protocol's report: each encoder's candidates on the validation trials, its choice,
and the effect of each robustness measure alone.

`write_selection_report(sweep_dir)` reads a `+experiment=select` sweep folder and writes
`report/selection.md`. The choice per encoder: the candidate with the most validation successes
over both tasks (and over the training seeds, where its block sweeps `train.seed`); a tie goes to
the one whose validation trials got further in the task (the mean index of the furthest phase
reached, `evaluate.online.phase_tally`), then to the lower mean best validation loss
(demonstrations held out of training; comparable only within one objective). No test trial is
read.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from ssm_imitation.files import atomic_write_text
from ssm_imitation.report.study_runs import StudyRun, load_runs

ENCODERS = ("mamba", "lstm", "transformer_full", "transformer_w20", "bi_act", "mamba_paper")
WIDTH = {"mamba": "model.d_model", "lstm": "model.hidden", "transformer_full": "model.d_model",
         "transformer_w20": "model.d_model", "bi_act": "model.d_model", "mamba_paper": "model.d_model"}
BLOCK_ENCODER = {"mamba_paper_pick": "mamba_paper"}  # blocks whose candidates compete in another block's choice
TASKS = ("cup_placing", "case_loading")
SWEPT = ("model.dropout", "objective", "objective.chunk", "robust", "pick")  # what a grid varies besides the width
PAPER_GRIDS = ENCODERS[:4]  # the grids whose run at the paper's width, dropout and objective is the effect table's "none"


def _candidate(r: StudyRun, encoder: str) -> tuple[str, ...]:
    """The candidate's own overrides (what the grid varies), without the task; `pick=none` (a
    block's way of saying it does not pick) left out."""
    keys = (WIDTH[encoder], *SWEPT)
    given = (f"{k}={r.override(k)}" for k in keys if r.override(k) is not None)
    return tuple(o for o in given if o != "pick=none")


PROGRESS = ("none", "reached", "grasped", "lifted", "carried", "placed", "released")  # furthest phase, in order


def _progress(r: StudyRun) -> float:
    """The mean index (0 none .. 6 released) of the furthest phase the run's trials reached (0 without tally)."""
    tally = (r.metrics.get("online") or {}).get("phases") or {}
    n = sum(tally.values())
    return sum(PROGRESS.index(p) * k for p, k in tally.items() if p in PROGRESS) / n if n else 0.0


def _success(runs: list[StudyRun]) -> tuple[int, int]:
    """Successes and trials, summed over `runs` (one per training seed the block sweeps)."""
    o = [r.metrics.get("online") or {} for r in runs]
    return sum(int(x.get("successes") or 0) for x in o), sum(int(x.get("trials") or 0) for x in o)


def choices(runs: list[StudyRun]) -> dict[str, dict]:
    """Per encoder: its candidates' validation results (per task, the runs of every training seed
    the block sweeps) and the chosen one (see the module docstring)."""
    out = {}
    for enc in ENCODERS:
        table: dict[tuple, dict] = defaultdict(lambda: defaultdict(list))
        for r in runs:
            if BLOCK_ENCODER.get(r.block, r.block) == enc and r.metrics.get("online", {}).get("split") == "validation":
                table[_candidate(r, enc)][r.task].append(r)
        if not table:
            continue

        def score(cand):
            by_task = table[cand]
            wins = sum(_success(by_task[t])[0] for t in TASKS if t in by_task)
            every = [r for rs in by_task.values() for r in rs]
            loss = float(np.mean([r.metrics["train"]["best_val_loss"] for r in every]))
            return -wins, -float(np.mean([_progress(r) for r in every])), loss

        ranked = sorted(table, key=score)
        seeds = {len(rs) for c in table for rs in table[c].values()}
        out[enc] = {"candidates": {c: dict(table[c]) for c in ranked}, "chosen": ranked[0],
                    "complete": all(len(table[c]) == len(TASKS) for c in table) and len(seeds) == 1}
    return out


def write_selection_report(sweep_dir: str | Path, out: str | Path | None = None) -> Path:
    """Build `<sweep_dir>/report/selection.md` (or `<out>/selection.md`) from the finished runs;
    returns its path."""
    sweep_dir = Path(sweep_dir)
    runs = load_runs(sweep_dir)
    if not runs:
        raise FileNotFoundError(f"no finished runs (config.yaml and metrics.json) under {sweep_dir}")
    lines = ["# Selection protocol", "",
             f"Built by `python -m ssm_imitation.report {sweep_dir.name}` from {len(runs)} finished runs. Candidates "
             "are judged by closed-loop success on validation trials (seeds of their own, disjoint from the test "
             "trials and the demonstrations); ties go to the trials that got further (the mean furthest phase), "
             "then to the lower best validation loss. A candidate that picks its weights by validation trials "
             "(`pick=validation`) is judged on the validation trials after the pick's own (`evaluate.first_trial`). "
             "The choice is the first row.", ""]
    chosen = choices(runs)
    for enc, c in chosen.items():
        scenes = sorted({(r.config.get("scene") or {}).get("name", "varied") for by in c["candidates"].values()
                         for rs in by.values() for r in rs})
        seeds = sorted({r.override("train.seed") for by in c["candidates"].values() for rs in by.values() for r in rs}
                       - {None})
        per_seed = f", at training seeds {', '.join(seeds)} (each cell summed over them)" if len(seeds) > 1 else ""
        lines += [f"## {enc}", "", f"Validation trials on the {' and '.join(scenes)} scene{per_seed}.", "",
                  "| candidate | " + " | ".join(f"{t} (validation)" for t in TASKS)
                  + " | furthest phase (mean, 0-6) | best validation loss (mean) | spectral radius (cup / case) "
                  "| angle gain (cup / case) |", "|---|" + "---|" * len(TASKS) + "---|---|---|---|"]
        for cand, by_task in c["candidates"].items():
            every = [r for rs in by_task.values() for r in rs]
            cells = [f"{_success(by_task[t])[0]}/{_success(by_task[t])[1]}" if t in by_task else "–" for t in TASKS]
            loss = np.mean([r.metrics["train"]["best_val_loss"] for r in every])
            progress = np.mean([_progress(r) for r in every])
            loop = [" / ".join(_loop_cell(by_task.get(t, []), m) for t in TASKS) for m in ("radius", "angle")]
            mark = " **(chosen)**" if cand == c["chosen"] else ""
            lines.append(f"| `{' '.join(cand)}`{mark} | " + " | ".join(cells) + f" | {progress:.2f} | {loss:.4f} | "
                         + " | ".join(loop) + " |")
        if not c["complete"]:
            lines.append("\n(some candidates lack a task: the study has not finished)")
        lines.append("")
    x1 = _x1_widths(runs)
    effects = [r for r in runs if (r.block.endswith("_effect") or (r.block in PAPER_GRIDS and _is_paper_width(r, x1)))
               and (r.metrics.get("online") or {}).get("successes") is not None]
    if effects:
        lines += ["## Each robustness measure alone", "",
                  "At each encoder's paper width and dropout (robust=none and all from the grid above); validation "
                  "successes per task, and on the first test demos' inputs the closed loop's spectral radius "
                  "(median over probed steps) and its angle gain (how much of a follower's angle disturbance the "
                  "next command passes on, median over the axes; near 1: a policy that copies the follower).", "",
                  "| encoder | measure | " + " | ".join(TASKS) + " | spectral radius (cup / case) | angle gain (cup / case) |",
                  "|---|---|" + "---|" * len(TASKS) + "---|---|"]
        table: dict[tuple[str, str], dict] = defaultdict(dict)
        for r in effects:
            table[r.block.removesuffix("_effect"), r.override("robust") or "none"][r.task] = r
        for enc in ENCODERS:
            for measure in ("none", "noise", "bound", "dropout", "dart", "feedback", "all"):
                by_task = table.get((enc, measure))
                if not by_task:
                    continue
                cells = [f"{_success([by_task[t]])[0]}/{_success([by_task[t]])[1]}" if t in by_task else "–" for t in TASKS]
                loop = [" / ".join(f"{by_task[t].loop()[m]:.2f}" if t in by_task else "–" for t in TASKS)
                        for m in ("radius", "angle")]
                lines.append(f"| {enc} | {measure} | " + " | ".join(cells + loop) + " |")
        lines.append("")
    out = sweep_dir / "report" if out is None else Path(out)
    return atomic_write_text(out / "selection.md", "\n".join(lines) + "\n")


def _loop_cell(runs: list[StudyRun], measure: str) -> str:
    """The runs' loop measure ("radius", "angle"), the median over their training seeds, to two
    decimals; "–" where none was probed."""
    v = [x for x in (r.loop()[measure] for r in runs) if not np.isnan(x)]
    return f"{float(np.median(v)):.2f}" if v else "–"


def _x1_widths(runs: list[StudyRun]) -> dict[str, str]:
    """Each encoder block's x1 width, the smallest its grid sweeps (the grid's x1 is the paper's width)."""
    swept: dict[str, set[int]] = defaultdict(set)
    for r in runs:
        if r.block in ENCODERS and r.override(WIDTH[r.block]) is not None:
            swept[r.block].add(int(r.override(WIDTH[r.block])))
    return {enc: str(min(widths)) for enc, widths in swept.items()}


def _is_paper_width(r: StudyRun, x1: dict[str, str]) -> bool:
    """A grid run at the paper's width (not overridden, or overridden to its block's x1), dropout 0.25
    and objective (absolute targets)."""
    return (r.override(WIDTH[r.block]) in (None, x1.get(r.block)) and r.override("model.dropout") == "0.25"
            and r.override("objective") in (None, "absolute"))
