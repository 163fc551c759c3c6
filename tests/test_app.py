"""The app end to end on tiny settings: stages, run folder, caching, errors, multirun."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from interrupt import interruptible_popen
from synthetic_demos import write_synthetic_demos

from ssm_imitation.__main__ import run
from ssm_imitation.config import ConfigError, compose
from ssm_imitation.config_schema import InvalidConfig, config_problems

LENGTHS = [30, 34, 38, 30, 42, 36, 31, 40]  # model steps per synthetic demo
TINY = ["collect.n_demos=8", "collect.n_train=6", "train.epochs=3", "stages=[train,evaluate_offline,report]"]
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("demos")
    write_synthetic_demos(compose(["+model=mamba", f"data.root={root}", *TINY]), LENGTHS)
    return root


@pytest.mark.parametrize("model,window", [("mamba", "w20"), ("lstm", "w20"), ("transformer", "w20"),
                                          ("transformer", "full")])
def test_main_job_fills_the_run_folder(model, window, data_root, tmp_path):
    cfg = compose([f"+model={model}", f"window={window}", f"data.root={data_root}", *TINY])
    metrics = run(cfg, tmp_path, {"model": model, "a_init": "learned"})
    for name in ("config.yaml", "model.safetensors", "train_state.pt", "metrics.json", "report.md", "loss_curve.csv",
                 "figures/loss_curve.png", "figures/offline_prediction.png"):
        assert (tmp_path / name).is_file(), name
    assert metrics == json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["train"]["final_train_loss"] < metrics["train"]["first_train_loss"]
    assert metrics["offline"]["episodes"] == [5, 7] and metrics["offline"]["rmse"]["mean"] > 0
    fit, val = metrics["train"]["fit_episodes"], metrics["train"]["val_episodes"]
    assert sorted(fit + val) == [0, 1, 2, 3, 4, 6] and not set(val) & {5, 7}  # validation from train demos only
    assert "Table I" in (tmp_path / "report.md").read_text()

    # same config again: nothing is recomputed
    stamp = {p: p.stat().st_mtime_ns for p in (tmp_path / "model.safetensors", tmp_path / "figures/offline_prediction.png")}
    assert run(cfg, tmp_path, {"model": model, "a_init": "learned"})["offline"] == metrics["offline"]
    assert {p: p.stat().st_mtime_ns for p in stamp} == stamp


def test_study_runs_of_the_same_training_train_once(data_root, tmp_path):
    """In a study, a run whose train key a finished sibling already trained (they differ only in
    evaluation, here the LPF) takes that training instead of training again: the same weights, and
    metrics.json says where they came from; a run of another training trains its own."""
    from ssm_imitation.policy.checkpoint import load_policy

    base = ["+model=lstm", f"data.root={data_root}", *TINY]
    first = run(compose(base), tmp_path / "a", {"model": "lstm"}, share_from=tmp_path)
    second = run(compose([*base, "evaluate.lpf_tau=0.3"]), tmp_path / "b", {"model": "lstm"}, share_from=tmp_path)
    other = run(compose([*base, "train.lr=0.002"]), tmp_path / "c", {"model": "lstm"}, share_from=tmp_path)
    assert first["train"]["borrowed_from"] is None and other["train"]["borrowed_from"] is None
    assert second["train"]["borrowed_from"] == "a" and second["train"]["key"] == first["train"]["key"]
    assert second["train"]["best_val_loss"] == first["train"]["best_val_loss"]
    a, b = load_policy(tmp_path / "a").state_dict(), load_policy(tmp_path / "b").state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert OmegaConf.load(tmp_path / "b" / "config.yaml").evaluate.lpf_tau == 0.3  # its own record
    assert "(trained in `a`, the same training)" in (tmp_path / "b" / "report.md").read_text()
    assert other["train"]["best_val_loss"] != first["train"]["best_val_loss"]
    again = run(compose([*base, "evaluate.lpf_tau=0.3"]), tmp_path / "b", {"model": "lstm"}, share_from=tmp_path)
    assert again["train"]["borrowed_from"] == "a"  # a rerun keeps the record


def test_study_runs_of_the_same_seed_ensemble_take_its_members(data_root, tmp_path):
    """A seed ensemble's training (train.members, as a pick's) is lent member by member: the
    borrower resumes the lender's finished members, trains none of them again, and executes the
    same weights."""
    from ssm_imitation.policy.checkpoint import load_policy
    from ssm_imitation.train.checkpoint import TRAIN_STATE_FILE

    base = ["+model=lstm", f"data.root={data_root}", *TINY, "train.members=2"]
    first = run(compose(base), tmp_path / "a", {"model": "lstm"}, share_from=tmp_path)
    second = run(compose([*base, "evaluate.lpf_tau=0.3"]), tmp_path / "b", {"model": "lstm"}, share_from=tmp_path)
    assert first["train"]["borrowed_from"] is None and second["train"]["borrowed_from"] == "a"
    assert [m["seed"] for m in second["train"]["members"]] == [0, 1]
    for i in range(2):  # the same history, to the epochs' wall times: nothing trained again
        curve = f"member{i}/loss_curve.csv"
        assert (tmp_path / "b" / curve).read_text() == (tmp_path / "a" / curve).read_text()
        assert (tmp_path / "b" / f"member{i}" / TRAIN_STATE_FILE).is_file()
    a, b = load_policy(tmp_path / "a").state_dict(), load_policy(tmp_path / "b").state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _app(*args, cwd, env=None, timeout=120):
    return subprocess.run([sys.executable, "-m", "ssm_imitation", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})})


def test_a_init_on_a_model_without_one_is_rejected(tmp_path):
    assert config_problems(compose(["+model=mamba", "a_init=fixed_0.5"]), {"model": "mamba", "a_init": "fixed_0.5"}) == []
    assert config_problems(compose(["+model=lstm"]), {"model": "lstm", "a_init": "learned"}) == []
    assert config_problems(compose(["+model=lstm", "a_init=fixed_0.5"]), {"model": "lstm", "a_init": "fixed_0.5"}) == [
        "a_init='fixed_0.5': sets Mamba's A matrix, but model lstm has none; drop the a_init override or use +model=mamba"]
    with pytest.raises(InvalidConfig, match="stages=.*each one of 'collect', 'train'"):
        run(compose(["+model=lstm", "stages=[train,evaluate]"]), tmp_path / "run", {"model": "lstm"})
    assert not (tmp_path / "run").exists()


def test_invalid_combination_on_the_command_line_is_one_clear_line(data_root, tmp_path):
    out = _app("+model=lstm", "window.length=35", f"data.root={data_root}", *TINY, f"hydra.run.dir={tmp_path}",
               cwd=tmp_path)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "error: window.length=35 steps (3.5 s) is longer than the shortest training episode" in out.stderr
    assert not (tmp_path / "config.yaml").exists() and not (tmp_path / "metrics.json").exists()


@pytest.fixture(scope="module")
def finished_run(data_root, tmp_path_factory):
    """A run folder the app finished (train, evaluate_offline, report), with Hydra's records."""
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    out = _app("+model=lstm", f"data.root={data_root}", *TINY, f"hydra.run.dir={run_dir}", cwd=run_dir.parent)
    assert out.returncode == 0, out.stderr[-3000:]
    return run_dir


def _records(run_dir: Path) -> dict:
    return {p.relative_to(run_dir): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(run_dir.rglob("*"))
            if p.is_file() and p.suffix != ".log"}


@pytest.mark.parametrize("change", [["train.lr=0.002"], ["train.lr=abc"], ["evaluate.trials=0"]], ids=" ".join)
def test_a_rejected_rerun_leaves_the_folders_records_as_they_were(finished_run, data_root, change):
    before = _records(finished_run)
    assert {Path("config.yaml"), Path("metrics.json"), Path(".hydra/overrides.yaml")} <= set(before)
    out = _app("+model=lstm", f"data.root={data_root}", *TINY, *change, f"hydra.run.dir={finished_run}",
               cwd=finished_run.parent)
    lines = out.stderr.splitlines()
    assert out.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    if change == ["train.lr=0.002"]:
        assert f"{finished_run} holds a run of another config" in lines[0]
    assert _records(finished_run) == before  # config.yaml, metrics.json, .hydra/, checkpoint: untouched


def test_evaluating_a_folder_without_a_checkpoint_writes_no_record(data_root, tmp_path):
    from ssm_imitation.policy.checkpoint import CheckpointError

    cfg = compose(["+model=lstm", f"data.root={data_root}", *TINY, "stages=[evaluate_offline,report]"])
    (tmp_path / "run").mkdir()
    with pytest.raises(CheckpointError, match="has no model.safetensors; train first"):
        run(cfg, tmp_path / "run", {"model": "lstm"})
    assert list((tmp_path / "run").iterdir()) == []


def test_ctrl_c_during_training_prints_the_resume_line(data_root, tmp_path):
    run_dir = tmp_path / "run"
    proc = interruptible_popen([sys.executable, "-m", "ssm_imitation", "+model=lstm", f"data.root={data_root}", *TINY,
                                "train.epochs=100000", "train.checkpoint_every=1", f"hydra.run.dir={run_dir}"],
                               cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        deadline = time.monotonic() + 120
        while not (run_dir / "train_state.pt").is_file() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, err[-3000:]
    assert "Traceback" not in err and err.splitlines()[-1] == f"interrupted; resume with hydra.run.dir={run_dir}"
    assert (run_dir / "model.safetensors").is_file()  # finished epochs are kept


def test_a_multirun_runs_two_jobs_and_the_sweep_report_lists_them(data_root, tmp_path):
    # Hydra's basic launcher, in one process (test_paper_study.py runs a study through joblib's)
    out = _app("-m", "+model=lstm", f"data.root={data_root}", *TINY, "train.epochs=1", "train.lr=0.001,0.002",
               f"hydra.sweep.dir={tmp_path}", cwd=tmp_path, timeout=240)
    assert out.returncode == 0, out.stderr[-3000:]
    jobs = sorted(p.parent for p in tmp_path.glob("*/metrics.json"))
    assert len(jobs) == 2
    assert sorted(OmegaConf.load(j / "config.yaml").train.lr for j in jobs) == [0.001, 0.002]
    assert all(json.loads((j / "metrics.json").read_text())["offline"]["n_trials"] == 2 for j in jobs)
    # the sweep summary lists both jobs with their overrides and RMSE
    spec = importlib.util.spec_from_file_location("sweep_report", ROOT / "tools" / "sweep_report.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    text = tool.sweep_report(tmp_path)
    rmse = [json.loads((j / "metrics.json").read_text())["offline"]["rmse"] for j in jobs]
    assert "| lstm (w20), train.lr=0.001 |" in text and "| lstm (w20), train.lr=0.002 |" in text  # one row each
    assert all(f"{r['mean']:.3f} ± {r['std']:.3f}" in text for r in rmse)


def _cli(monkeypatch, *args: str) -> int | None:
    """The app's command line in this process (`cli`, Hydra included); its exit code (None: done).
    SIGTERM's handler is put back afterwards (cli installs its own)."""
    from ssm_imitation.__main__ import cli

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr(sys, "argv", ["ssm_imitation", *args])
    try:
        cli()
    except SystemExit as e:
        return e.code
    finally:
        signal.signal(signal.SIGTERM, before)
    return None


def test_a_diverging_training_ends_the_run_in_one_line_and_marks_it_failed(data_root, tmp_path, monkeypatch, capsys):
    run_dir = tmp_path / "run"
    code = _cli(monkeypatch, "+model=lstm", f"data.root={data_root}", *TINY, "train.lr=1e12", f"hydra.run.dir={run_dir}")
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "it/s" not in line and line.strip()]  # but the progress bar
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: training diverged at epoch 1"), err
    recorded = json.loads((run_dir / "metrics.json").read_text())["run"]
    assert recorded["status"] == "failed" and recorded["error"] == lines[0].removeprefix("error: ")
    assert "train" not in json.loads((run_dir / "metrics.json").read_text())  # nothing trained is recorded


def test_sigterm_stops_the_app_as_ctrl_c_does(data_root, tmp_path, monkeypatch, capsys):
    """SIGTERM mid-training: finished epochs kept, one line, exit code 143, the run not marked failed."""
    import ssm_imitation.train.trainer as trainer

    real, calls = trainer._train_epoch, []

    def epoch(*args):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGTERM)  # as `kill PID` would, while the app trains
        return real(*args)

    def unhandled(signum, frame):
        raise AssertionError("the app does not handle SIGTERM")

    monkeypatch.setattr(trainer, "_train_epoch", epoch)
    signal.signal(signal.SIGTERM, unhandled)  # what the app replaces (the default would end pytest)
    run_dir = tmp_path / "run"
    try:
        code = _cli(monkeypatch, "+model=lstm", f"data.root={data_root}", *TINY, "train.epochs=100",
                    "train.checkpoint_every=1", f"hydra.run.dir={run_dir}")
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
    lines = capsys.readouterr().err.splitlines()
    assert code == 143 and lines[-1] == f"terminated (SIGTERM); resume with hydra.run.dir={run_dir}", lines
    assert "Traceback" not in "\n".join(lines) and (run_dir / "model.safetensors").is_file()  # epochs 1-2 kept
    assert "status" not in json.loads((run_dir / "metrics.json").read_text())["run"]  # interrupted, not failed


HOLDER = """
import fcntl, sys, time
f = open(sys.argv[1], "a+")
fcntl.flock(f, fcntl.LOCK_EX)
f.truncate(0)
f.write("4242")
f.flush()
print("held", flush=True)
time.sleep(60)
"""


def test_a_second_app_on_the_same_run_folder_is_refused(data_root, tmp_path, monkeypatch, capsys):
    """Another process holds the run folder (as a running app does): refused in one line (exit
    code 2), nothing written there; the lock is free again once that process is gone."""
    from ssm_imitation.__main__ import RUN_LOCK, _holding

    run_dir = tmp_path / "run"
    run_dir.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(run_dir / RUN_LOCK)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        code = _cli(monkeypatch, "+model=lstm", f"data.root={data_root}", *TINY, f"hydra.run.dir={run_dir}")
        lines = capsys.readouterr().err.splitlines()
        assert code == 2 and lines == [f"error: {run_dir} is in use by another run of the app (process 4242); wait "
                                       "for it to end, or use another run folder"], lines
        assert sorted(p.name for p in run_dir.iterdir() if p.suffix != ".log") == [RUN_LOCK]  # no record
        with pytest.raises(ConfigError, match=r"is in use by another run of the app \(process 4242\)"):
            _holding(run_dir)  # also where the other took it after the early check
    finally:
        holder.kill()
        holder.wait()
    with _holding(run_dir):  # released with its process
        pass


@pytest.mark.slow
def test_two_app_processes_on_one_folder_and_sigterm(data_root, tmp_path):
    """The issue's case with real processes: a second main job into a running one's folder is refused
    (the first logs each epoch once), and SIGTERM stops the first with one line and exit code 143."""
    run_dir = tmp_path / "run"
    args = [sys.executable, "-m", "ssm_imitation", "+model=lstm", f"data.root={data_root}", *TINY, "logger=csv",
            "train.epochs=100000", "train.checkpoint_every=1", f"hydra.run.dir={run_dir}"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    first = subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 120
        while not (run_dir / "train_state.pt").is_file() and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.2)
        second = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=120, env=env)
        lines = second.stderr.splitlines()
        assert second.returncode == 2 and len(lines) == 1 and "is in use by another run of the app" in lines[0], lines
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=60)
    finally:
        first.kill()
    assert first.returncode == 143 and err.splitlines()[-1] == f"terminated (SIGTERM); resume with hydra.run.dir={run_dir}"
    losses = [p for p in (run_dir / "logs").rglob("*loss*.csv")]
    assert losses
    for p in losses:
        steps = [line.split(",")[0] for line in p.read_text().splitlines() if line.strip()]
        assert len(steps) == len(set(steps)), p  # each epoch logged once
