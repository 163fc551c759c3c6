"""TorchRL wrapper: specs (check_env_specs), structured observations, success -> terminated,
horizon -> truncated, seeding."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from ssm_imitation import keys
from ssm_imitation.config import compose
from ssm_imitation.envs import make_torchrl_env


def _tenv(task: str, *overrides: str, **kwargs):
    cfg = compose([f"task={task}", *overrides])
    return make_torchrl_env(cfg.task, cfg.bilateral, seed=0, **kwargs)


@pytest.fixture(scope="module")
def cup():
    return _tenv("cup_placing")


def _hold(td):
    """The action that holds the follower where it is: leader angles = follower angles, no torque."""
    return torch.cat([td[keys.FOLLOWER, keys.POS], torch.zeros(keys.N_AXES)])


def test_check_env_specs_object_task(cup):
    check_env_specs(cup, seed=0)
    assert cup.observation_spec[keys.OBJECTS, "cup"].shape == (7,)
    assert cup.action_spec.shape == (16,)


def test_check_env_specs_motion_task_and_signal_choice():
    env = _tenv("up_down_repetitive", obs_signals=("pos", "vel", "torque"))
    check_env_specs(env, seed=0)
    assert keys.OBJECTS not in env.observation_spec.keys()
    td = env.reset()
    assert td[keys.OBSERVATION].shape == (24,)


def test_observation_is_the_follower_signals(cup):
    td = cup.reset()
    np.testing.assert_array_equal(
        td[keys.OBSERVATION].numpy(), torch.cat([td[keys.FOLLOWER, keys.POS], td[keys.FOLLOWER, keys.TORQUE]]).numpy()
    )
    q0 = td[keys.FOLLOWER, keys.POS]
    assert q0.abs().max() > 0.1  # the real initial pose at t = 0, not zeros
    low, high = cup.action_spec.space.low, cup.action_spec.space.high
    assert torch.all(low[:8] <= q0) and torch.all(q0 <= high[:8])
    assert torch.all(high[8:] > 0) and torch.all(low[8:] == -high[8:])  # torque limits (N*m)


def test_success_terminates_with_reward():
    cup = _tenv("cup_placing", "scene=fixed")  # the target where the arm's home pose leaves room
    td = cup.reset()
    env = cup.task_env
    target = env.target_pos + np.array([0.0, 0.0, 0.045])  # this trial's target (the scene moves it)
    env.sim.data.set_joint_qpos(env.item.joints[0], np.concatenate([target, [1.0, 0.0, 0.0, 0.0]]))
    td[keys.ACTION] = torch.cat([_hold(td)[:7], torch.tensor([1.05]), torch.zeros(8)])  # open the hand
    out = None
    for _ in range(10):
        out = cup.step(td)["next"]
        if out[keys.TERMINATED].item():
            break
        td[keys.ACTION] = torch.cat([_hold(td)[:7], torch.tensor([1.05]), torch.zeros(8)])
    assert out[keys.TERMINATED].item() and out[keys.DONE].item() and not out[keys.TRUNCATED].item()
    assert out[keys.REWARD].item() == 1.0
    np.testing.assert_allclose(out[keys.OBJECTS, "cup"][:2].numpy(), target[:2], atol=2e-3)


def test_horizon_truncates():
    env = _tenv("up_down_twice", "task.max_duration=0.3")
    td = env.reset()
    flags = []
    for _ in range(3):
        td[keys.ACTION] = _hold(td)
        out = env.step(td)["next"]
        flags.append((out[keys.TRUNCATED].item(), out[keys.TERMINATED].item(), out[keys.DONE].item()))
        td = out
    assert flags == [(False, False, False), (False, False, False), (True, False, True)]
    assert out[keys.TIME].item() == pytest.approx(0.3)
    assert out[keys.REWARD].item() == 0.0


def test_seeding_repeats_placements(cup):
    cup.set_seed(5)
    first = [cup.reset()[keys.OBJECTS, "cup"].clone() for _ in range(2)]
    cup.set_seed(5)
    again = [cup.reset()[keys.OBJECTS, "cup"].clone() for _ in range(2)]
    cup.set_seed(6)
    other = cup.reset()[keys.OBJECTS, "cup"]
    torch.testing.assert_close(first, again)
    assert not torch.equal(first[0], first[1]) and not torch.equal(first[0], other)


def test_bad_signal_name_is_a_clear_error():
    with pytest.raises(ValueError, match="obs_signals"):
        _tenv("up_down_twice", obs_signals=("pos", "force"))
