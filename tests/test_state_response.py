"""The paper's state-response analysis: h spread over time and between trials, and A."""

import numpy as np
import pytest
import torch

from ssm_imitation.evaluate.state_response import STATE_PNG, state_responses
from ssm_imitation.models import LSTM, Mamba
from synthetic_demos import synthetic_episode

SIGNALS = ("pos", "torque")


def _episodes(seeds, length=40):
    return [synthetic_episode(i, length, 0.1, SIGNALS, np.random.default_rng(s)) for i, s in enumerate(seeds)]


def test_fixed_a_is_reported_and_identical_trials_have_no_spread(tmp_path):
    torch.manual_seed(0)
    model = Mamba(a_init={"learn": False, "init": "geometric", "value": -2.5, "ratio": 0.4})
    same = state_responses(model, _episodes([3, 3, 3]), tmp_path)
    np.testing.assert_allclose(same["a_per_axis"]["mean"], [-2.5, -1.0, -0.4, -0.16], rtol=1e-6)
    assert same["std_between_trials"] == pytest.approx(0.0, abs=1e-7)
    assert same["std_over_time"] > 1e-5  # the state moves with the motion
    assert (tmp_path / STATE_PNG).stat().st_size > 0
    other = state_responses(model, _episodes([3, 4, 5]))
    assert other["std_between_trials"] > 0.05 * other["std_over_time"] > 0  # different trials, different states


def test_models_without_an_ssm_state_have_no_state_response():
    assert state_responses(LSTM(), _episodes([0, 1])) is None
