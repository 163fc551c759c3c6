"""Operator plans, the simulated operator and the teleoperation collector.

Fast tests use tiny demos (up_down_twice cut to 2 s); the success-rate measurement of the
object tasks is @pytest.mark.slow.
"""

from __future__ import annotations

import dataclasses

import functools
import importlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from interrupt import interruptible_popen
from omegaconf import OmegaConf

from ssm_imitation.config import compose, conf_dir
from ssm_imitation.keys import FOLLOWER, LEADER, POS, TORQUE

REPO = Path(__file__).resolve().parents[1]
TINY = ["task=up_down_twice", "task.max_duration=2.0", "collect.n_demos=3", "collect.n_train=2", "collect.pictures=false"]


def tiny_cfg(root: Path, extra=()):
    return compose([*TINY, f"data.root={root}", *extra])


# ---- plans --------------------------------------------------------------------------------
def test_plans_of_all_tasks_load():
    from ssm_imitation.teleop.plan import load_plan

    for task in ("up_down_repetitive", "up_down_twice", "cup_placing", "case_loading"):
        plan = load_plan(task)
        assert plan.duration_s < OmegaConf.load(conf_dir() / "task" / f"{task}.yaml").max_duration - 0.5
    assert sum(s.name == "up" for s in load_plan("up_down_repetitive").segments) == 5
    assert sum(s.name == "up" for s in load_plan("up_down_twice").segments) == 2
    insert = load_plan("case_loading").segments[5]
    assert insert.name == "insert" and insert.on_contact == "realign" and insert.step_m == pytest.approx(0.008)


@pytest.mark.parametrize(
    "raw, message",
    [
        ({"segments": [{"name": "a", "duration_s": -1}]}, "duration_s must be a number > 0"),
        ({"segments": [{"name": "a", "duration_s": 1, "speed": 2}]}, "unknown keys ['speed']"),
        ({"segments": [{"name": "a", "duration_s": 1, "to": {"anchor": "cup", "offset_m": [0, 0]}}]}, "expected 3 numbers"),
        ({"segments": [{"name": "a", "duration_s": 1, "on_contact": "realign", "step_m": 0.01}]}, "needs a 'to' target"),
        ({"segments": [{"name": "a", "duration_s": 1, "to": {"anchor": "case"}, "on_contact": "realign"}]},
         "needs step_m > 0"),
        ({"segments": [{"name": "a", "duration_s": 1, "step_m": 0.01}]}, "'step_m' given without on_contact: realign"),
        ({"segments": [{"name": "a", "duration_s": 1, "gripper": "open"}]}, "gripper is an angle"),
        ({"segments": [{"repeat": 0, "segments": []}]}, "repeat: N >= 1"),
        ({"rpy_deg": [0, 0], "segments": [{"name": "a", "duration_s": 1}]}, "rpy_deg: expected 3 numbers"),
    ],
)
def test_bad_plans_are_rejected_with_the_reason(raw, message):
    from ssm_imitation.teleop.plan import PlanError, parse_plan

    with pytest.raises(PlanError, match=re.escape(message)):
        parse_plan({"rpy_deg": [0, 180, 0], **raw}, task="t")


def test_missing_plan_file_names_the_path(tmp_path):
    from ssm_imitation.teleop.plan import PlanError, load_plan

    with pytest.raises(PlanError, match="no operator plan"):
        load_plan(tmp_path / "nope.yaml")


# ---- the operator (no simulation of the follower) -----------------------------------------
@functools.lru_cache(maxsize=1)
def _operator_cfg():
    return compose([]).collect.operator


def _operator(task: str, seed: int = 0, anchors=None, touch=None, cfg=None, **settings_changes):
    import dataclasses

    from ssm_imitation.teleop.session import SITE
    from ssm_imitation.robot.leader import AXIS_JOINTS, LeaderArm
    from ssm_imitation.robot.crane_x7 import INIT_ARM_QPOS, INIT_FINGER
    from ssm_imitation.teleop.operator import Operator, OperatorSettings
    from ssm_imitation.teleop.plan import load_plan

    leader = LeaderArm()
    q0 = np.r_[INIT_ARM_QPOS, INIT_FINGER]
    settings = dataclasses.replace(OperatorSettings.from_cfg(cfg or _operator_cfg()), **settings_changes)
    axis_qpos = np.array([leader.model.joint(j).qposadr[0] for j in AXIS_JOINTS])
    op = Operator(load_plan(task), leader.model, np.random.default_rng(seed), settings=settings, site=SITE,
                  axis_qpos=axis_qpos, q0=q0, anchors=anchors or {}, touch=touch, dt=leader.dt)
    return op, q0


def _follow(op, q0, until, dt=0.002, stuck_in=None):
    """Feed the operator a leader that tracks its reference perfectly (or is stuck in `stuck_in`)."""
    q, t, names = q0.copy(), 0.0, []
    while t < until:
        op.torque(t, q, np.zeros(8))
        if op.segment != stuck_in:
            q = op._q[min(int((t - op._t0) / dt + 0.5), op._n - 1)].copy()
        names.append(op.segment)
        t += dt
    return q, names


def test_pushes_on_the_follower_leave_the_hand_and_act_on_the_follower():
    """`perturbation.target: follower`: the same pushes as on the hand (same seed), but the hand's
    torque is the unpushed one and `follower_push` carries each push while it lasts, then zero;
    `LeaderReference` writes it into the follower's external torque every step."""
    from ssm_imitation.control.reference import LeaderReference

    pushes = dict(perturbation_rate_hz=20.0, perturbation_s=0.02)
    hand, q0 = _operator("up_down_twice", seed=1, perturbation_target="hand", **pushes)
    foll, _ = _operator("up_down_twice", seed=1, perturbation_target="follower", **pushes)
    q, pushed, released = q0.copy(), 0, 0
    for k in range(1500):
        t = k * hand.dt
        tau_h = hand.torque(t, q, np.zeros(8)).copy()
        tau_f = foll.torque(t, q, np.zeros(8)).copy()
        np.testing.assert_allclose(tau_h - tau_f, foll.follower_push, atol=1e-12)
        pushed += bool(foll.follower_push.any())
        released += bool(pushed and not foll.follower_push.any())
        q = hand._q[min(int((t - hand._t0) / hand.dt + 0.5), hand._n - 1)].copy()
    assert pushed >= 10 and released >= 10  # pushes came and went
    assert not hand.follower_push.any()  # on the hand, nothing reaches the follower

    class Bare:  # a leader that only records its steps
        q = qd = np.zeros(8)
        dt = 0.002

        def step(self, tau_ext):
            pass

    external, dofs = np.zeros(12), np.arange(2, 10)
    ref = LeaderReference(Bare(), foll, follower_external=(external, dofs))
    assert foll._push.any()
    foll._push_left = 1  # the push lasts this step: torque() keeps it, the reference writes it
    ref.advance(0.0)
    np.testing.assert_array_equal(external[dofs], foll._push)
    assert not external[:2].any() and not external[10:].any()


def test_joint_reference_follows_the_cartesian_plan():
    """The splined joint reference puts the gripper site (FK) on the minimum-jerk Cartesian path
    and, at the end of each move, on the plan's target within its per-trial jitter."""
    from ssm_imitation.teleop.plan import load_plan

    op, _ = _operator("up_down_twice")
    for seg in load_plan("up_down_twice").segments[:4]:
        while op.segment == "pause":  # a hesitation before the segment
            op._start_move(op._t0 + (op._n - 1) * op.dt)
        assert op.segment == seg.name
        qpos = op._qpos.copy()
        for i in [*range(0, op._n, 20), op._n - 1]:
            qpos[op.axis_qpos] = op._q[i]
            pos, rot = op.ik.fk(qpos)
            assert np.linalg.norm(pos - op._path[i]) < 1e-3, (seg.name, i)
            assert rot[2, 2] < -0.999  # the hand points down all along
        jitter = np.asarray(seg.jitter_m) * op.s.path_scale
        assert np.all(np.abs(pos - np.asarray(seg.offset_m)) <= jitter + 1e-3), (seg.name, pos)
        op._start_move(op._t0 + (op._n - 1) * op.dt)


def test_same_seed_same_variation_other_seed_other():
    a, _ = _operator("up_down_twice", seed=3)
    b, _ = _operator("up_down_twice", seed=3)
    c, _ = _operator("up_down_twice", seed=4)
    assert np.array_equal(a._q, b._q) and a.time_scale == b.time_scale
    assert a._q.shape != c._q.shape or not np.allclose(a._q, c._q)


def test_a_steady_operator_keeps_the_plans_timing_and_varies_the_path():
    """operator=steady: at every seed each segment takes the plan's nominal duration on the
    minimum-jerk profile, with no hesitation; where the hand goes still varies with the seed.
    operator=person (the default) varies the timing."""
    from ssm_imitation.teleop.plan import load_plan

    steady = compose(["operator=steady"]).collect.operator
    nominal = [(seg.name, seg.duration_s) for seg in load_plan("case_loading").segments]
    anchors = {"box": np.array([0.26, 0.10, 0.0]), "case": np.array([0.26, -0.10, 0.005])}
    paths = []
    for seed in (3, 4):
        op, _ = _operator("case_loading", seed=seed, anchors=anchors, cfg=steady)
        moves = [op._move, *op._queue]
        assert op.time_scale == 1.0 and all(m.skew == 0.0 for m in moves)
        assert [(m.name, m.duration_s) for m in moves] == nominal
        paths.append(np.concatenate([m.pos for m in moves if m.pos is not None]))
    assert not np.allclose(*paths)
    person = [_operator("case_loading", seed=seed, anchors=anchors)[0] for seed in (3, 4)]
    assert any(op.time_scale != 1.0 for op in person)
    assert compose([]).collect == compose(["operator=person"]).collect


def test_operator_backs_off_and_realigns_away_from_the_wall_it_meets():
    """Case loading: the leader stops during the descent into the case (contact) and the hand feels
    the box on the case's -x end wall: the operator yields, backs off upward, shifts by step_m
    toward +x and retries; met again on the same wall, it shifts 1.5 times further; met on the
    opposite wall, half as far back; and after max_retries it pushes on."""
    box0 = np.array([0.26, 0.10, 0.0])
    case = np.array([0.26, -0.10, 0.005])
    sides = [np.array([-1.0, 0.0]), np.array([-1.0, 0.0]), np.array([1.0, 0.0])]
    felt = iter(sides + [np.array([1.0, 0.0])] * 10)
    op, q0 = _operator("case_loading", anchors={"box": box0, "case": case}, touch=lambda: (next(felt), False))
    op.s = dataclasses.replace(op.s, backoff_m=0.005)  # the stuck leader climbs by each back-off: stay in reach
    _, names = _follow(op, q0, 24.0, stuck_in="insert")
    assert "back_off" in names and names.index("pause") < names.index("back_off") < names.index("shift")
    realigns = [e for e in op.events if e.kind == "realign"]
    assert realigns and realigns[0].segment == "insert"
    dx = [e.shift_m[0] for e in realigns[:3]]
    assert 0.006 < dx[0] < 0.010 and 0.010 < dx[1] < 0.014 and -0.0075 < dx[2] < -0.0035, dx
    assert all(abs(e.shift_m[1]) < 0.004 for e in realigns)
    assert len(realigns) == op.s.max_retries  # stuck for good: it gives up correcting and pushes on


def test_landing_on_the_floor_ends_the_descent():
    """The same descent, but the hand feels the box resting on the case floor: a touch-down, the
    plan goes on (release) without any correction."""
    op, q0 = _operator("case_loading", anchors={"box": np.array([0.26, 0.10, 0.0]),
                                               "case": np.array([0.26, -0.10, 0.005])},
                       touch=lambda: (np.zeros(2), True))
    _, names = _follow(op, q0, 14.0, stuck_in="insert")
    assert [e.kind for e in op.events] == ["touchdown"] and "release" in names and "back_off" not in names


def test_the_operator_never_reads_the_true_object_pose(monkeypatch):
    """The information rule: in a case-loading trial whose case is off its nominal place (the box
    meets an end wall), no operator code reads where the objects are; it learns of the true scene
    only through `touch()` at a felt contact, corrects, and succeeds."""
    import inspect

    from ssm_imitation.envs.task_env import TaskEnv
    from ssm_imitation.teleop.session import Teleoperation

    cfg = compose(["task=case_loading", "collect.pictures=false"])
    session = Teleoperation(cfg.task, cfg.collect, cfg.bilateral, seed=0)
    def misalignment(seed):  # of the box in the hand against the case, along its length (m)
        session.env.reset(seed=seed)
        return abs(session.env.scene.target_offset[0] - session.env.scene.object_offset[0])

    seed = next(s for s in range(100) if misalignment(s) > 0.012)
    reads, touches = [], []
    operator_file = inspect.getsourcefile(importlib.import_module("ssm_imitation.teleop.operator"))

    def spy(name):
        real = getattr(TaskEnv, name)

        def wrapped(self, *a, **k):
            frame, from_operator = sys._getframe(1), False
            while frame is not None and not from_operator:
                from_operator, frame = frame.f_code.co_filename == operator_file, frame.f_back
            (touches if name == "touch" else reads).append(from_operator)
            return real(self, *a, **k)
        return wrapped

    for name in ("item_pose", "object_poses", "object_state", "touch"):
        monkeypatch.setattr(TaskEnv, name, spy(name))
    attempt = session.run(seed)
    assert reads and not any(reads), "the operator read an object pose"
    assert any(touches), "the operator never felt the case"
    assert any(c["kind"] == "realign" for c in attempt.info["corrections"]), attempt.info["corrections"]
    assert attempt.success, attempt.failure_kind


# ---- the collector ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from ssm_imitation.teleop.session import Teleoperation

    cfg = tiny_cfg(tmp_path_factory.mktemp("demos"))
    return Teleoperation(cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))


@pytest.fixture(scope="module")
def tiny_run(session):
    return session.run(11)


def test_same_seed_same_demo(session, tiny_run):
    other = session.run(12)
    again = session.run(11)  # after another trial in the same env: no state carried over
    assert (tiny_run.td == again.td).all()
    assert not torch.equal(tiny_run.td.get((LEADER, POS)), other.td.get((LEADER, POS)))


PUSH = "collect.operator.variation.perturbation."


@pytest.mark.parametrize("extra", [
    ["task=case_loading", "bilateral.torque_noise_std=0.01", f"{PUSH}rate_hz=2.0"],
    ["task=cup_placing", f"{PUSH}rate_hz=2.0", f"{PUSH}target=follower"],
], ids=["case-noise-hand-pushes", "cup-follower-pushes"])
def test_compiled_substeps_are_the_python_path(tmp_path, extra, monkeypatch):
    """Teleoperation substeps run in compiled code between the operator's events
    (`control.lockstep`: its moves, contact checks and pushes stay in Python) give the very trial
    of every substep through Python: states, signals, the operator's corrections and pushes."""
    from ssm_imitation.control.composite import BilateralJointController
    from ssm_imitation.teleop.session import Teleoperation

    cfg = compose([*extra, f"data.root={tmp_path}", "collect.pictures=false"])
    session = Teleoperation(cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    compiled = []
    real = BilateralJointController.run_steady

    def counted(self, limit):  # how many substeps ran compiled
        compiled.append(real(self, limit))
        return compiled[-1]

    monkeypatch.setattr(BilateralJointController, "run_steady", counted)
    attempts = {}
    for flag in (True, False):
        session.env.compiled_substeps = flag
        attempts[flag] = session.run(5)
    fast, slow = attempts[True], attempts[False]
    substeps = (fast.td.batch_size[0] - 1) * 50
    assert sum(compiled) > 0.6 * substeps  # most substeps ran compiled
    assert fast.info["perturbations"] >= 2 and fast.info == slow.info
    assert (fast.td == slow.td).all()
    assert fast.success == slow.success


def test_free_space_motion_is_transparent(tiny_run):
    """Recorded free-space motion: theta_l - theta_f and tau_l + tau_f stay small while the arm moves."""
    td = tiny_run.td
    lp, fp = td.get((LEADER, POS))[:, :7], td.get((FOLLOWER, POS))[:, :7]
    lt, ft = td.get((LEADER, TORQUE))[:, :7], td.get((FOLLOWER, TORQUE))[:, :7]
    assert (lp.max(0).values - lp.min(0).values).max() > 0.2  # it really moved (rad)
    assert (lp - fp).abs().max() < 0.02  # rad (~13 encoder counts)
    assert (lt + ft).abs().max() < 1.0  # N*m: only the pair's inertia and friction (no contact)
    assert lt.abs().max() > 0.05  # the operator pushed (the leader's RFOB saw it)


def test_pushes_on_the_follower_move_the_follower_away_from_the_leader(tmp_path, tiny_run):
    """`perturbation.target: follower` in a real session: the follower's external torque is
    applied (robosuite does not clear it), so the arms part by far more than in free-space
    transparency, and the follower's RFOB torque shows the pushes."""
    from ssm_imitation.teleop.session import Teleoperation

    push = "collect.operator.variation.perturbation."
    cfg = tiny_cfg(tmp_path, [f"{push}rate_hz=20.0", f"{push}target=follower", f"{push}duration_s=0.2",
                              f"{push}torque_nm=[2.0,3.0,2.0,2.0,0.6,0.6,0.6,0.0]"])
    pushed = Teleoperation(cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed)).run(11)
    assert pushed.info["perturbations"] >= 2

    def gap(td):
        return float((td.get((LEADER, POS))[:, :7] - td.get((FOLLOWER, POS))[:, :7]).abs().max())

    def torque(td):
        return float(td.get((FOLLOWER, TORQUE))[:, :7].abs().max())

    assert gap(pushed.td) > 2 * gap(tiny_run.td) and gap(pushed.td) > 0.01  # rad
    assert torque(pushed.td) > 2 * torque(tiny_run.td)  # N*m


def _episodes_equal(a, b) -> bool:
    return a.batch_size == b.batch_size and bool((a == b).all())


def test_resume_after_a_killed_run_gives_the_uninterrupted_set(tmp_path, session):
    """Kill a collection after its first finished episode, finish it in-process: same demos as
    collecting each index from scratch with its seed."""
    from ssm_imitation.data import demo_folder, load_demos
    from ssm_imitation.teleop.collection import collect

    cfg = tiny_cfg(tmp_path)
    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    cmd = [sys.executable, "-m", "ssm_imitation.collect", *TINY, f"data.root={tmp_path}", "hydra.run.dir=" + str(tmp_path / "run")]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        while not (folder / "episodes" / "000000").is_dir():
            assert proc.poll() is None, "the collection ended before it was killed"
            assert time.monotonic() < deadline, "no episode written within 90 s"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    n_done = len([p for p in (folder / "episodes").iterdir() if not p.name.startswith(".")])
    assert 1 <= n_done < 3 and not (folder / "meta.json").exists()
    demos = load_demos(collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=int(cfg.seed)))
    assert (folder / "collect_report.json").is_file()
    for i, ep in enumerate(demos.episodes("all")):
        info = demos.meta["episodes"][i]
        fresh = session.run(info["seed"]).td
        fresh.set("episode", torch.full_like(fresh.get("episode"), i))
        assert _episodes_equal(ep.to_tensordict(), fresh), f"episode {i} differs after resume"
    assert collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=int(cfg.seed)) == folder  # cached: as it is


def test_parallel_collection_is_the_sequential_set(tmp_path, session):
    """collect.workers=2: the demos of separate worker processes are those of collecting each index
    with its seed in one session; the count is how, not what (the same folder, the same train key)."""
    from ssm_imitation.data import demo_folder, load_demos
    from ssm_imitation.teleop.collection import collect
    from ssm_imitation.train import train_key

    cfg = tiny_cfg(tmp_path, ["collect.workers=2"])
    one = tiny_cfg(tmp_path)
    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    assert folder == demo_folder(one.data.root, one.task, one.collect, one.bilateral, seed=int(one.seed))
    assert train_key(compose([*TINY, "+model=lstm", "collect.workers=2"])) == train_key(compose([*TINY, "+model=lstm"]))
    demos = load_demos(collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=int(cfg.seed)))
    assert len(demos.meta["episodes"]) == 3
    for i, ep in enumerate(demos.episodes("all")):
        fresh, info = session.demo(i)  # index i as the sequential collection makes it
        assert demos.meta["episodes"][i]["seed"] == info["seed"]
        assert _episodes_equal(ep.to_tensordict(), fresh), f"episode {i} differs from the sequential one"


def test_ctrl_c_keeps_the_finished_demos_and_says_how_to_resume(tmp_path):
    from ssm_imitation.data import demo_folder

    cfg = tiny_cfg(tmp_path)
    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    cmd = [sys.executable, "-m", "ssm_imitation.collect", *TINY, f"data.root={tmp_path}", "hydra.run.dir=" + str(tmp_path / "run")]
    proc = interruptible_popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        while not (folder / "episodes" / "000000").is_dir() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err, err[-3000:]
    m = re.search(rf"interrupted; ([12]) of 3 demonstrations of up_down_twice are kept in {re.escape(str(folder))}; "
                  "run the same command again to resume$", err.strip())
    assert m, err[-3000:]
    assert len([p for p in (folder / "episodes").iterdir() if not p.name.startswith(".")]) == int(m.group(1))


@pytest.mark.slow
@pytest.mark.parametrize("task", ["cup_placing", "case_loading"])
def test_scripted_operator_succeeds_on_95_percent_of_attempts(task, tmp_path):
    """A full default collection (24 demos): success over all attempts >= 95%, pictures made."""
    import json

    from ssm_imitation.data import demo_folder
    from ssm_imitation.teleop.collection import REPORT_JSON, collect

    cfg = compose([f"task={task}", f"data.root={tmp_path}"])
    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    folder = collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=int(cfg.seed))
    report = json.loads((folder / REPORT_JSON).read_text())
    print(report)
    assert report["demos"] == 24 and report["success_rate"] >= 0.95, report
    assert (folder / "signals.png").stat().st_size > 10_000 and (folder / "stills.png").stat().st_size > 10_000


def test_demo_statistics_of_a_set(tmp_path):
    """Durations, path spread and the table; what a set does not record is "-", not made up."""
    from synthetic_demos import write_synthetic_demos

    from ssm_imitation.teleop.statistics import demo_statistics, statistics_table

    cfg = compose(["task=up_down_twice", f"data.root={tmp_path}", "collect.n_demos=4", "collect.n_train=3"])
    lengths = [30, 40, 35, 45]
    st = demo_statistics(write_synthetic_demos(cfg, lengths))
    d = (np.array(lengths) - 1) * 0.1
    assert st["duration_mean_s"] == pytest.approx(d.mean()) and st["duration_cv"] == pytest.approx(d.std() / d.mean())
    assert st["path_spread_cm"] > 0.5  # random sinusoids: the hand goes different ways
    assert st["phase_start"] is None and st["target_placement"] is None and st["corrections"] == 0
    table = statistics_table({"a": st, "b": st})
    assert "| duration, coefficient of variation | " in table and "| phase start times, mean std (s) | - | - |" in table


def test_demos_cut_by_the_episode_limit_are_counted_and_warned_about(tmp_path, caplog):
    """A set whose demos ran to task.max_duration before the operator finished says so (report and
    warning); the default up-down limit holds the operator's demos whole."""
    import json

    from ssm_imitation.data import demo_folder, load_demos
    from ssm_imitation.keys import NEXT, TRUNCATED
    from ssm_imitation.teleop.collection import REPORT_JSON, collect

    for extra, cut in (([], 0), (["task.max_duration=2.0"], 2)):
        cfg = compose(["task=up_down_twice", "collect.n_demos=2", "collect.n_train=1", "collect.pictures=false",
                       f"data.root={tmp_path}", *extra])
        folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
        caplog.clear()
        with caplog.at_level("WARNING", logger="ssm_imitation.collect"):
            collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=int(cfg.seed))
        demos = load_demos(folder)
        flags = [bool(e[NEXT, TRUNCATED][-1]) for s in ("train", "test") for e in demos.episodes(s)]
        assert sum(flags) == cut == json.loads((folder / REPORT_JSON).read_text())["truncated"]
        assert ("ran to the episode limit" in caplog.text) == bool(cut), caplog.text
