"""The paper report: every analysis of the paper study beside the paper's numbers, with a verdict.

`write_paper_report(sweep_dir)` reads the finished runs of a `+experiment=paper` (or `table2`)
sweep folder and writes `report/paper.md` with its figures. Every number attributed to the paper
comes from `paper_numbers.yaml`. Each table has an agreement column by a stated rule, and the
summary lists the verdicts; nothing in it is written by hand. Rebuilt from the same runs, the
report is byte-identical.

Rules:
- Table I (offline RMSE, mean +- std over training seeds): the simulated robot's units and data
  are not the paper's, so the absolute errors are not compared; per task the ordering of the four
  models is ("ordering agrees" when it is the paper's, else "ordering differs").
- Table II (k of 20 per seed, pooled, 95 % interval over seeds and trials): "within interval"
  when the paper's rate lies in our interval, else "disagrees".
- Claims of the text: each has its rule next to it in the report.
"""

from __future__ import annotations

import csv
import io
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
import yaml

from ssm_imitation.files import atomic_path, atomic_write_text
from ssm_imitation.report.stats import mean_std, seed_bootstrap_interval
from ssm_imitation.report.study_runs import StudyRun, load_runs

PAPER = yaml.safe_load((Path(__file__).with_name("paper_numbers.yaml")).read_text())
REPORT_DIR = "report"
FIGURES = "figures"
TASK_TITLES = {"up_down_repetitive": "up-down (repetitive)", "up_down_twice": "up-down (twice)",
               "cup_placing": "cup placing", "case_loading": "case loading"}
# Table I rows: the runs that give them (the Table II rows of the same training; the LPF acts at execution)
TABLE1_ROWS = {"+experiment/table1_row": {r: r for r in PAPER["table1"]["rows"]},
               "+experiment/table2_row": {"mamba_w20": "mamba_w20", "transformer_full_lpf": "transformer_full",
                                          "transformer_w20_lpf": "transformer_w20", "lstm_w20": "lstm_w20"}}
TABLE2_LABELS = {**{k: v["label"] for k, v in PAPER["table2"]["rows"].items()},
                 "mamba_w20_absolute": "Mamba (w=20), the paper's absolute targets",
                 "lstm_w20": "LSTM (w=20) (not in the paper's table)",
                 "mamba_selected": "Mamba (w=20), selected", "lstm_selected": "LSTM (w=20), selected",
                 "transformer_full_selected": "Transformer (w=T), selected",
                 "transformer_w20_selected": "Transformer (w=20), selected",
                 "bi_act_selected": "Bi-ACT: Transformer (w=T) with chunks, selected (not in the paper's table)",
                 "replay_demo": "blind replay of a training demonstration",
                 "replay_mean": "blind replay of the mean demonstration"}
# a selected row stands beside the paper's row of the same encoder (the paper's figure, its verdict)
PAPER_ROW = {"mamba_selected": "mamba_w20", "mamba_w20_absolute": "mamba_w20",
             "transformer_full_selected": "transformer_full_lpf", "transformer_w20_selected": "transformer_w20_lpf"}
SCENES = {"varied": "the default varied scene (it needs feedback)", "fixed": "the paper's fixed scene"}
FEEDBACK_SCENES = ("varied",)  # the scenes a blind motion cannot meet: Table II splits their trials by misalignment
VERDICTS = ("agrees", "does not agree")


def _pm(values, digits: int = 3) -> str:
    if not values:
        return "–"
    m, s = mean_std(values)
    return f"{m:.{digits}f}" + ("" if s is None else f" ± {s:.{digits}f}")


def _save(fig, path: Path) -> None:
    """A PNG without a time stamp (the same runs give the same bytes)."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)


def _figure(name: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matplotlib.rcParams["svg.hashsalt"] = "ssm_imitation"
    return plt


class Report:
    """The sections of paper.md, the verdicts for the summary, and the figures' folder."""

    def __init__(self, out: Path):
        self.out, self.lines, self.verdicts = out, [], []
        (out / FIGURES).mkdir(parents=True, exist_ok=True)

    def add(self, *lines: str) -> None:
        self.lines.extend(lines)

    def verdict(self, claim: str, agrees: bool, detail: str) -> str:
        v = VERDICTS[0] if agrees else VERDICTS[1]
        self.verdicts.append((claim, v, detail))
        return v

    def figure(self, name: str, paper: str, fig) -> None:
        _save(fig, self.out / FIGURES / name)
        self.add(f"![{name}]({FIGURES}/{name})", "", f"*The paper's figure:* {paper}", "")

    def copy_figure(self, src: Path, name: str, paper: str) -> None:
        if src.is_file():
            with atomic_path(self.out / FIGURES / name) as tmp:
                shutil.copyfile(src, tmp)
            self.add(f"![{name}]({FIGURES}/{name})", "", f"*The paper's figure:* {paper}", "")


# ---------------------------------------------------------------- Table I


def table1(rep: Report, runs: list[StudyRun]) -> None:
    cells: dict[tuple[str, str], list[float]] = defaultdict(list)
    for r in runs:
        if scene_of(r) != "varied":  # (the object tasks' Table II runs on the fixed scene have other demos)
            continue
        for key, rows in TABLE1_ROWS.items():
            row = rows.get(r.override(key) or "")
            if row and "offline" in r.metrics:
                cells[row, r.task].append(r.metrics["offline"]["rmse"]["mean"])
    if not cells:
        return
    t1 = PAPER["table1"]
    tasks = [t for t in t1["tasks"] if any((row, t) in cells for row in t1["rows"])]
    rep.add("## Table I: offline RMSE", "",
            f"Angles (rad) and torques (N·m) together; ours: mean ± std over training seeds of the mean over the "
            f"test demonstrations; the paper's ({t1['where']}): mean ± std over its test trials. The units and the "
            "robot differ, so the values are not compared; the rule compares, per task, the order of the four models.",
            "", "| model | " + " | ".join(f"{TASK_TITLES[t]}: paper | ours" for t in tasks) + " |",
            "|---|" + "---|---|" * len(tasks))
    for row, spec in t1["rows"].items():
        parts = []
        for t in tasks:
            i = t1["tasks"].index(t)
            parts += [f"{spec['mean'][i]:.3f} ± {spec['std'][i]:.3f}", _pm(cells.get((row, t)))]
        rep.add(f"| {spec['label']} | " + " | ".join(parts) + " |")
    rep.add("", "| task | paper's order (best first) | ours | verdict |", "|---|---|---|---|")
    for t in tasks:
        rows = [row for row in t1["rows"] if cells.get((row, t))]
        i = t1["tasks"].index(t)
        paper = sorted(rows, key=lambda row: t1["rows"][row]["mean"][i])
        ours = sorted(rows, key=lambda row: float(np.mean(cells[row, t])))
        v = rep.verdict(f"Table I order of the models, {TASK_TITLES[t]}", paper == ours,
                        " < ".join(t1["rows"][row]["label"] for row in ours))
        rep.add(f"| {TASK_TITLES[t]} | {' < '.join(t1['rows'][r]['label'] for r in paper)} | "
                f"{' < '.join(t1['rows'][r]['label'] for r in ours)} | {'ordering agrees' if v == VERDICTS[0] else 'ordering differs'} |")
    rep.add("")


# ---------------------------------------------------------------- Table II


def _online(runs: list[StudyRun], row: str, task: str) -> list[StudyRun]:
    return sorted((r for r in runs if r.override("+experiment/table2_row") == row and r.task == task
                   and r.metrics.get("online", {}).get("successes") is not None), key=lambda r: r.seed)


def _pooled(rs: list[StudyRun]) -> tuple[int, int, tuple[float, float]]:
    k = [r.metrics["online"]["successes"] for r in rs]
    n = [r.metrics["online"]["trials"] for r in rs]
    return sum(k), sum(n), seed_bootstrap_interval(k, n)


def _tally(rs: list[StudyRun], key: str) -> str:
    total: dict[str, int] = defaultdict(int)
    for r in rs:
        for k, v in (r.metrics["online"].get(key) or {}).items():
            total[k] += v
    return ", ".join(f"{k} {v}" for k, v in total.items() if v) or "–"


def _pace(rs: list[StudyRun]) -> dict[str, tuple[float, int] | None]:
    """Phase -> (median first time s, how many trials reached it; None: none did), pooled over the runs `rs`."""
    times: dict[str, list[float]] = defaultdict(list)
    for r in rs:
        for phase, ts in r.phase_times().items():
            times[phase] += ts
    return {p: (float(np.median(ts)), len(ts)) if ts else None for p, ts in times.items()}


def _misaligned(rs: list[StudyRun]) -> list[list[int]] | None:
    """[successes, trials] per third of the trials by the scene's misalignment (least first), summed
    over the runs `rs`; None where a run recorded none (runs from before the record)."""
    parts = [r.metrics["online"].get("success_by_misalignment") for r in rs]
    if not parts or any(p is None or len(p) != len(parts[0]) for p in parts):
        return None
    return [[sum(p[i][0] for p in parts), sum(p[i][1] for p in parts)] for i in range(len(parts[0]))]


def _by_misalignment(rep: Report, runs: list[StudyRun], rows: list[str], tasks: list[str]) -> None:
    """The table of `_misaligned` per row and task (nothing where no run recorded the split)."""
    cells = {(row, t): _misaligned(_online(runs, row, t)) for row in rows for t in tasks}
    if not any(cells.values()):
        return
    rep.add("", "Success by the scene's misalignment (pooled over seeds): each run's test trials in thirds by how "
            "far the target lies from where a motion aimed at the nominal places brings the object (the larger "
            "of the x and y offsets, `misalignment_mm` in `online/trials.csv`); every run draws the same scenes. "
            "A policy that feels nothing succeeds where the scene matches the motion it replays, mostly in one "
            "third (the least misaligned for the mean motion); one that uses the feedback succeeds in every third.",
            "", "| model | task | least misaligned third | middle third | most misaligned third |", "|---|---|---|---|---|")
    for (row, t), parts in cells.items():
        if parts:
            rep.add(f"| {TABLE2_LABELS[row]} | {TASK_TITLES[t]} | " + " | ".join(f"{k}/{n}" for k, n in parts) + " |")


def scene_of(r: StudyRun) -> str:
    """The scene option a run was trialled on (runs recorded before the scene group: varied)."""
    return (r.config.get("scene") or {}).get("name", "varied")


def table2(rep: Report, runs: list[StudyRun]) -> None:
    """Table II, one section per scene (the varied one first)."""
    for scene in SCENES:
        table2_scene(rep, [r for r in runs if scene_of(r) == scene], scene)


def table2_scene(rep: Report, runs: list[StudyRun], scene: str) -> None:
    t2 = PAPER["table2"]
    rows = [row for row in TABLE2_LABELS if any(_online(runs, row, t) for t in t2["tasks"])]
    if not rows:
        return
    rep.add(f"## Table II: closed-loop success, {scene} scene", "",
            f"On {SCENES[scene]}. Successes of {t2['trials']} test trials per training seed, the pooled rate and "
            "its 95 % interval (a bootstrap over seeds and trials, never narrower than the pooled Wilson interval). "
            "Rule: \"within interval\" when the paper's rate lies in ours. The paper ran a real CRANE-X7 on its "
            "fixed scene; the varied scene draws, per trial, what the arm meets on contact (docs/robot-and-tasks.md, "
            "\"A benchmark that needs feedback\").",
            "",
            "| model | " + " | ".join(f"{TASK_TITLES[t]}: paper | ours per seed | pooled [95 %] | verdict"
                                       for t in t2["tasks"]) + " |",
            "|---|" + "---|---|---|---|" * len(t2["tasks"]))
    for row in rows:
        parts = []
        for j, t in enumerate(t2["tasks"]):
            rs = _online(runs, row, t)
            if not rs:
                parts += ["–"] * 4
                continue
            k, n, (lo, hi) = _pooled(rs)
            per_seed = ", ".join(f"{r.metrics['online']['successes']}/{r.metrics['online']['trials']}" for r in rs)
            paper = t2["rows"].get(PAPER_ROW.get(row, row), {}).get("successes")
            verdict = "–"
            if paper is not None:
                rate = paper[j] / t2["trials"]
                verdict = "within interval" if lo <= rate <= hi else "disagrees"
                rep.verdict(f"Table II ({scene} scene), {TASK_TITLES[t]}: {TABLE2_LABELS[row]}", verdict == "within interval",
                            f"paper {paper[j]}/{t2['trials']}, ours {k}/{n} [{lo:.2f}, {hi:.2f}]")
            parts += [f"{paper[j]}/{t2['trials']}" if paper else "–", per_seed, f"{k}/{n} [{lo:.2f}, {hi:.2f}]", verdict]
        rep.add(f"| {TABLE2_LABELS[row]} | " + " | ".join(parts) + " |")
    rep.add("", "Where the trials ended (pooled over seeds): failure kinds, the furthest task phase reached, and, "
            "seed by seed, the closed loop's spectral radius (median over the probed steps of the first test "
            "demos; above 1 a disturbance grows from period to period) and its channel gains (how much of a "
            "follower's angle or torque disturbance the next command passes on; median over the axes of the "
            "per-axis medians; an angle gain near 1 is a policy that copies the follower):", "",
            "| model | task | failure kinds | furthest phase | spectral radius per seed | angle gain per seed "
            "| torque gain per seed |", "|---|---|---|---|---|---|---|")
    for row in rows:
        for t in t2["tasks"]:
            rs = _online(runs, row, t)
            if rs:
                cells = [", ".join("–" if np.isnan(r.loop()[m]) else f"{r.loop()[m]:.2f}" for r in rs)
                         for m in ("radius", "angle", "torque")]
                rep.add(f"| {TABLE2_LABELS[row]} | {TASK_TITLES[t]} | {_tally(rs, 'failures')} | {_tally(rs, 'phases')} "
                        f"| " + " | ".join(cells) + " |")
    if scene in FEEDBACK_SCENES:
        _by_misalignment(rep, runs, rows, t2["tasks"])
    pace = {(row, t): _pace(_online(runs, row, t)) for row in rows for t in t2["tasks"]}
    phases = list(dict.fromkeys(p for times in pace.values() for p in times))
    if phases:
        rep.add("", "How fast the trials went (pooled over seeds): the median time (s) at which the trials that "
                "reached a phase first reached it, and in brackets how many did. A policy that succeeds moves at "
                "about the demonstrations' pace (the blind replays'; a row at 4x speed runs four times faster by "
                "design); a slower one reaches each phase later.", "",
                "| model | task | " + " | ".join(phases) + " |", "|---|---|" + "---|" * len(phases))
        for (row, t), times in pace.items():
            if times:
                rep.add(f"| {TABLE2_LABELS[row]} | {TASK_TITLES[t]} | "
                        + " | ".join(f"{times[p][0]:.1f} ({times[p][1]})" if times.get(p) else "–" for p in phases) + " |")
    rep.add("")
    plt = _figure("table2")
    fig, axes = plt.subplots(1, len(t2["tasks"]), figsize=(6 * len(t2["tasks"]), 0.45 * len(rows) + 1.5), squeeze=False)
    for ax, (j, t) in zip(axes[0], enumerate(t2["tasks"])):
        for i, row in enumerate(rows):
            rs = _online(runs, row, t)
            if not rs:
                continue
            k, n, (lo, hi) = _pooled(rs)
            ax.errorbar(k / n, i, xerr=[[k / n - lo], [hi - k / n]], fmt="o", color="tab:blue", capsize=3)
            paper = t2["rows"].get(PAPER_ROW.get(row, row), {}).get("successes")
            if paper:
                ax.plot(paper[j] / t2["trials"], i, "x", color="tab:red", ms=9)
        ax.set(yticks=range(len(rows)), yticklabels=[TABLE2_LABELS[r] for r in rows] if j == 0 else [], xlim=(-0.05, 1.05),
               title=TASK_TITLES[t], xlabel="success rate (blue: ours, 95 %; red x: the paper)")
        ax.invert_yaxis()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    rep.figure(f"table2_{scene}.png", f"{t2['where']} is a table of k/20 per model on the real robot (red crosses).", fig)


# ---------------------------------------------------------------- the analyses of section IV-B


def _by(runs: list[StudyRun], block: str, key) -> dict:
    out: dict = defaultdict(list)
    for r in runs:
        if r.block == block and "offline" in r.metrics:
            out[key(r)].append(r)
    return dict(out)


def _rmse(rs: list[StudyRun]) -> list[float]:
    return [r.metrics["offline"]["rmse"]["mean"] for r in rs]


def fixed_a(rep: Report, runs: list[StudyRun]) -> None:
    groups = _by(runs, "fixed_a", lambda r: r.config["a_init"]["name"])
    if not groups:
        return
    order = [n for n in ("fixed_0.1", "fixed_0.5", "fixed_2.5", "fixed_12.5", "learned") if n in groups]
    text = PAPER["text"]
    rep.add("## Fixed A (section IV-B)", "",
            "Mamba w=20 on cup placing, A fixed at a geometric sequence (ratio 0.4) from the minimum, or learned "
            "(initial -1). RMSE as in Table I, mean ± std over seeds; the state h's spread over time and between "
            "trials at the same time (test demos), mean over seeds.", "",
            "| A | RMSE | h: std over time | h: std between trials | A per state axis after training (seed 0) |",
            "|---|---|---|---|---|")
    for name in order:
        rs = groups[name]
        sr = [r.metrics["offline"].get("state_response") or {} for r in rs]
        a = (sorted(rs, key=lambda r: r.seed)[0].metrics["offline"].get("state_response") or {}).get("a_per_axis", {})
        rep.add(f"| {name} | {_pm(_rmse(rs))} | {_pm([s['std_over_time'] for s in sr if s], 3)} | "
                f"{_pm([s['std_between_trials'] for s in sr if s and s.get('std_between_trials') is not None], 3)} | "
                f"{', '.join(f'{v:.2f}' for v in a.get('mean', []))} |")
    m = {n: float(np.mean(_rmse(groups[n]))) for n in order}
    lines = [""]
    if {"fixed_0.1", "fixed_0.5", "fixed_2.5", "fixed_12.5"} <= set(m):
        inner, outer = min(m["fixed_0.5"], m["fixed_2.5"]), min(m["fixed_0.1"], m["fixed_12.5"])
        v = rep.verdict("fixed A: an appropriate range predicts better than too large or too small", inner < outer,
                        f"best of -0.5, -2.5: {inner:.3f}; best of -0.1, -12.5: {outer:.3f}")
        line = (f"- *{text['fixed_a']['claim']}* ({text['fixed_a']['where']}). Rule: the better of the minima -0.5 "
                f"and -2.5 has a lower mean RMSE than both -0.1 and -12.5 (and, second check, than learned). Ours: "
                f"{inner:.3f} against {outer:.3f}: **{v}**")
        if "learned" in m:
            w = rep.verdict("fixed A better than learned A", inner < m["learned"],
                            f"{inner:.3f} vs learned {m['learned']:.3f}")
            line += f"; against learned {m['learned']:.3f}: **{w}**"
        lines.append(line + f". The paper's learned A: {text['learned_a_rmse']['mean']} ± {text['learned_a_rmse']['std']}.")
        spread = {n: float(np.mean([(r.metrics["offline"].get("state_response") or {}).get("std_between_trials") or 0.0
                                    for r in groups[n]])) for n in order}
        ok = min(spread["fixed_0.5"], spread["fixed_2.5"]) > max(spread["fixed_0.1"], spread["fixed_12.5"])
        v = rep.verdict("fixed A: the state spreads between trials most at -0.5 and -2.5", ok,
                        ", ".join(f"{n} {spread[n]:.3g}" for n in order))
        lines.append(f"- *{text['state_spread']['claim']}* ({text['state_spread']['where']}). Rule: the between-trial "
                     f"std of h at -0.5 and -2.5 both exceed those at -0.1 and -12.5. Ours: "
                     f"{', '.join(f'{n} {spread[n]:.3g}' for n in order)}: **{v}**.")
    if "learned" in groups:
        a = [np.mean((r.metrics["offline"].get("state_response") or {}).get("a_per_axis", {}).get("mean", [np.nan]))
             for r in groups["learned"]]
        drift = float(np.nanmean(a))
        v = rep.verdict("learned A stays near its initial -1", abs(drift - text["learned_a_stays"]["initial"]) < 0.25,
                        f"mean learned A {drift:.3f}")
        lines.append(f"- *{text['learned_a_stays']['claim']}* ({text['learned_a_stays']['where']}). Rule: the mean "
                     f"learned A is within 0.25 of -1. Ours: {drift:.3f}: **{v}**.")
    rep.add(*lines, "")
    plt = _figure("fixed_a")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    fixed = [n for n in order if n != "learned"]
    xs = [float(n.split("_")[1]) for n in fixed]
    ys = [mean_std(_rmse(groups[n])) for n in fixed]
    ax.errorbar(xs, [y for y, _ in ys], yerr=[s or 0.0 for _, s in ys], fmt="o-", capsize=3, label="A fixed")
    if "learned" in groups:
        y, s = mean_std(_rmse(groups["learned"]))
        ax.axhline(y, color="tab:red", ls=":", label="A learned")
        if s:
            ax.axhspan(y - s, y + s, color="tab:red", alpha=0.1)
    ax.set(xscale="log", xlabel="-(minimum of A)", ylabel="RMSE (rad and N·m)", title="RMSE of fixed A matrices")
    ax.legend()
    rep.figure("fixed_a.png", "RMSE against the fixed A's minimum, U-shaped, the learned A as a red dotted line "
                              f"at {text['learned_a_rmse']['mean']}.", fig)
    for name in order:
        first = sorted(groups[name], key=lambda r: r.seed)[0]
        rep.copy_figure(first.folder / "figures" / "state_response.png", f"state_response_{name}.png",
                        f"time responses of h for A {name} (seed {first.seed}): the paper shows h over a cup-placing "
                        "trial with the task's events (posture, approach, grasp, release) marked.")


def _curve(run: StudyRun) -> dict[str, np.ndarray]:
    rows = list(csv.DictReader(io.StringIO((run.folder / "loss_curve.csv").read_text())))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("epoch", "train_loss", "val_loss")}


def state_dim(rep: Report, runs: list[StudyRun]) -> None:
    groups = _by(runs, "state_dim", lambda r: int(r.config["model"]["d_state"]))
    if not groups:
        return
    dims = sorted(groups)
    text = PAPER["text"]["state_dim"]
    rep.add("## State dimension (section IV-B)", "",
            "Mamba w=20 on cup placing over d_state; the validation loss is on demonstrations held out of the "
            "training set (the test demos are never used in training), mean over seeds.", "",
            "| d_state | test RMSE | best validation loss (normalised MSE) |", "|---|---|---|")
    for d in dims:
        rep.add(f"| {d} | {_pm(_rmse(groups[d]))} | {_pm([r.metrics['train']['best_val_loss'] for r in groups[d]], 4)} |")
    m = {d: mean_std(_rmse(groups[d])) for d in dims}
    if {1, 4, 8, 16} <= set(m):
        drop = m[1][0] - m[4][0] > max(m[1][1] or 0.0, m[4][1] or 0.0)
        flat = abs(m[8][0] - m[16][0]) <= max(m[8][1] or 0.0, m[16][1] or 0.0)
        v = rep.verdict("state dimension: the error falls with d_state, then levels off", drop and flat,
                        f"d 1 {m[1][0]:.3f}, 4 {m[4][0]:.3f}, 8 {m[8][0]:.3f}, 16 {m[16][0]:.3f}")
        rep.add("", f"- *{text['claim']}* ({text['where']}). Rule: the RMSE at d_state 1 exceeds that at 4 by more "
                    f"than their seed std, and 8 and 16 differ by less than theirs. Ours: {m[1][0]:.3f}, {m[4][0]:.3f}, "
                    f"{m[8][0]:.3f}, {m[16][0]:.3f}: **{v}**.")
    rep.add("")
    plt = _figure("state_dim")
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharey=True)
    for d, colour in zip(dims, plt.cm.viridis(np.linspace(0, 0.9, len(dims)))):
        curves = [_curve(r) for r in groups[d] if (r.folder / "loss_curve.csv").is_file()]
        if not curves:
            continue
        n = min(len(c["epoch"]) for c in curves)
        for ax, key in zip(axes, ("train_loss", "val_loss")):
            ax.plot(curves[0]["epoch"][:n], np.mean([c[key][:n] for c in curves], axis=0), color=colour, label=f"d_state {d}")
    for ax, title in zip(axes, ("training loss", "validation loss")):
        ax.set(yscale="log", xlabel="epoch", title=title)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("MSE (normalised)")
    axes[1].legend(fontsize=8)
    rep.figure("state_dim.png", "training and test loss against the epoch for several SSM dimensionalities: higher "
                                "dimensions learn faster, with no gain beyond some dimension.", fig)


def gmlp(rep: Report, runs: list[StudyRun]) -> None:
    groups = _by(runs, "gmlp", lambda r: (int(r.config["model"]["d_state"]), bool(r.config["model"]["gmlp"])))
    if not groups:
        return
    dims = sorted({d for d, _ in groups})
    text = PAPER["text"]["gmlp"]
    rep.add("## Gated MLP (section IV-B)", "",
            "Mamba w=20 on cup placing with 16 training and 8 test demonstrations, without and with the gated "
            "branch, mean ± std over seeds. Rule (the paper's claim): at d_state <= 4, without has a lower mean "
            "RMSE than with, by more than the larger seed std; at >= 6 the two differ by less than it.", "",
            "| d_state | without gMLP | with gMLP | verdict |", "|---|---|---|---|")
    for d in dims:
        off, on = _rmse(groups.get((d, False), [])), _rmse(groups.get((d, True), []))
        verdict = "–"
        if off and on:
            (mo, so), (mn, sn) = mean_std(off), mean_std(on)
            tol = max(so or 0.0, sn or 0.0)
            ok = (mn - mo > tol) if d <= 4 else (abs(mn - mo) <= tol)
            verdict = rep.verdict(f"gMLP at d_state {d}", ok, f"without {mo:.3f}, with {mn:.3f}")
        rep.add(f"| {d} | {_pm(off)} | {_pm(on)} | {verdict} |")
    rep.add("", f"*{text['claim']}* ({text['where']}).", "")
    plt = _figure("gmlp")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for flag, label in ((False, "without gMLP"), (True, "with gMLP")):
        ds = [d for d in dims if groups.get((d, flag))]
        ys = [mean_std(_rmse(groups[d, flag])) for d in ds]
        ax.errorbar(ds, [y for y, _ in ys], yerr=[s or 0.0 for _, s in ys], fmt="o-", capsize=3, label=label)
    ax.set(xlabel="d_state", ylabel="RMSE (rad and N·m)", xticks=dims, title="with and without gMLP")
    ax.legend()
    rep.figure("gmlp.png", "RMSE with and without gMLP per SSM dimension: no difference from 6 up, without "
                           "better at 4 and below.", fig)


def execution_effects(rep: Report, runs: list[StudyRun]) -> None:
    """The 4x-speed and low-pass effects, per scene (their rows' runs on it)."""
    t2 = PAPER["table2"]
    lines = []
    for scene in SCENES:
        _effects(rep, [r for r in runs if scene_of(r) == scene], scene, t2, lines)
    if lines:
        text = PAPER["text"]
        rep.add("## Execution effects (section IV-C)", "",
                f"*{text['speedup']['claim']}* ({text['speedup']['where']}); *{text['lpf']['claim']}* ({text['lpf']['where']}). "
                "Pooled over seeds; vibration: RMS of the commanded arm angles above the cut-off.", "",
                "| effect | paper | ours | rule | verdict |", "|---|---|---|---|---|", *lines, "")


def _effects(rep: Report, runs: list[StudyRun], scene: str, t2: dict, lines: list[str]) -> None:
    for t in t2["tasks"]:
        j = t2["tasks"].index(t)
        one, four = _online(runs, "mamba_w20", t), _online(runs, "mamba_w20_4x", t)
        if one and four:
            (k1, n1, _), (k4, n4, _) = _pooled(one), _pooled(four)
            drop = k1 / n1 - k4 / n4
            v = (rep.verdict(f"4x speed: a minimal decrease, {TASK_TITLES[t]}, {scene} scene", drop <= 0.2,
                             f"{k1}/{n1} -> {k4}/{n4}")
                 if k1 else "not testable: no success at 100 ms to lose")
            p = t2["rows"]["mamba_w20"]["successes"][j], t2["rows"]["mamba_w20_4x"]["successes"][j]
            lines.append(f"| Mamba at 4x speed (25 ms), {TASK_TITLES[t]}, {scene} scene | {p[0]}/20 -> {p[1]}/20 | "
                         f"{k1}/{n1} -> {k4}/{n4} | "
                         "the rate falls by at most 0.20 | " + v + " |")
        for w, label in (("full", "w=T"), ("w20", "w=20")):
            with_, without = _online(runs, f"transformer_{w}_lpf", t), _online(runs, f"transformer_{w}", t)
            if with_ and without:
                (kw, nw, _), (ko, no, _) = _pooled(with_), _pooled(without)
                vib = [float(np.mean([r.metrics["online"]["hf_rms_reference"] for r in rs])) for rs in (with_, without)]
                v = rep.verdict(f"LPF on the Transformer ({label}), {TASK_TITLES[t]}, {scene} scene",
                                kw / nw >= ko / no and vib[0] < vib[1],
                                f"{ko}/{no} -> {kw}/{nw}, vibration {vib[1]:.4f} -> {vib[0]:.4f} rad")
                lines.append(f"| Transformer ({label}) with the 0.3 s LPF, {TASK_TITLES[t]}, {scene} scene | (improves) | "
                             f"{ko}/{no} -> {kw}/{nw}; vibration {vib[1]:.4f} -> {vib[0]:.4f} rad | no lower rate and less "
                             f"vibration with it | {v} |")


# ---------------------------------------------------------------- the report


def write_paper_report(sweep_dir: str | Path, out: str | Path | None = None) -> Path:
    """Build `<sweep_dir>/report/paper.md` (or `<out>/paper.md`) and its figures from the finished
    runs; returns its path."""
    sweep_dir = Path(sweep_dir)
    runs = load_runs(sweep_dir)
    if not runs:
        raise FileNotFoundError(f"no finished runs (config.yaml and metrics.json) under {sweep_dir}")
    out = sweep_dir / REPORT_DIR if out is None else Path(out)
    rep = Report(out)
    seeds = sorted({r.seed for r in runs})
    rep.add(f"# The paper, reproduced: {PAPER['source']}", "",
            f"Built by `python -m ssm_imitation.report {sweep_dir.name}` from {len(runs)} finished runs (training seeds "
            f"{', '.join(map(str, seeds))}). The paper's numbers: `ssm_imitation/report/paper_numbers.yaml`.", "")
    body_start = len(rep.lines)
    for section in (table1, table2, execution_effects, fixed_a, state_dim, gmlp):
        section(rep, runs)
    agree = [v for v in rep.verdicts if v[1] == VERDICTS[0]]
    disagree = [v for v in rep.verdicts if v[1] == VERDICTS[1]]
    summary = ["## Summary", "", f"{len(agree)} of {len(rep.verdicts)} checks agree with the paper.", ""]
    summary += ["Agrees:", ""] + [f"- {c} ({d})" for c, _, d in agree] + [""] if agree else []
    summary += ["Does not agree:", ""] + [f"- {c} ({d})" for c, _, d in disagree] + [""] if disagree else []
    rep.lines[body_start:body_start] = summary
    return atomic_write_text(out / "paper.md", "\n".join(rep.lines) + "\n")
