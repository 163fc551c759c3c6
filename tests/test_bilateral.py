"""Four-channel bilateral control: the law against its equations, free-space transparency, contact
reflected to the leader, the policy reference, and bad input."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ssm_imitation.control.bilateral import (
    S_J,
    S_OMEGA,
    S_TAUM,
    ArmBinding,
    BilateralLaw,
    BilateralParams,
)
from ssm_imitation.config import default_config
from ssm_imitation.control.reference import LeaderReference, PolicyReference
from ssm_imitation.robot.leader import AXIS_ACTUATORS, AXIS_JOINTS, FINGER_B, LeaderArm

DT = 0.002
BILATERAL_DEFAULTS = default_config("bilateral")


def params(**overrides) -> BilateralParams:
    """The law's parameters: the packaged `bilateral` config with `overrides`."""
    return BilateralParams.from_config({**BILATERAL_DEFAULTS, **overrides})

WORK_POSE = np.array([0.0, -0.3, 0.0, -2.0, 0.0, -0.84, 0.0, 0.5])
COUNT = 2 * np.pi / 4096  # one encoder count (rad)


class ImpedanceOperator:
    """A person at the leader: joint impedance (5 N*m/rad, 0.5 N*m*s/rad; 3 N*m/rad on the gripper)
    toward a 0.25 Hz, 0.3 rad sine on axes 1, 2, 4, 6 and 8 around the start pose."""

    def __init__(self, q0):
        self.q0 = np.array(q0, dtype=float)
        self.amp = np.zeros(8)
        self.amp[[0, 1, 3, 5, 7]] = 0.3
        self.k = np.full(8, 5.0)
        self.k[7] = 3.0

    def target(self, t):
        return self.q0 + self.amp * np.sin(2 * np.pi * 0.25 * t)

    def torque(self, t, q, qd):
        return self.k * (self.target(t) - q) - 0.1 * self.k * qd


def _binding(arm):
    return ArmBinding.from_names(arm.model, arm.data, AXIS_JOINTS, AXIS_ACTUATORS, FINGER_B)


def _free_space_run(params, seconds=8.0):
    """Leader moved by the operator, follower = a second bare arm in free space; law stepped directly."""
    follower, leader = LeaderArm(), LeaderArm()
    follower.reset(WORK_POSE)
    leader.reset(WORK_POSE)
    law = BilateralLaw(params, _binding(follower), _binding(leader), DT)
    law.reset()
    op = ImpedanceOperator(WORK_POSE)
    zero = np.zeros(8)
    rec = {k: [] for k in ("err", "sum", "op", "omega", "J")}
    for k in range(int(round(seconds / DT))):
        follower.begin_step()
        leader.begin_step()
        law.step_teleop()
        tau = op.torque(k * DT, leader.q, leader.qd)
        leader.step(tau)
        follower.step(zero)
        rec["err"].append(law.theta[1] - law.theta[0])
        rec["sum"].append(law.reaction[1] + law.reaction[0])
        rec["op"].append(tau)
        rec["omega"].append(law.state[:, S_OMEGA].copy())
        rec["J"].append(law.state[:, S_J].copy())
    skip = int(1.0 / DT)  # the first second: stiction break-away
    return {k: np.array(v)[skip:] for k, v in rec.items()}, law


def _rms(x):
    return np.sqrt(np.mean(np.square(x), axis=0))


DRIVEN = [0, 1, 3, 5]  # arm axes the operator moves


def test_free_space_transparency_ideal_sensors():
    """Ideal sensors: tracking, and tau_l + tau_f equals what the textbook law predicts in free space.

    With the DOB each joint is its nominal inertia J driven by tau_ref; adding the two sides' laws,
    the position terms cancel and J (a_l + a_f) = -Kf (tau_l + tau_f): in free space the sum is the
    inertial torque of the common-mode motion (the operator feels 2J/Kf), never a lasting offset.
    For this slow motion (a <= 0.74 rad/s^2) it stays below half the operator's torque."""
    rec, law = _free_space_run(params(encoder_counts=0, torque_quantisation=False))
    # Position sync: Kp = 400 s^-2 (20 rad/s) against observer lag only: 5 mrad (3.3 counts,
    # 2.5 mm at the 0.5 m reach). 12 mrad on the wrist tilt (axis 6) and the finger (axis 8),
    # whose inertia is mostly armature (0.0125 kg*m^2): the wrist takes the arm's acceleration
    # through the off-diagonal coupling the diagonal model leaves to the DOB, the finger
    # stick-slips on its 0.8 N*m friction. (Measured: 1.9 / 7.3 / 4.3 mrad.)
    bound = np.full(8, 5e-3)
    bound[[5, 7]] = 12e-3
    assert np.all(np.abs(rec["err"]).max(axis=0) < bound)
    # Action-reaction: the sum is small next to the operator's torque ...
    assert np.all(_rms(rec["sum"])[DRIVEN] < 0.5 * _rms(rec["op"])[DRIVEN])
    assert _rms(rec["sum"])[7] < 0.02 * _rms(rec["op"])[7]  # gripper: light finger, all friction
    # ... and is the common-mode inertial torque, to within the off-diagonal coupling and lag
    acc = np.gradient(rec["omega"], DT, axis=0)
    predicted = -(rec["J"][:, 0] * acc[:, 0] + rec["J"][:, 1] * acc[:, 1]) / law.params.kf
    assert np.all(_rms(rec["sum"] - predicted) < 0.05)
    assert np.all(_rms(rec["sum"] - predicted)[DRIVEN] < 0.35 * _rms(rec["sum"])[DRIVEN])
    assert not law.pop_saturated()


def test_free_space_tracking_with_servo_sensors():
    """Default sensing (4096-count encoders, servo current steps): sync within a few counts; the
    RFOB sum carries quantisation noise (~0.2 N*m rms at 80 rad/s, as measured on the prototype), so it is
    bounded on its 100 ms means (the recorded rate)."""
    rec, law = _free_space_run(params())
    assert np.all(np.abs(rec["err"]).max(axis=0) <= 8 * COUNT + 1e-12)
    sum_100ms = rec["sum"][: len(rec["sum"]) // 50 * 50].reshape(-1, 50, 8).mean(axis=1)
    assert np.all(_rms(sum_100ms)[DRIVEN] < 0.5 * _rms(rec["op"])[DRIVEN])
    assert np.all(_rms(rec["sum"]) < 0.35)
    assert not law.pop_saturated()


def _reference_law(st_f, st_l, p: BilateralParams, theta_f, theta_l, bias_f, bias_l, j_f, j_l, limit, qd_f, qd_l):
    """The module docstring's equations, written out plainly (no quantisation), for one step."""
    out = []
    sides = [(st_f, theta_f, bias_f, j_f), (st_l, theta_l, bias_l, j_l)]
    obs = []
    for st, th, b, j in sides:
        w = (st["w"] + p.cutoff_velocity * (th - st["th"])) / (1 + p.cutoff_velocity * DT)
        yd = (st["yd"] + p.cutoff_dob * DT * (st["tm"] + p.cutoff_dob * j * w)) / (1 + p.cutoff_dob * DT)
        yr = (st["yr"] + p.cutoff_rfob * DT * (st["tm"] + p.cutoff_rfob * j * w - b)) / (1 + p.cutoff_rfob * DT)
        obs.append(dict(th=th, w=w, dis=yd - p.cutoff_dob * j * w, reac=yr - p.cutoff_rfob * j * w, j=j))
    for s, o, qd in ((obs[0], obs[1], qd_f), (obs[1], obs[0], qd_l)):
        tref = 0.5 * s["j"] * (p.kp * (o["th"] - s["th"]) + p.kd * (o["w"] - s["w"])) - 0.5 * p.kf * (s["reac"] + o["reac"])
        hi = limit * np.clip(1 - qd / p.no_load_speed, 0, 1)
        lo = -limit * np.clip(1 + qd / p.no_load_speed, 0, 1)
        out.append(np.clip(tref + s["dis"], lo, hi))
    return out, obs


def test_kernel_matches_the_equations():
    """The numba kernel against a plain transcription of the law, from a moving, non-rest state."""
    p = params(encoder_counts=0, torque_quantisation=False, kp=300.0, kd=30.0, kf=0.7, cutoff_velocity=70.0, cutoff_dob=90.0, cutoff_rfob=60.0)
    follower, leader = LeaderArm(), LeaderArm()
    rng = np.random.default_rng(1)
    follower.reset(WORK_POSE)
    leader.reset(WORK_POSE + rng.normal(0, 0.05, 8))
    law = BilateralLaw(p, _binding(follower), _binding(leader), DT)
    law.reset()
    for _ in range(5):  # get off the rest state
        follower.begin_step(), leader.begin_step()
        law.step_teleop()
        follower.step(rng.normal(0, 0.3, 8)), leader.step(rng.normal(0, 0.3, 8))
    follower.begin_step(), leader.begin_step()
    st = law.state
    prev = [dict(th=st[s, 0].copy(), w=st[s, S_OMEGA].copy(), yd=st[s, 2].copy(), yr=st[s, 3].copy(), tm=st[s, S_TAUM].copy()) for s in (0, 1)]

    def inputs(arm):
        m, d = arm.model, arm.data
        idx = [m.joint(j).dofadr[0] for j in AXIS_JOINTS]
        mb = m.joint(FINGER_B).dofadr[0]
        th = d.qpos[:8].copy()
        b = d.qfrc_bias[idx].copy()
        b[7] += d.qfrc_bias[mb]
        j = d.qM[m.dof_Madr[idx]].copy()
        j[7] += d.qM[m.dof_Madr[mb]]
        return th, b, j

    tf, bf, jf = inputs(follower)
    tl, bl, jl = inputs(leader)
    qd = [arm.data.qvel[[arm.model.joint(j).dofadr[0] for j in AXIS_JOINTS]].copy() for arm in (follower, leader)]
    law.step_teleop()
    (tau_f, tau_l), obs = _reference_law(prev[0], prev[1], p, tf, tl, bf, bl, jf, jl, law.follower.torque_limit, *qd)
    np.testing.assert_allclose(law.motor_torque[0], tau_f, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(law.motor_torque[1], tau_l, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(law.reaction[0], obs[0]["reac"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(follower.data.ctrl, tau_f)  # written where MuJoCo applies it
    assert np.any(np.abs(law.reaction[0]) > 1e-3)  # a state where the check means something


def test_servo_torque_speed_limit():
    """Motoring torque falls along the motor's line to 0 at the no-load speed; braking keeps stall."""
    arm = LeaderArm()
    arm.reset(WORK_POSE)
    law = BilateralLaw(params(encoder_counts=0, torque_quantisation=False), _binding(arm), None, DT)
    law.reset()
    w0, stall = law.params.no_load_speed, law.follower.torque_limit[0]
    far = np.zeros(16)
    far[:8] = WORK_POSE
    for speed, ahead, expect in ((0.5 * w0, +1.0, 0.5 * stall), (0.5 * w0, -1.0, -stall), (1.2 * w0, +1.0, 0.0)):
        law.reset()
        arm.data.qvel[0] = speed  # axis 1 spinning (rad/s), reference far ahead or behind
        far[0] = WORK_POSE[0] + ahead
        law.step_policy(far[:8], far[8:])
        assert arm.data.ctrl[0] == pytest.approx(expect, abs=1e-12)
        assert law.pop_saturated()


def test_rest_holds_gravity():
    """At reset the DOB holds gravity: an unpushed pair stays put and reads no external torque."""
    p = params(encoder_counts=0, torque_quantisation=False)
    follower, leader = LeaderArm(), LeaderArm()
    follower.reset(WORK_POSE), leader.reset(WORK_POSE)
    law = BilateralLaw(p, _binding(follower), _binding(leader), DT)
    law.reset()
    for _ in range(500):
        follower.begin_step(), leader.begin_step()
        law.step_teleop()
        follower.step(np.zeros(8)), leader.step(np.zeros(8))
    assert np.abs(follower.q - WORK_POSE).max() < 1e-4
    assert np.abs(law.reaction).max() < 1e-3
    # and gravity is large on the shoulder, so holding it is not trivial
    assert abs(follower.data.qfrc_bias[1]) > 0.5


def _pushed_run(params, steps=300):
    follower, leader = LeaderArm(), LeaderArm()
    follower.reset(WORK_POSE), leader.reset(WORK_POSE)
    law = BilateralLaw(params, _binding(follower), _binding(leader), DT)
    law.reset()
    op = ImpedanceOperator(WORK_POSE)
    J, reac = [], []
    for k in range(steps):
        follower.begin_step(), leader.begin_step()
        law.step_teleop()
        leader.step(op.torque(k * DT + 1.0, leader.q, leader.qd))  # mid-swing: moving from the start
        follower.step(np.zeros(8))
        J.append(law.state[0, S_J].copy())
        reac.append(law.reaction[0].copy())
    return law, np.array(J), np.array(reac)


def test_nominal_inertia_options_and_torque_noise():
    _, J, _ = _pushed_run(params(nominal_inertia="constant"))
    assert np.all(J == J[0])  # frozen at the reset pose
    _, J, _ = _pushed_run(params())
    assert np.ptp(J[:, 1]) > 1e-3  # scheduled: the shoulder's inertia follows the pose
    a = _pushed_run(params(torque_noise_std=0.05, seed=3))[2]
    b = _pushed_run(params(torque_noise_std=0.05, seed=3))[2]
    c = _pushed_run(params(torque_noise_std=0.0, seed=3))[2]
    np.testing.assert_array_equal(a, b)  # seeded
    assert np.abs(a - c).max() > 1e-3  # and it reaches the recorded torque


# ---------------------------------------------------------------------------------------------
# in a robosuite env (Lift, the CRANE-X7 on its table)


@pytest.fixture(scope="module")
def env():
    import robosuite

    import ssm_imitation.robot  # noqa: F401

    e = robosuite.make(
        "Lift", robots="CraneX7", has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False,
        control_freq=10, horizon=10**6, ignore_done=True, initialization_noise=None, hard_reset=False,
    )
    yield e
    e.close()


class PressDown:
    """Leans the leader's shoulder (axis 2) 0.8 rad forward over 2 s by impedance, holding the rest:
    with the hand swung away from the cube, this drives the follower's fingers onto the table."""

    def __init__(self, q0):
        self.q0 = q0.copy()
        self.tgt = q0.copy()

    def torque(self, t, q, qd):
        self.tgt[1] = self.q0[1] - 0.8 * min(t / 2.0, 1.0)
        return 5.0 * (self.tgt - q) - 0.5 * qd


def test_follower_contact_is_felt_at_the_leader(env):
    env.reset()
    m, d = env.sim.model._model, env.sim.data._data
    d.qpos[m.joint("robot0_joint1").qposadr[0]] = 1.2  # swing the hand away from the cube
    mujoco.mj_forward(m, d)
    ctrl = env.robots[0].composite_controller
    q0 = d.qpos[ctrl.part.qpos_index].copy()
    op = PressDown(q0)
    ref = LeaderReference(LeaderArm(like=m), op)
    ctrl.set_reference(ref)
    table = m.geom("table_collision").id
    hand = {m.body(b).id for b in ("gripper0_right_finger_a", "gripper0_right_finger_b", "gripper0_right_gripper_base")}

    def touching():
        return any(
            table in (c.geom1, c.geom2) and m.geom_bodyid[c.geom1 + c.geom2 - table] in hand for c in d.contact[: d.ncon]
        )

    samples, first_contact = [], None
    for k in range(40):  # 4 s
        env.step(np.zeros(16))
        if first_contact is None and touching():
            first_contact = k
        s = ctrl.signals()
        samples.append((touching(), ref.leader.q[1], ref.leader.qd[1], op.tgt[1], ref.operator_torque[1], s[("leader", "torque")][1], s[("follower", "torque")][1]))
    assert first_contact is not None and first_contact < 20, "the follower never reached the table"
    late = np.array([x[1:] for x in samples[30:]])  # the last second, pressing
    assert all(x[0] for x in samples[30:])
    q_l, qd_l, target, tau_op, tau_l, tau_f = late.T
    assert np.abs(qd_l).mean() < 0.02  # the leader is stopped (rad/s) ...
    assert np.all(q_l - target > 0.4)  # ... while the operator's target went on by > 0.4 rad
    assert np.all(np.abs(tau_op) > 1.5)  # the operator pushes hard (N*m) ...
    # ... and feels it: the leader's reaction torque is minus the operator's (within 0.2 N*m
    # friction + 0.1 inertia/lag), and the follower's balances it (action-reaction)
    assert np.all(np.abs(tau_l + tau_op) < 0.3)
    assert np.all(np.abs(tau_l + tau_f) < 0.15)


class Switchable(PressDown):
    """PressDown while `on`, hands off (zero torque) otherwise."""

    on = True

    def torque(self, t, q, qd):
        return super().torque(t, q, qd) if self.on else np.zeros(8)


def test_reference_survives_reset_and_resyncs(env):
    """robosuite rebuilds the controller on every reset: the reference is handed over and the
    leader restarts at rest at the follower's new pose."""
    env.reset()
    m, d = env.sim.model._model, env.sim.data._data
    d.qpos[m.joint("robot0_joint1").qposadr[0]] = 1.2  # the hand away from the (randomly placed) cube
    mujoco.mj_forward(m, d)
    ctrl = env.robots[0].composite_controller
    op = Switchable(d.qpos[ctrl.part.qpos_index].copy())
    ref = LeaderReference(LeaderArm(like=m), op)
    ctrl.set_reference(ref)
    for _ in range(10):
        env.step(np.zeros(16))
    moved = ref.leader.q.copy()
    assert moved[1] < op.q0[1] - 0.2  # the operator leaned the shoulder forward
    env.reset()
    op.on = False
    ctrl2 = env.robots[0].composite_controller
    assert ctrl2 is not ctrl and ctrl2.reference is ref
    d.qpos[m.joint("robot0_joint1").qposadr[0]] = -0.5  # a new start pose, set after the reset
    mujoco.mj_forward(m, d)
    env.step(np.zeros(16))  # the first substep re-syncs
    assert ctrl2.time == pytest.approx(0.1)
    q_f = ctrl2.signals()[("follower", "pos")]
    assert abs(ref.leader.q[0] + 0.5) < 0.01 and abs(ref.leader.q[1] - op.q0[1]) < 0.01
    assert np.abs(ref.leader.q - q_f).max() < 0.01


def test_policy_reference_hold_and_interpolate():
    q0 = np.linspace(-0.4, 0.4, 8)
    a = np.concatenate([q0 + 0.1, np.full(8, 0.5)])
    hold = PolicyReference("hold")
    hold.reset(q0)
    np.testing.assert_allclose(hold.sample(0.0), np.concatenate([q0, np.zeros(8)]))
    hold.set(a, 0.0)
    np.testing.assert_allclose(hold.sample(0.05), a)
    interp = PolicyReference("interpolate", period=0.1)
    interp.reset(q0)
    interp.set(a, 0.0)
    start = np.concatenate([q0, np.zeros(8)])
    np.testing.assert_allclose(interp.sample(0.025), start + 0.25 * (a - start))
    np.testing.assert_allclose(interp.sample(0.2), a)
    b = a + 1.0
    interp.set(b, 0.1)
    np.testing.assert_allclose(interp.sample(0.15), a + 0.5 * (b - a))
    # period inferred from the spacing of set() calls when not given
    inferred = PolicyReference("interpolate")
    inferred.reset(q0)
    inferred.set(a, 0.0)
    np.testing.assert_allclose(inferred.sample(0.01), a)  # first action: nothing to interpolate from
    inferred.set(b, 0.025)
    np.testing.assert_allclose(inferred.sample(0.025 + 0.0125), a + 0.5 * (b - a))


def test_policy_drives_follower_in_env(env):
    env.reset()
    ctrl = env.robots[0].composite_controller
    ctrl.set_reference(PolicyReference("interpolate"))
    d = env.sim.data._data
    q0 = d.qpos[ctrl.part.qpos_index].copy()
    goal = q0.copy()
    goal[[0, 3]] += [0.3, -0.2]
    tau_l = np.zeros(8)
    tau_l[[0, 3]] = [-0.4, 0.4]  # the leader's recorded friction as it moved (reaction sign)
    for _ in range(15):
        env.step(np.concatenate([goal, tau_l]))
    s = ctrl.signals()
    np.testing.assert_allclose(s[("leader", "pos")], goal)
    np.testing.assert_allclose(s[("leader", "torque")], tau_l)
    assert np.abs(s[("follower", "pos")] - goal).max() < 0.03
    assert np.abs(d.ctrl).max() <= 10.6


def test_policy_reference_is_clipped_to_joint_and_torque_limits(env):
    env.reset()
    ctrl = env.robots[0].composite_controller
    ctrl.set_reference(PolicyReference("hold"))
    low, high = ctrl.action_limits
    wild = np.concatenate([np.full(8, 70.0), np.full(8, -1600.0)])  # a diverging policy's command
    env.step(wild)
    np.testing.assert_allclose(ctrl.reference.sample(ctrl.time), np.clip(wild, low, high))
    assert np.all(ctrl.reference.sample(ctrl.time)[:8] == high[:8])


def test_saturation_is_reported_and_enforced(env):
    env.reset()
    ctrl = env.robots[0].composite_controller
    ctrl.set_reference(PolicyReference("hold"))
    d = env.sim.data._data
    q0 = d.qpos[ctrl.part.qpos_index].copy()
    env.step(np.concatenate([q0, np.zeros(8)]))
    assert not ctrl.saturated()
    far = q0.copy()
    far[0] += 1.5  # Kp * J/2 * 1.5 rad is far above 4.1 N*m
    env.step(np.concatenate([far, np.zeros(8)]))
    assert ctrl.saturated()
    assert not ctrl.saturated()  # reported once, then cleared
    limit = ctrl.part.binding.torque_limit
    assert np.all(np.abs(ctrl.motor_torque()) <= limit + 1e-12)


def test_bad_input_is_rejected(env):
    with pytest.raises(KeyError, match="unknown bilateral config keys"):
        BilateralParams.from_config({"kp": 1.0, "kpp": 2.0})
    with pytest.raises(ValueError, match="kd"):
        params(kd=-1.0)
    with pytest.raises(KeyError, match="lacks"):
        BilateralParams.from_config({"kd": 1.0})
    with pytest.raises(ValueError, match="nominal_inertia"):
        params(nominal_inertia="diag")
    with pytest.raises(ValueError, match="mode"):
        PolicyReference("cubic")
    ref = PolicyReference()
    ref.reset(np.zeros(8))
    with pytest.raises(ValueError, match="16 finite values"):
        ref.set(np.zeros(15), 0.0)
    with pytest.raises(ValueError, match="16 finite values"):
        ref.set(np.full(16, np.inf), 0.0)
    with pytest.raises(TypeError, match="torque"):
        LeaderReference(LeaderArm(), operator=object())
    arm = LeaderArm()
    arm.reset(WORK_POSE)
    with pytest.raises(RuntimeError, match="leader arm"):  # a follower-only law has no teleoperation step
        BilateralLaw(params(), _binding(arm), None, DT).step_teleop()
    env.reset()
    with pytest.raises(ValueError, match="16 values"):
        env.robots[0].control(np.zeros(8), policy_step=True)


@pytest.mark.parametrize("mode", ["hold", "interpolate"])
def test_compiled_policy_substeps_are_the_python_path(mode, monkeypatch):
    """Under a policy, `TaskEnv.step` runs the substeps after the first in compiled code
    (`control.lockstep`): the same states, signals and saturation flags as every substep through
    Python, with torque noise, and with commands far enough to saturate."""
    from ssm_imitation.config import compose
    from ssm_imitation.control.composite import BilateralJointController
    from ssm_imitation.envs import make_env

    cfg = compose(["task=cup_placing", "bilateral.torque_noise_std=0.02"])
    runs, compiled = {}, []
    real = BilateralJointController.run_steady

    def counted(self, limit):  # how many substeps ran compiled
        compiled.append(real(self, limit))
        return compiled[-1]

    monkeypatch.setattr(BilateralJointController, "run_steady", counted)
    for flag in (True, False):
        env = make_env(cfg.task, cfg.bilateral, seed=0)
        env.compiled_substeps = flag
        env.reset(seed=4)
        ctrl = env.robots[0].composite_controller
        ctrl.set_reference(PolicyReference(mode))
        q0 = ctrl.signals()[("follower", "pos")]
        rows = []
        for k in range(12):
            far = 1.2 if k in (3, 4) else 0.15  # rad: periods 3-4 drive axis 1 into its torque limit
            env.step(np.concatenate([q0 + far * np.sin(0.7 * k + np.arange(8)), 0.1 * np.cos(np.arange(8) + k)]))
            torque = ctrl.signals()[("follower", "torque")]
            rows.append(np.concatenate([env.sim.get_state().flatten(), torque, [env.history.saturated_periods]]))
        runs[flag] = np.array(rows)
        env.close()
    assert sum(compiled) >= 12 * 45  # the compiled path ran (all but the first substep of each period)
    assert runs[True][-1, -1] >= 1  # some period saturated
    np.testing.assert_array_equal(runs[True], runs[False])
