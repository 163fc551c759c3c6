"""Task envs: success/failure detectors on states built directly (free-joint qpos, IK poses of the
arm) and on a scripted top-grasp of the box (placed, or dropped), seeded placement, exact control
periods, reset without recompiling."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import robosuite.utils.binding_utils as binding_utils

from ssm_imitation.config import compose
from ssm_imitation.envs import make_env
from ssm_imitation.envs.detect import ObjectState, TrialHistory, failure_kind, inside_box, success, tilt
from ssm_imitation.keys import FAILURE_KINDS

UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])
# Grip-site orientations (columns: gripper x = finger closing axis, y, z = approach), world frame.
SIDE_GRASP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # approach +x, close along y
TOP_GRASP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # approach -z, close along y


def _env(task: str, **overrides):
    cfg = compose([f"task={task}", *(f"task.{k}={v}" for k, v in overrides.items())])
    env = make_env(cfg.task, cfg.bilateral, seed=0)
    env.reset()
    return env


@pytest.fixture(scope="module")
def cup_env():
    return _env("cup_placing")


@pytest.fixture(scope="module")
def case_env():
    return _env("case_loading")


def quat_about_x(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0])


def put(env, pos, quat=UPRIGHT, fingers: float = 1.05):
    """Set the task object's free joint, both finger joints (rad), and recompute contacts."""
    robot = env.robots[0]
    env.sim.data.qpos[robot._ref_joint_pos_indexes] = robot.init_qpos  # arm clear of the objects
    env.sim.data.set_joint_qpos(env.item.joints[0], np.concatenate([pos, quat]))
    for joint in env.robots[0].gripper["right"].joints:
        env.sim.data.set_joint_qpos(joint, fingers)
    env.sim.forward()


def reach(env, pos, rot, iters: int = 300) -> float:
    """Damped-least-squares IK of the arm joints: grip site to `pos` (m) with orientation `rot`."""
    m, d = env.sim.model._model, env.sim.data._data
    site = m.site(env.robots[0].gripper["right"].important_sites["grip_site"]).id
    robot = env.robots[0]
    qadr, dadr = np.array(robot._ref_joint_pos_indexes), np.array(robot._ref_joint_vel_indexes)
    lo, hi = m.jnt_range[[m.joint(j).id for j in robot.robot_model.joints]].T
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for _ in range(iters):
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        cur = d.site_xmat[site].reshape(3, 3)
        err = np.concatenate([pos - d.site_xpos[site], 0.5 * np.cross(cur, rot, axis=0).sum(axis=1)])
        if np.linalg.norm(err) < 1e-6:
            break
        mujoco.mj_jacSite(m, d, jp, jr, site)
        jac = np.vstack([jp, jr])[:, dadr]
        d.qpos[qadr] = np.clip(d.qpos[qadr] + jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err), lo, hi)
    mujoco.mj_forward(m, d)
    return float(np.linalg.norm(err))


def grasp(env, centre, rot, grip_point, fingers: float):
    """Object at `centre` (upright), the hand at `grip_point` with orientation `rot`, fingers closed
    to `fingers` (rad) so the pads press into the object."""
    put(env, centre, fingers=fingers)
    assert reach(env, grip_point, rot) < 1e-4
    for joint in env.robots[0].gripper["right"].joints:
        env.sim.data.set_joint_qpos(joint, fingers)
    env.sim.forward()


# ----- the rules, on hand-made states ------------------------------------------------------------
def test_tilt_of_rotations():
    assert tilt(UPRIGHT) == pytest.approx(0.0)
    assert tilt(quat_about_x(0.3)) == pytest.approx(0.3)
    assert tilt(np.array([np.cos(0.4), 0.0, 0.0, np.sin(0.4)])) == pytest.approx(0.0)  # yaw is not tilt


def test_inside_box_per_axis_with_its_faces_and_a_length_check():
    centre, half = np.array([0.5, -0.25, 0.75]), [0.125, 0.0625, 0.03125]  # exact in binary
    assert inside_box(centre, centre, half)
    assert inside_box([0.625, -0.3125, 0.78125], centre, half)  # on three faces: inside
    for axis, beyond in ((0, 0.126), (1, -0.063), (2, 0.032)):
        point = centre.copy()
        point[axis] += beyond
        assert not inside_box(point, centre, half), axis
    assert inside_box(centre[:2], centre[:2], half[:2])  # a footprint (x, y)
    with pytest.raises(ValueError, match="one length"):
        inside_box(centre, centre[:2], half[:2])


def test_rules_need_every_condition():
    good = dict(pos=np.zeros(3), quat=UPRIGHT, in_target=True, touching_gripper=False, fingers_open=True)
    assert success(ObjectState(**good), tilt_limit=0.26)
    bads = (dict(in_target=False), dict(touching_gripper=True), dict(fingers_open=False), dict(quat=quat_about_x(0.3)))
    for bad in bads:
        assert not success(ObjectState(**{**good, **bad}), tilt_limit=0.26), bad


def test_failure_kind_order():
    placed = ObjectState(np.zeros(3), UPRIGHT, in_target=True, touching_gripper=False, fingers_open=True)
    away = ObjectState(np.zeros(3), UPRIGHT, in_target=False, touching_gripper=False, fingers_open=True)
    lying = ObjectState(np.zeros(3), quat_about_x(1.5), in_target=False, touching_gripper=False, fingers_open=True)
    held = ObjectState(np.zeros(3), UPRIGHT, in_target=False, touching_gripper=True, fingers_open=False)
    assert failure_kind(placed, TrialHistory(), 0.26, below_table=False) is None
    assert failure_kind(lying, TrialHistory(dropped=True), 0.26, below_table=False) == "dropped"
    assert failure_kind(lying, TrialHistory(), 0.26, below_table=True) == "dropped"
    assert failure_kind(lying, TrialHistory(moved=True), 0.26, below_table=False) == "tipped"
    assert failure_kind(away, TrialHistory(moved=True, saturated=True), 0.26, below_table=False) == "outside"
    assert failure_kind(away, TrialHistory(saturated=True, saturated_periods=5, periods=20), 0.26, below_table=False) == "saturation"
    brief = TrialHistory(saturated=True, saturated_periods=1, periods=200)  # one step at the limit (a grasp)
    assert failure_kind(away, brief, 0.26, below_table=False) == "timeout"
    assert failure_kind(away, TrialHistory(), 0.26, below_table=False) == "timeout"  # never picked up
    assert failure_kind(held, TrialHistory(moved=True), 0.26, below_table=False) == "timeout"  # still carrying
    assert failure_kind(held, TrialHistory(), 0.26, below_table=False) in FAILURE_KINDS


def _history(samples):
    h = TrialHistory()
    for i, (touching, supported) in enumerate(samples):
        h.update(0.01 * i, touching, supported, displacement=0.0)
    return h


def test_drop_is_free_flight_after_a_touch():
    held, flying, resting = (True, False), (False, False), (False, True)
    assert _history([resting, held, held] + [flying] * 12 + [resting]).dropped  # 0.11 s in the air
    assert not _history([resting, held, held] + [flying] * 4 + [resting]).dropped  # released 1 cm up
    assert not _history([flying] * 20 + [resting]).dropped  # settling before any touch
    h = TrialHistory()
    h.update(0.0, False, True, displacement=0.019)
    assert not h.moved
    h.update(0.01, False, True, displacement=0.021)
    assert h.moved


def _phases(samples):
    """TrialHistory fed samples (touching, supported, rise m, over target, in target, fixture) every 10 ms."""
    h = TrialHistory()
    for i, (touching, supported, rise, over, inside, fixture) in enumerate(samples):
        h.update(0.01 * i, touching, supported, 0.0, rise=rise, over_target=over, in_target=inside, fixture=fixture)
    return h


def test_phases_of_a_scripted_success_and_of_failures():
    approach = [(False, True, 0.0, False, False, ())] * 3
    grasp = [(True, True, 0.0, False, False, ())] * 2
    lift = [(True, False, 0.005 * k, False, False, ()) for k in range(1, 7)]
    carry = [(True, False, 0.03, True, False, ())] * 3
    wall = [(True, True, 0.02, True, False, ("side",))] * 2
    place = [(True, True, 0.0, True, True, ("floor",))] * 2
    release = [(False, True, 0.0, True, True, ("floor",))] * 2
    done = _phases(approach + grasp + lift + carry + wall + place + release)
    assert list(done.phase_times) == ["reached", "grasped", "lifted", "carried", "placed"]
    assert list(done.phase_times.values()) == sorted(done.phase_times.values())
    assert done.phase_reached(success=True) == "released" and done.phase_reached(success=False) == "placed"
    assert [k for _, k in done.events] == ["gripper", "fixture_side", "fixture_floor"]
    assert done.events[1][0] == pytest.approx(0.01 * 14)  # the box met the wall at 0.14 s
    # failures: never touched; grasped but never lifted 2 cm; lifted, never over the target
    assert _phases(approach).phase_reached(False) is None
    assert _phases(approach + grasp + lift[:3]).phase_reached(False) == "grasped"
    assert _phases(approach + grasp + lift).phase_reached(False) == "lifted"


# ----- the envs' detectors on simulated states ---------------------------------------------------
def test_cup_placed_upright_in_square_succeeds(cup_env):
    centre = cup_env.target_pos + np.array([0.03, -0.04, 0.045])  # off-centre, inside the square
    put(cup_env, centre)
    assert cup_env.outcome().success
    assert cup_env.outcome().failure_kind is None
    put(cup_env, centre, quat=quat_about_x(0.2))  # 11 deg: within the 15 deg bound
    assert cup_env.outcome().success


def test_cup_tipped_or_outside_is_rejected(cup_env):
    target = cup_env.target_pos
    put(cup_env, target + [0.0, 0.0, 0.035], quat=quat_about_x(np.pi / 2))  # lying on its side
    assert not cup_env.outcome().success
    assert cup_env.outcome().failure_kind == "tipped"
    put(cup_env, target + [0.0, 0.0, 0.045], quat=quat_about_x(0.35))  # 20 deg
    assert not cup_env.outcome().success
    put(cup_env, target + [0.065, 0.0, 0.045])  # centre 5 mm past the square's edge
    assert not cup_env.outcome().success
    cup_env.history.moved = True  # it was carried there
    assert cup_env.outcome().failure_kind == "outside"
    cup_env.history = TrialHistory()
    put(cup_env, target + [0.0, 0.0, 0.1])  # over the square but in the air
    assert not cup_env.outcome().success


def test_cup_still_held_is_rejected(cup_env):
    centre = cup_env.target_pos + np.array([0.0, 0.0, 0.045])
    grasp(cup_env, centre, SIDE_GRASP, centre, fingers=0.55)  # pads ~4 mm into the walls
    state = cup_env.object_state()
    assert state.in_target and state.touching_gripper
    assert not cup_env.outcome().success
    assert cup_env.outcome().failure_kind == "not_released"
    put(cup_env, centre, fingers=0.3)  # not touched, but the fingers are still closed
    assert not cup_env.object_state().touching_gripper
    assert not cup_env.outcome().success
    assert cup_env.outcome().failure_kind == "not_released"


def test_box_in_case_succeeds(case_env):
    put(case_env, case_env.case_floor_top + np.array([0.004, -0.008, 0.04]))
    assert case_env.outcome().success
    assert case_env.outcome().failure_kind is None


def test_box_outside_tipped_or_on_rim_is_rejected(case_env):
    floor = case_env.case_floor_top
    put(case_env, floor + [0.0, 0.09, 0.035])  # beside the case, on the table (floor top is 5 mm up)
    assert not case_env.outcome().success
    case_env.history.moved = True
    assert case_env.outcome().failure_kind == "outside"
    put(case_env, floor + [0.0, 0.0, 0.05 + 0.04])  # lying across the rim, not inserted
    assert not case_env.outcome().success
    assert case_env.outcome().failure_kind == "outside"
    case_env.history = TrialHistory()
    put(case_env, floor + [0.0, 0.0, 0.045], quat=quat_about_x(0.35))  # leaning 20 deg on a long wall
    assert not case_env.outcome().success
    assert case_env.outcome().failure_kind == "tipped"


def test_the_target_boxes_follow_each_trials_scene(case_env):
    """The bookkeeping's target boxes are kept once a trial: each reset's scene (the case moved
    and lifted) gives the boxes of that trial's case, and a box resting at its floor is in it."""
    seen = set()
    for seed in range(4):
        case_env.reset(seed=seed)
        fresh = [(np.asarray(c, float).tolist(), np.asarray(h, float).tolist()) for c, h in case_env._target_boxes()]
        assert [list(b) for b in case_env._boxes()] == [list(b) for b in fresh]
        assert case_env._in_target(case_env.target_centre())
        seen.add(tuple(fresh[1][0]))
    assert len(seen) == 4  # the case moved between the trials


def test_box_still_held_is_rejected(case_env):
    centre = case_env.case_floor_top + np.array([0.0, 0.0, 0.04])
    grasp(case_env, centre, TOP_GRASP, centre + [0.0, 0.0, 0.025], fingers=0.2)  # pinched across 3 cm
    assert case_env.object_state().touching_gripper
    assert not case_env.outcome().success
    assert case_env.outcome().failure_kind == "not_released"


def test_drop_detected_while_stepping(cup_env):
    cup_env.reset(seed=1)
    hold = np.concatenate([cup_env.signals()[("follower", "pos")], np.zeros(8)])
    put(cup_env, cup_env.target_pos + [0.0, 0.0, 0.2])  # 15 cm up, free
    cup_env.history.touched = True  # as if it had just left the fingers
    for _ in range(3):
        cup_env.step(hold)
    assert cup_env.history.dropped
    assert cup_env.outcome().failure_kind == "dropped"


def test_motion_tasks_have_no_objects_and_never_succeed():
    env = _env("up_down_twice")
    assert env.object_poses() == {} and env.anchors() == {}
    hold = np.concatenate([env.signals()[("follower", "pos")], np.zeros(8)])
    env.step(hold)
    assert not env.outcome().success
    assert env.outcome().failure_kind is None


def _arm_targets(env, points, rot):
    """Arm angles (rad) putting the grip site at each point (m) with orientation `rot`, each IK
    solve starting from the previous solution; the simulation state is left as it was."""
    d, qadr = env.sim.data._data, env.robots[0]._ref_joint_pos_indexes
    saved, out = d.qpos.copy(), []
    for p in points:
        assert reach(env, p, rot) < 1e-4, p
        out.append(d.qpos[qadr].copy())
    d.qpos[:] = saved
    mujoco.mj_forward(env.sim.model._model, d)
    return out


def _play(env, segments):
    """Drive the leader reference in joint space through (arm angles [7], finger rad, duration s)
    segments with smoothstep profiles; returns the last step's info."""
    cur, info = env.signals()[("follower", "pos")].copy(), None
    for q, finger, duration in segments:
        target, n = np.concatenate([q, [finger]]), int(round(duration / env.control_period))
        for k in range(1, n + 1):
            s = k / n
            _, _, _, info = env.step(np.concatenate([cur + s * s * (3 - 2 * s) * (target - cur), np.zeros(8)]))
        cur = target
    return info


@pytest.mark.parametrize("drop", [False, True])
def test_scripted_box_loading(case_env, drop):
    """A top grasp carried into the case succeeds; opened 10 cm above the table it is a drop."""
    case_env.reset(seed=4)
    grip, up = np.array([0.0, 0.0, 0.065]), np.array([0.0, 0.0, 0.1])  # grip site 1.5 cm under the top
    box = case_env.object_poses()["box"][:3] - [0.0, 0.0, 0.04]
    dst = case_env.case_floor_top + ([0.0, 0.1, 0.0] if drop else 0.0)
    points = [box + grip + up, box + grip, box + grip + up, dst + grip + up, dst + grip + [0.0, 0.0, 0.008]]
    q = _arm_targets(case_env, points, TOP_GRASP)
    segments = [(q[0], 1.0, 1.0), (q[1], 1.0, 0.8), (q[1], 0.0, 0.5), (q[2], 0.0, 1.0), (q[3], 0.0, 1.5)]
    segments += [(q[3], 1.0, 0.5)] if drop else [(q[4], 0.0, 0.8), (q[4], 1.0, 0.5), (q[3], 1.0, 0.8)]
    info = _play(case_env, segments)
    assert case_env.history.touched and case_env.history.moved
    if drop:
        assert case_env.history.dropped and not info["success"] and info["failure_kind"] == "dropped"
    else:
        assert info["success"] and info["failure_kind"] is None and not case_env.history.dropped


# ----- placement, periods, reset -----------------------------------------------------------------
def test_placement_is_seeded_and_within_5mm(cup_env):
    nominal = cup_env.anchors()["cup"]
    offsets = []
    for seed in range(12):
        cup_env.reset(seed=seed)
        pose = cup_env.object_poses()["cup"]
        offsets.append(pose[:2] - nominal[:2])
        assert pose[2] - 0.045 == pytest.approx(nominal[2], abs=1e-3)  # standing on the table
        np.testing.assert_allclose(pose[3:], UPRIGHT, atol=1e-9)
    radii = np.linalg.norm(offsets, axis=1)
    assert radii.max() <= 0.005 and radii.max() > 0.002
    cup_env.reset(seed=3)
    again = cup_env.object_poses()["cup"][:2] - nominal[:2]
    np.testing.assert_array_equal(again, offsets[3])
    assert len({tuple(o) for o in offsets}) == len(offsets)


@pytest.mark.parametrize("period,pattern", [(0.025, [13, 12, 13, 12]), (0.1, [50, 50, 50, 50])])
def test_control_period_is_exact_on_average(period, pattern):
    cfg = compose(["task=up_down_repetitive"])
    env = make_env(cfg.task, cfg.bilateral, seed=0, control_period=period)
    env.reset()
    assert [env.substeps(k) for k in range(4)] == pattern
    hold = np.concatenate([env.signals()[("follower", "pos")], np.zeros(8)])
    for _ in range(8):
        env.step(hold)
    assert env.sim.data.time == pytest.approx(8 * period, abs=1e-9)
    assert env.horizon == round(cfg.task.max_duration / period)


def test_reset_does_not_recompile(cup_env, monkeypatch):
    sim, model = cup_env.sim, cup_env.sim.model._model

    def compile_(*args, **kwargs):
        raise AssertionError("reset recompiled the MJCF")

    monkeypatch.setattr(binding_utils.MjSim, "from_xml_string", compile_)
    monkeypatch.setattr(type(cup_env), "_load_model", compile_)
    for seed in range(3):
        cup_env.reset(seed=seed)
    assert cup_env.sim is sim and cup_env.sim.model._model is model


def test_tasks_dir_repo_then_installed_copy(tmp_path, monkeypatch):
    from ssm_imitation import task_files as paths

    for task, files in {"cup_placing": ["cup.xml", "target.xml", "tray.xml"], "case_loading": ["box.xml", "case.xml"]}.items():
        for f in files:
            assert paths.task_asset(task, f).is_file()
    installed = tmp_path / "site" / "ssm_imitation" / "tasks"
    (installed / "cup_placing").mkdir(parents=True)
    (installed / "cup_placing" / "cup.xml").write_text("<mujoco/>")
    monkeypatch.setattr(paths, "REPO_TASKS_DIR", tmp_path / "tasks")  # not there: an installed package
    monkeypatch.setattr(paths, "PACKAGE_TASKS_DIR", installed)
    assert paths.tasks_dir() == installed
    monkeypatch.setattr(paths, "PACKAGE_TASKS_DIR", tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="no tasks folder"):
        paths.tasks_dir()
    monkeypatch.setattr(paths, "PACKAGE_TASKS_DIR", installed)
    with pytest.raises(FileNotFoundError, match="case.xml"):
        paths.task_asset("case_loading", "case.xml")  # a file missing from the copy is named


def test_a_changed_task_file_is_another_demonstration_set(tmp_path, monkeypatch):
    """The demo cache's identity includes the task's files: an edited asset or plan is a new set."""
    import shutil

    from ssm_imitation import task_files
    from ssm_imitation.data import demo_folder

    cfg = compose(["task=cup_placing"])
    before = demo_folder(tmp_path, cfg.task, cfg.collect, cfg.bilateral, seed=0)
    copy = tmp_path / "tasks"
    shutil.copytree(task_files.tasks_dir(), copy)
    monkeypatch.setattr(task_files, "REPO_TASKS_DIR", copy)
    assert demo_folder(tmp_path, cfg.task, cfg.collect, cfg.bilateral, seed=0) == before
    plan = copy / "cup_placing" / "plan.yaml"
    plan.write_text(plan.read_text().replace("duration_s: 2.0", "duration_s: 2.1", 1))
    assert demo_folder(tmp_path, cfg.task, cfg.collect, cfg.bilateral, seed=0) != before


def test_incomplete_task_config_is_a_clear_error():
    from omegaconf import OmegaConf

    cfg = compose(["task=case_loading"])
    task = OmegaConf.to_container(cfg.task, resolve=True)
    del task["case_pos"]
    with pytest.raises(ValueError, match="case_pos"):
        make_env(task, cfg.bilateral, seed=0)
