"""CRANE-X7 model against the robot's published numbers (RT Corporation's link and servo table,
ROBOTIS servo datasheets), and its registration with robosuite."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ssm_imitation.robot.leader import ARM_ACTUATORS, ARM_JOINTS, FINGER_A, FINGER_ACTUATOR, FINGER_B, LeaderArm

# published: axis, limits (rad), servo torque limit (N*m)
AXES = {
    "robot0_joint1": ((0, 0, 1), (-2.7402, 2.7402)),
    "robot0_joint2": ((0, -1, 0), (-1.5708, 1.5708)),
    "robot0_joint3": ((0, 0, 1), (-2.7402, 2.7402)),
    "robot0_joint4": ((0, -1, 0), (-2.7751, 0.0)),
    "robot0_joint5": ((0, 0, 1), (-2.7402, 2.7402)),
    "robot0_joint6": ((0, -1, 0), (-1.5708, 1.5708)),
    "robot0_joint7": ((0, 0, 1), (-2.9147, 2.9147)),
    FINGER_A: ((0, -1, 0), (-0.0873, 1.5708)),
    FINGER_B: ((0, 1, 0), (-0.0873, 1.5708)),
}
TORQUE_LIMIT = [4.1, 10.6, 4.1, 4.1, 4.1, 4.1, 4.1, 4.1]
# published link table: mass, CoM, (Ixx, Iyy, Izz), (Ixy, Ixz, Iyz), rotated +90 deg about X?
LINKS = {
    "robot0_link1": (0.253, (0.000243, -0.000105, 0.046950), (1.787e-4, 1.763e-4, 8.959e-5), (-7.3e-8, 8.89e-7, 6.23e-7), False),
    "robot0_link2": (0.136, (0.000031, 0.034172, 0.000019), (1.681e-4, 9.620e-5, 1.345e-4), (2.1e-8, -4.00e-7, 6.2e-8), True),
    "robot0_link3": (0.321, (-0.013722, -0.000081, 0.095202), (1.820e-3, 1.883e-3, 1.586e-4), (7.54e-7, -3.730e-5, 4.147e-6), False),
    "robot0_link4": (0.222, (-0.009388, 0.080390, 0.000064), (4.889e-4, 1.144e-4, 5.026e-4), (-3.905e-6, 8.3e-8, 2.823e-6), True),
    "robot0_link5": (0.207, (-0.000084, 0.000462, 0.063718), (2.902e-4, 2.570e-4, 8.751e-5), (1.00e-7, -4.77e-7, -1.686e-5), False),
    "robot0_link6": (0.140, (0.006100, -0.003549, 0.000826), (4.014e-5, 6.135e-5, 7.349e-5), (-2.908e-6, 6.39e-7, -4.90e-7), True),
    "robot0_link7": (0.121, (0.000108, -0.001034, 0.020848), (3.204e-5, 4.143e-5, 4.290e-5), (-9.5e-8, 2.61e-7, 3.88e-7), False),
    "gripper0_right_finger_a": (0.0158, (-0.002647, 0.026904, 0.003541), (1.006e-5, 4.955e-6, 6.240e-6), (-1.97e-7, -9.9e-8, 5.37e-7), True),
    "gripper0_right_finger_b": (0.0139, (0.003008, 0.030851, 0.002845), (7.484e-6, 4.089e-6, 4.373e-6), (3.61e-7, 6.3e-8, 2.28e-7), True),
}
ROT_X90 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


@pytest.fixture(scope="module")
def arm():
    return LeaderArm(contacts=True)


def _pose(arm, q):
    arm.reset(np.asarray(q, dtype=float))
    return arm.model, arm.data


def test_home_heights_and_segment_lengths(arm):
    m, d = _pose(arm, np.zeros(8))
    z = {j: d.xanchor[m.joint(j).id][2] for j in ARM_JOINTS + [FINGER_A, FINGER_B]}
    assert z["robot0_joint2"] == pytest.approx(0.105, abs=1e-9)
    assert z["robot0_joint4"] == pytest.approx(0.355, abs=1e-9)
    assert z["robot0_joint6"] == pytest.approx(0.605, abs=1e-9)
    assert z[FINGER_A] == pytest.approx(0.648, abs=1e-9) and z[FINGER_B] == pytest.approx(0.648, abs=1e-9)
    # the segment lengths hold in any pose, not only at home
    rng = np.random.default_rng(0)
    for _ in range(5):
        lo, hi = m.jnt_range[:8, 0], m.jnt_range[:8, 1]
        m, d = _pose(arm, rng.uniform(lo, hi))
        a = {j: d.xanchor[m.joint(j).id] for j in ("robot0_joint2", "robot0_joint4", "robot0_joint6")}
        assert np.linalg.norm(a["robot0_joint4"] - a["robot0_joint2"]) == pytest.approx(0.25, abs=1e-9)
        assert np.linalg.norm(a["robot0_joint6"] - a["robot0_joint4"]) == pytest.approx(0.25, abs=1e-9)


def test_axes_limits_and_actuators(arm):
    m, d = _pose(arm, np.zeros(8))
    for name, (axis, rng) in AXES.items():
        j = m.joint(name)
        np.testing.assert_allclose(d.xaxis[j.id], axis, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(j.range, rng, err_msg=name)
    for i, a in enumerate(ARM_ACTUATORS + [FINGER_ACTUATOR]):
        act = m.actuator(a)
        np.testing.assert_allclose(act.ctrlrange, [-TORQUE_LIMIT[i], TORQUE_LIMIT[i]], err_msg=a)
        np.testing.assert_allclose(act.forcerange, [-TORQUE_LIMIT[i], TORQUE_LIMIT[i]], err_msg=a)
    dof = [m.joint(j).dofadr[0] for j in ARM_JOINTS + [FINGER_A]]
    # armature = gear^2 * rotor inertia (353.5^2 * 1e-7, 272.5^2 * 2e-7 on axis 2); Coulomb friction
    np.testing.assert_allclose(m.dof_armature[dof], [0.012496, 0.014851] + [0.012496] * 6, rtol=1e-4)
    np.testing.assert_allclose(m.dof_frictionloss[dof], [0.2] * 7 + [0.8])
    np.testing.assert_array_equal(m.dof_damping[dof], 0.0)


def test_masses_and_rotated_inertias(arm):
    m, _ = _pose(arm, np.zeros(8))
    moving = sum(m.body(b).mass[0] for b in LINKS)
    assert moving == pytest.approx(1.43, abs=1e-3)
    assert m.body("robot0_base").mass[0] == pytest.approx(0.388)
    for b, (mass, com, diag, off, rotated) in LINKS.items():
        body = m.body(b)
        I_csv = np.array([[diag[0], off[0], off[1]], [off[0], diag[1], off[2]], [off[1], off[2], diag[2]]])
        R = ROT_X90 if rotated else np.eye(3)
        frame = np.zeros(9)
        mujoco.mju_quat2Mat(frame, body.iquat)
        frame = frame.reshape(3, 3)
        I_model = frame @ np.diag(body.inertia) @ frame.T  # inertia in the body (joint) frame
        assert body.mass[0] == pytest.approx(mass), b
        np.testing.assert_allclose(body.ipos, R @ np.array(com), atol=1e-9, err_msg=b)
        np.testing.assert_allclose(I_model, R @ I_csv @ R.T, rtol=0, atol=1e-8, err_msg=b)  # eig round-off ~1e-9
    # the rotated CoMs lie along their links: link 2 and 4 CoM above their joints at home
    assert m.body("robot0_link2").ipos[2] > 0.03 and m.body("robot0_link4").ipos[2] > 0.07


def test_gripper_mimic_and_fingertip_gap(arm):
    m, d = _pose(arm, np.array([0, 0, 0, 0, 0, 0, 0, 0.3]))
    qa, qb = m.joint(FINGER_A).qposadr[0], m.joint(FINGER_B).qposadr[0]
    # drive finger A open with the motor (above its 0.8 N*m friction): B follows
    d.ctrl[m.actuator(FINGER_ACTUATOR).id] = 1.5
    for _ in range(150):
        mujoco.mj_step(m, d)
    assert d.qpos[qa] > 0.5
    assert abs(d.qpos[qb] - d.qpos[qa]) < 2e-3
    pad_a, pad_b = m.geom("gripper0_right_finger_a_pad"), m.geom("gripper0_right_finger_b_pad")
    for deg in (20, 30, 45, 60):
        th = np.radians(deg)
        m, d = _pose(arm, np.array([0, 0, 0, 0, 0, 0, 0, th]))
        gap = abs(d.geom_xpos[pad_b.id][0] - d.geom_xpos[pad_a.id][0]) - pad_a.size[0] - pad_b.size[0]
        assert gap == pytest.approx(0.12 * np.sin(th), abs=0.006), deg  # published: "roughly 0.12 sin(theta)"
    m, d = _pose(arm, np.zeros(8))
    gap0 = abs(d.geom_xpos[pad_b.id][0] - d.geom_xpos[pad_a.id][0]) - pad_a.size[0] - pad_b.size[0]
    assert abs(gap0) < 1e-6  # the pads meet at 0 rad (closed)


def test_leader_reset_rejects_bad_pose(arm):
    with pytest.raises(ValueError, match="8 finite angles"):
        arm.reset(np.zeros(7))
    with pytest.raises(ValueError, match="8 finite angles"):
        arm.reset(np.full(8, np.nan))


def test_robosuite_registration():
    import robosuite

    import ssm_imitation.robot  # noqa: F401
    from ssm_imitation.control.composite import BilateralCompositeController
    from ssm_imitation.robot import CraneX7Gripper, CraneX7Robot

    env = robosuite.make(
        "Lift", robots="CraneX7", has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False
    )
    try:
        env.reset()
        robot = env.robots[0]
        assert isinstance(robot, CraneX7Robot)
        assert isinstance(robot.gripper["right"], CraneX7Gripper)
        assert isinstance(robot.composite_controller, BilateralCompositeController)
        assert robot.action_dim == 16
        m, d = env.sim.model._model, env.sim.data._data
        assert d.xpos[m.body("robot0_base").id][2] == pytest.approx(0.8)  # on the table top
        np.testing.assert_allclose(d.qpos[m.joint(FINGER_B).qposadr[0]], d.qpos[m.joint(FINGER_A).qposadr[0]])
        low, high = env.action_spec
        assert low.shape == (16,) and np.all(high > low)
        env.step(np.concatenate([d.qpos[[m.joint(j).qposadr[0] for j in ARM_JOINTS + [FINGER_A]]], np.zeros(8)]))
    finally:
        env.close()
