"""robosuite conventions: the task envs take robosuite's constructor arguments, give camera
observations like the stock envs, `_check_success` and a sparse or shaped reward from the one
outcome rule, BILATERAL loadable by name, and one-line errors for unsupported pairings."""

from __future__ import annotations

import numpy as np
import pytest
import robosuite
import torch
from robosuite.controllers import load_composite_controller_config
from torchrl.envs.utils import check_env_specs

import ssm_imitation.envs  # noqa: F401  (registers robot, controller, tasks)
from ssm_imitation import keys
from ssm_imitation.config import default_config
from ssm_imitation.control.composite import config_files, controller_config
from ssm_imitation.envs.torchrl_env import TaskTorchRLEnv

UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])


def _place(env, pos, quat=UPRIGHT, fingers: float = 1.05):
    """Object at `pos` (m), fingers open (rad), arm at home: a state the detectors judge."""
    robot = env.robots[0]
    env.sim.data.qpos[robot._ref_joint_pos_indexes] = robot.init_qpos
    env.sim.data.set_joint_qpos(env.item.joints[0], np.concatenate([pos, quat]))
    for joint in robot.gripper["right"].joints:
        env.sim.data.set_joint_qpos(joint, fingers)
    env.sim.forward()


@pytest.fixture(scope="module")
def cup():
    env = robosuite.make("CupPlacing", robots="CraneX7", reward_shaping=True, has_renderer=False,
                         use_camera_obs=False, control_freq=10, horizon=50, ignore_done=False, seed=0)
    env.reset()
    return env


def test_bilateral_loads_by_name_from_the_yaml_defaults():
    by_name = load_composite_controller_config(controller="BILATERAL")
    by_robot = load_composite_controller_config(robot="CraneX7")
    assert by_name == by_robot == controller_config()
    assert by_name["type"] == "BILATERAL"
    assert by_name["composite_controller_specific_configs"] == default_config("bilateral")  # conf/bilateral/default.yaml
    assert all(p.is_file() for p in config_files())
    env = robosuite.make("UpDownTwice", robots="CraneX7", controller_configs=by_name)
    assert type(env.robots[0].composite_controller).__name__ == "BilateralCompositeController"


def test_standard_constructor_arguments(cup):
    assert cup.control_period == pytest.approx(0.1) and cup.control_freq == pytest.approx(10.0)
    assert cup.horizon == 50 and cup.reward_shaping and cup.reward_scale == 1.0
    env = robosuite.make("CaseLoading", robots="CraneX7", control_freq=40, reward_scale=2.0, ignore_done=True,
                         hard_reset=False, lite_physics=True, initialization_noise=None, render_camera="frontview",
                         camera_names="agentview", camera_heights=64, camera_widths=64, use_object_obs=False)
    assert env.control_period == pytest.approx(0.025)
    assert env.horizon == round(float(env.task_cfg["max_duration"]) / 0.025)  # the task's episode at 40 Hz
    obs = env.reset()
    assert "box_pose" not in obs and "robot0_follower_pos" in obs  # use_object_obs=False: no object pose
    with pytest.raises(ValueError, match="control_period=0.1 s and control_freq=20 Hz disagree"):
        robosuite.make("CupPlacing", robots="CraneX7", control_freq=20, control_period=0.1)


def test_camera_observations_like_the_stock_envs():
    env = robosuite.make("CupPlacing", robots="CraneX7", use_camera_obs=True,
                         camera_names=["agentview", "robot0_eye_in_hand"], camera_heights=48, camera_widths=64)
    obs = env.reset()
    for cam in ("agentview", "robot0_eye_in_hand"):
        img = obs[f"{cam}_image"]
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8
        assert img.std() > 5  # a rendered scene, not a blank frame
    obs, *_ = env.step(np.concatenate([obs["robot0_follower_pos"], np.zeros(8)]))
    assert obs["agentview_image"].shape == (48, 64, 3)
    # the TorchRL wrapper passes the images through, specs checked
    tenv = TaskTorchRLEnv(env, seed=0)
    check_env_specs(tenv, seed=0)
    td = tenv.reset()
    assert td[keys.PIXELS, "agentview"].dtype == torch.uint8 and td[keys.PIXELS, "agentview"].shape == (48, 64, 3)


def test_check_success_and_sparse_reward_follow_the_outcome(cup):
    target = cup.target_centre()
    _place(cup, target + np.array([0.0, 0.0, 0.0005]))
    assert cup._check_success() is True and cup.outcome().success
    assert cup.reward() == 1.0
    _place(cup, target + np.array([0.2, 0.0, 0.0]))  # beside the square
    assert cup._check_success() is False
    sparse = robosuite.make("CupPlacing", robots="CraneX7")
    sparse.reset()
    assert not sparse.reward_shaping and sparse.reward() == 0.0
    motion = robosuite.make("UpDownRepetitive", robots="CraneX7", reward_shaping=True)
    motion.reset()
    assert motion._check_success() is False and motion.reward() == 0.0  # no success criterion


def test_shaped_reward_grows_towards_the_goal(cup):
    target = cup.target_centre()
    start = cup.anchors()["cup"] + np.array([0.0, 0.0, cup.target_centre()[2] - cup.target_pos[2]])
    _place(cup, start)
    far = cup.reward()
    _place(cup, target + np.array([0.04, 0.0, 0.03]), quat=np.array([np.cos(0.6), np.sin(0.6), 0.0, 0.0]))  # tipped
    near = cup.reward()
    assert cup._check_success() is False
    assert 0.0 < far < near < 1.0
    assert cup.staged_reward() == pytest.approx(near)


@pytest.mark.parametrize("kwargs,message", [
    ({"robots": "Panda"}, "CupPlacing runs one CraneX7 under the BILATERAL controller; robots='Panda'"),
    ({"robots": ["CraneX7", "CraneX7"]}, "robots=\\['CraneX7', 'CraneX7'\\] is not supported"),
    ({"robots": "CraneX7", "controller_configs": "BASIC"}, "CupPlacing needs the BILATERAL controller, got \\['BASIC'\\]"),
    ({"robots": "CraneX7", "gripper_types": "PandaGripper"}, "needs the CraneX7Gripper"),
])
def test_unsupported_pairing_is_one_line(kwargs, message):
    if kwargs.get("controller_configs") == "BASIC":
        kwargs = {**kwargs, "controller_configs": load_composite_controller_config(controller="BASIC")}
    with pytest.raises(ValueError, match=message) as err:
        robosuite.make("CupPlacing", **kwargs)
    assert "\n" not in str(err.value)
