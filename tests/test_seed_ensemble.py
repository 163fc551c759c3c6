"""The seed ensemble (models/ensemble.py): the mean command of several encoders, each with its own state."""

import pytest
import torch
from tensordict import TensorDict

from ssm_imitation.keys import ACTION, ACTION_CHUNK, IS_INIT, NEXT, OBSERVATION
from ssm_imitation.models import LSTM, Mamba, SeedEnsemble, Transformer


def _steps(policy, obs, state_keys):
    """Run `policy` step by step over obs [T, B, 16]; the actions, chunks and the last next state."""
    state, actions, chunks = {}, [], []
    for t, o in enumerate(obs):
        td = policy(TensorDict({OBSERVATION: o, IS_INIT: torch.full((o.shape[0], 1), t == 0), **state}, [o.shape[0]]))
        actions.append(td[ACTION])
        chunks.append(td[ACTION_CHUNK])
        state = {k: td[(NEXT, *k) if isinstance(k, tuple) else (NEXT, k)] for k in state_keys}
    return torch.stack(actions), torch.stack(chunks), state


@pytest.mark.parametrize("factory", [lambda: Mamba(chunk=3), lambda: LSTM(chunk=3)], ids=["mamba", "lstm"])
def test_a_seed_ensemble_commands_its_members_mean(factory):
    torch.manual_seed(0)
    members = [factory().eval() for _ in range(2)]  # other initial weights: other commands
    obs = torch.randn(6, 2, 16).cumsum(0) * 0.2
    keys = list(members[0].state_spec())
    with torch.no_grad():
        alone = [_steps(m, obs, keys) for m in members]
        nested = [(f"member{i}", k) for i in range(2) for k in keys]
        action, chunk, state = _steps(SeedEnsemble(members), obs, nested)
    assert (alone[0][0] - alone[1][0]).abs().max() > 1e-3  # the members differ
    assert torch.allclose(action, (alone[0][0] + alone[1][0]) / 2, atol=1e-6)
    assert torch.allclose(chunk, (alone[0][1] + alone[1][1]) / 2, atol=1e-6)
    for i in range(2):  # each member carried its own state
        for k in keys:
            assert torch.allclose(state[(f"member{i}", k)], alone[i][2][k], atol=1e-6)


def test_a_seed_ensemble_refuses_members_of_other_shapes_or_classes():
    with pytest.raises(ValueError, match="must share chunk"):
        SeedEnsemble([Mamba(chunk=3), Mamba(chunk=5)])
    with pytest.raises(ValueError, match="of one class"):
        SeedEnsemble([Mamba(), Transformer()])
    with pytest.raises(ValueError, match="at least 2"):
        SeedEnsemble([Mamba()])
