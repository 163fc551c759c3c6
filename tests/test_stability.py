"""The loop-gain analysis: it finds the gain of a known linear policy and the radius of its loop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ssm_imitation.evaluate.stability import PLANT, loop_gains
from ssm_imitation.models import Mamba
from ssm_imitation.models.base import Encoder
from ssm_imitation.policy import make_policy


class Linear(Encoder):
    """action = gain * observation (physical units, no state): its loop is P * gain."""

    carries_state = False

    def __init__(self, gain: np.ndarray):
        super().__init__(16, 16)
        self.gain = torch.as_tensor(gain, dtype=torch.float32)

    def state_spec(self):
        return {}

    def _sequence(self, x, reset, state):
        return x * self.gain, {}


def _inputs(n=40):
    t = np.arange(n)[:, None] * 0.1
    return [np.sin(t + np.arange(16)) * 0.3]


@pytest.mark.parametrize("g", [0.5, 1.2])
def test_gains_and_radius_of_a_linear_policy(g):
    gain = np.full(16, g)
    gain[3] = 0.2  # axis 4's angle passes on less
    enc = Linear(gain).eval()
    out = loop_gains(make_policy(enc), enc, _inputs())
    np.testing.assert_allclose(out["angle_gain_median"], gain[:8] * PLANT[:8], rtol=1e-4)
    np.testing.assert_allclose(out["torque_gain_median"], gain[8:] * PLANT[8:], rtol=1e-4)
    assert out["spectral_radius_median"] == pytest.approx(g, rel=1e-4)
    assert out["share_unstable"] == (1.0 if g > 1 else 0.0)


def test_a_low_pass_filter_is_part_of_the_loop():
    """The filter's state enters the closed loop: gain 1.2 behind a 0.3 s LPF at 100 ms. With the
    filtered command y fed back as the next angle, y' = a y + (1 - a) 1.2 y: radius a + 1.2 (1 - a),
    above 1 but far below 1.2 (the filter slows the runaway, it does not stop it)."""
    enc = Linear(np.full(16, 1.2)).eval()
    out = loop_gains(make_policy(enc, 0.3, 0.1), enc, _inputs())
    a = np.exp(-0.1 / 0.3)
    assert out["spectral_radius_median"] == pytest.approx(a + (1 - a) * 1.2, rel=1e-4)


def test_a_recurrent_encoder_has_its_state_in_the_loop():
    torch.manual_seed(0)
    enc = Mamba().eval()
    out = loop_gains(make_policy(enc), enc, _inputs(30))
    assert out["points"] == 2 and np.isfinite(out["spectral_radius_median"]) and out["spectral_radius_median"] > 0
    sparse = loop_gains(make_policy(enc), enc, _inputs(30), every=20)  # evaluate.stability_every
    assert sparse["points"] == 1 and sparse["every"] == 20 and len(sparse["trace_radius"]) == 1


def test_arnoldi_gives_the_dense_radius():
    """A large loop state (a Transformer's context) takes ARPACK's Arnoldi iteration: on a small
    one it gives the radius of the whole Jacobian's eigenvalues."""
    from ssm_imitation.evaluate.stability import EPS, _radius_at
    from ssm_imitation.keys import IS_INIT, OBSERVATION
    from ssm_imitation.models import LSTM
    from ssm_imitation.models.sequence import state_keys
    from tensordict import TensorDict

    torch.manual_seed(0)
    enc = LSTM(hidden=8, num_layers=1).eval()
    policy = make_policy(enc)
    td = TensorDict({OBSERVATION: torch.full((1, 16), 0.1), IS_INIT: torch.ones(1, 1, dtype=torch.bool)}, [1])
    with torch.no_grad():
        out = policy(td)
        base = TensorDict({OBSERVATION: torch.full((1, 16), 0.2), IS_INIT: torch.zeros(1, 1, dtype=torch.bool)}, [1])
        keys = state_keys(policy)
        for k in keys:
            base[k] = out["next", k]
        h_obs = EPS * enc.obs_std.double().numpy()
        dense = _radius_at(policy, enc, base, keys, h_obs, 1e-3, dense_max=10**6)
        arnoldi = _radius_at(policy, enc, base, keys, h_obs, 1e-3, dense_max=0)
    assert dense > 0 and arnoldi == pytest.approx(dense, rel=1e-3)


def test_the_online_stage_probes_unless_stability_every_is_null():
    """evaluate.stability_every=null (a study's unprobed runs) records no loop gains; a spacing does."""
    from ssm_imitation.evaluate.online import _stability
    from ssm_imitation.keys import OBSERVATION

    class Demos:
        def episodes(self, split):
            return [{OBSERVATION: torch.as_tensor(x)} for x in _inputs(30)]

    enc = Linear(np.full(16, 0.5)).eval()
    assert _stability(make_policy(enc), enc, Demos(), ["pos", "torque"], None) is None
    probed = _stability(make_policy(enc), enc, Demos(), ["pos", "torque"], 20)
    assert probed["points"] == 1 and probed["spectral_radius_median"] == pytest.approx(0.5, rel=1e-4)
