"""Bad (key, value) pairs on the app's command line: each must end fast, with one line and exit code 2.

    python tools/bad_configs.py [--markdown]

Runs `python -m ssm_imitation <pair> data.root=<empty tmp> hydra.run.dir=<tmp>` for every pair
below and prints, per pair, the exit code, the wall time (s), the number of stderr lines and the
line itself, and whether anything was written (a demo cache or a run folder): nothing may be,
since the config is checked before any stage. docs/checked-inputs.md lists the pairs and their lines.
`tests/test_config_schema.py` checks the same pairs in-process and a few of them through the app.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODEL = "+model=mamba"  # the model of a pair that names none

# (command-line overrides, the key the one problem line must name)
BAD_PAIRS: list[tuple[tuple[str, ...], str]] = [
    # the cases
    (("window.length=0",), "window.length"),
    (("window.length=-5",), "window.length"),
    (("window.length=1.5",), "window.length"),
    (("task.control_period=0",), "task.control_period"),
    (("train.lr=abc",), "train.lr"),
    (("seed=abc",), "seed"),
    (("evaluate.trials=0",), "evaluate.trials"),
    (("evaluate.control_period=0",), "evaluate.control_period"),
    (("evaluate.lpf_tau=-1",), "evaluate.lpf_tau"),
    (("train.epochs=-1",), "train.epochs"),
    (("model.d_state=0",), "model.d_state"),
    (("train.batch_size=0",), "train.batch_size"),
    (("model.dropout=1.5",), "model.dropout"),
    (("train.horizon=0",), "train.horizon"),
    (("evaluate.batch=0",), "evaluate.batch"),
    # more
    (("collect.n_train=30",), "collect.n_train"),
    (("collect.n_train=1",), "collect.n_train"),
    (("collect.n_demos=0",), "collect.n_demos"),
    (("collect.obs_signals=[pos,force]",), "collect.obs_signals"),
    (("collect.operator.variation.pause_s=[0.5,0.2]",), "collect.operator.variation.pause_s"),
    (("task=cup_placing", "scene.cup_placing.mass_scale=[2.0,0.5]"), "scene.cup_placing.mass_scale"),
    (("+scene.case_loading.target=tray",), "scene.case_loading.target"),
    (("train.val_fraction=1.0",), "train.val_fraction"),
    (("train.lr=inf",), "train.lr"),
    (("train.grad_clip=0",), "train.grad_clip"),
    (("train.epochs=true",), "train.epochs"),
    (("+train.epoch=5",), "train.epoch"),
    (("task.max_duration=-1",), "task.max_duration"),
    (("bilateral.kp=-1",), "bilateral.kp"),
    (("bilateral.policy_reference=spline",), "bilateral.policy_reference"),
    (("stages=[train,evaluate]",), "stages"),
    (("evaluate.video_camera=ceiling",), "evaluate.video_camera"),
    (("evaluate.hf_cutoff_hz=7",), "evaluate.hf_cutoff_hz"),
    (("window.length=500",), "window.length"),
    (("model.obs_dim=12",), "model.obs_dim"),
    (("model._target_=shutil.copyfile",), "model._target_"),
    (("a_init.value=1",), "a_init.value"),
    (("+model=transformer", "model.n_heads=3"), "model.n_heads"),
    (("+model=transformer", "task.control_period=0"), "task.control_period"),
    (("+model=lstm", "a_init=fixed_0.5"), "a_init"),
    (("train.device=gpu",), "train.device"),
    (("model.scan=cuda",), "model.scan"),
    # the control-PC link
    (("evaluate.link=tcp",), "evaluate.link"),
    (("evaluate.link=udp", "evaluate.link_deadline=0"), "evaluate.link_deadline"),
    (("evaluate.link=udp", "evaluate.link_deadline=1.5"), "evaluate.link_deadline"),
    (("evaluate.link=udp", "evaluate.link_max_misses=0"), "evaluate.link_max_misses"),
    (("evaluate.link=udp", "evaluate.link_address=localhost"), "evaluate.link_address"),
    (("evaluate.link=udp", "evaluate.link_address=127.0.0.1:70000"), "evaluate.link_address"),
    (("evaluate.link=udp", "evaluate.link_address=127.0.0.1:5555"), "evaluate.link_address"),
    (("evaluate.link=udp", "evaluate.batch=4"), "evaluate.batch"),
    (("evaluate.link_address=127.0.0.1:5555",), "evaluate.link_address"),
    # upper bounds of sizes and durations
    (("+model=lstm", "model.hidden=1000000"), "model.hidden"),
    (("collect.n_demos=1000000000",), "collect.n_demos"),
    (("model.d_model=5000",), "model.d_model"),
    (("model.d_state=100000",), "model.d_state"),
    (("train.batch_size=100000",), "train.batch_size"),
    (("train.epochs=10000000",), "train.epochs"),
    (("evaluate.trials=1000000",), "evaluate.trials"),
    (("task.max_duration=100000",), "task.max_duration"),
    # a rule between keys of one group
    (("train.pick=validation",), "train.pick"),
    (("train.pick_every=20",), "train.pick_every"),
    (("train.pick=validation", "train.pick_every=500"), "train.pick_every"),
    (("train.pick_target=5",), "train.pick_target"),
    (("train.members=2", "train.pick=validation", "train.pick_target=11"), "train.pick_target"),
    (("evaluate.first_trial=-1",), "evaluate.first_trial"),
    # a rule between groups
    (("pick=validation", "evaluate.split=validation"), "evaluate.first_trial"),
]


def overrides(pair: tuple[str, ...]) -> list[str]:
    """The pair with the default model added when it names none."""
    return list(pair) if any(o.startswith("+model=") for o in pair) else [MODEL, *pair]


def run_app(pair: tuple[str, ...], timeout: float = 60.0) -> dict:
    """Run the app on `pair` with an empty data root and run folder; what it printed and left."""
    with tempfile.TemporaryDirectory() as tmp:
        data, run = Path(tmp) / "demos", Path(tmp) / "run"
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, "-m", "ssm_imitation", *overrides(pair), f"data.root={data}",
                              f"hydra.run.dir={run}"], cwd=tmp, capture_output=True, text=True, timeout=timeout, env=env)
        wall = time.perf_counter() - t0
        lines = [line for line in out.stderr.splitlines() if line.strip()]
        return {"pair": " ".join(pair), "rc": out.returncode, "wall_s": wall, "lines": lines, "stdout": out.stdout,
                "wrote": sorted(str(p.relative_to(tmp)) for p in Path(tmp).rglob("*"))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--markdown", action="store_true", help="print a markdown table")
    args = p.parse_args()
    rows = [run_app(pair) for pair, _ in BAD_PAIRS]
    if args.markdown:
        print("| # | override | exit | s | stderr (lines: text) | written |")
        print("|---|---|---|---|---|---|")
    for i, r in enumerate(rows, 1):
        text = " / ".join(r["lines"]).replace("|", "\\|")
        wrote = ", ".join(r["wrote"]) or "nothing"
        if args.markdown:
            print(f"| {i} | `{r['pair']}` | {r['rc']} | {r['wall_s']:.1f} | {len(r['lines'])}: `{text}` | {wrote} |")
        else:
            print(f"{i:2d} rc={r['rc']} {r['wall_s']:4.1f} s  {len(r['lines'])} line(s)  wrote: {wrote}\n   {r['pair']}\n   {text}")
    ok = [r for r in rows if r["rc"] == 2 and len(r["lines"]) == 1 and r["wall_s"] < 5 and not r["wrote"] and not r["stdout"]]
    print(f"\n{len(ok)} of {len(rows)} pairs: exit code 2, one line, under 5 s, nothing written; "
          f"slowest {max(r['wall_s'] for r in rows):.1f} s")


if __name__ == "__main__":
    main()
