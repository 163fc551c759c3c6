"""Encoders: step mode == sequence mode, carried state, resets, A handling, TorchRL plumbing."""

from __future__ import annotations

import numba
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import Composite, Unbounded
from torchrl.envs import Compose, EnvBase, InitTracker, TransformedEnv
from torchrl.modules import set_recurrent_mode
from norm_weights import with_random_norm_weights

from ssm_imitation.keys import (ACTION, DONE, IS_INIT, MAMBA_CONV, MAMBA_SSM, NEXT, OBSERVATION, REWARD,
                                TERMINATED, TRANSFORMER_CONTEXT, TRANSFORMER_FILL)
from ssm_imitation.models import LSTM, Mamba, Replay, Transformer
from ssm_imitation.models.mamba import initial_a
from ssm_imitation.models.selective_scan import _expm1, selective_scan

FACTORIES = {
    "mamba": lambda: Mamba(n_blocks=2),
    "mamba_gmlp": lambda: Mamba(gmlp=True, a_init={"learn": False, "init": "geometric", "value": -2.5}),
    "mamba_noskip": lambda: Mamba(skips=False),
    "mamba_norm": lambda: with_random_norm_weights(Mamba(n_blocks=2, norm=True, skips=False)),
    "lstm": lambda: LSTM(),
    "transformer_w5": lambda: Transformer(context=5),
    "transformer_full": lambda: Transformer(context=None, max_len=64),
    "replay_mean": lambda: _fitted_replay("mean"),
}


def _targets(lengths=(30, 38, 34), seed=4):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(n, 16, generator=g, dtype=torch.float64).cumsum(0) * 0.1 for n in lengths]


def _fitted_replay(mode: str) -> Replay:
    replay = Replay(mode=mode, max_len=64).double()
    replay.fit(_targets())
    return replay


def make(name: str, dtype=torch.float64):
    torch.manual_seed(0)
    model = FACTORIES[name]().to(dtype).eval()
    model.set_normalization(torch.linspace(-1, 1, 16), torch.linspace(0.5, 2, 16),
                            torch.linspace(1, -1, 16), torch.linspace(2, 0.5, 16))
    return model


def episodes(b: int, t: int, resets=(), dtype=torch.float64, seed=1):
    """obs [b, t, 16] and is_init [b, t, 1] (True at t=0 and at the (row, step) pairs in `resets`)."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(b, t, 16, generator=g, dtype=dtype).cumsum(1) * 0.3
    is_init = torch.zeros(b, t, 1, dtype=torch.bool)
    is_init[:, 0] = True
    for row, step in resets:
        is_init[row, step] = True
    return obs, is_init


def run_sequence(model, obs, is_init, state=None):
    td = TensorDict({OBSERVATION: obs, IS_INIT: is_init}, obs.shape[:2])
    for k, v in (state or {}).items():
        td[k] = v[:, None].expand(v.shape[0], obs.shape[1], *v.shape[1:])
    with set_recurrent_mode(True):
        return model(td)


def run_steps(model, obs, is_init):
    state, actions = {}, []
    for t in range(obs.shape[1]):
        td = model(TensorDict({OBSERVATION: obs[:, t], IS_INIT: is_init[:, t], **state}, obs.shape[:1]))
        actions.append(td[ACTION])
        state = {k: td[NEXT, k] for k in model.state_spec()}
    return torch.stack(actions, 1), state


STEP_CASES = [(name, False) for name in FACTORIES] + [("mamba", True), ("mamba_gmlp", True)]


@pytest.mark.parametrize("name,grad", STEP_CASES, ids=[f"{n}-{'grad' if g else 'no_grad'}" for n, g in STEP_CASES])
def test_step_by_step_equals_sequence(name, grad):
    """Also across is_init inside rows; Mamba's numba step (no grad) and its torch step (grad) both."""
    model = make(name)
    obs, is_init = episodes(3, 24, resets=[(1, 11), (2, 23)])
    with torch.set_grad_enabled(grad):
        seq = run_sequence(model, obs, is_init)
        steps, last = run_steps(model, obs, is_init)
    assert (steps - seq[ACTION]).abs().max() < 1e-5
    for k, v in last.items():
        assert torch.equal(v, seq[NEXT, k][:, -1]) or (v - seq[NEXT, k][:, -1]).abs().max() < 1e-5


@pytest.mark.parametrize("name", ["mamba", "lstm", "transformer_w5", "transformer_full", "replay_mean"])
def test_chunks_with_carried_state_equal_one_sequence(name):
    model = make(name)
    # a reset inside a chunk (row 1) and one on a chunk's first step with a carried state (row 0)
    obs, is_init = episodes(2, 200 if name.startswith("mamba") else 60, resets=[(1, 47), (0, 40)])
    with torch.no_grad():
        whole = run_sequence(model, obs, is_init)[ACTION]
        state, parts = None, []
        for c in range(0, obs.shape[1], 20):
            out = run_sequence(model, obs[:, c:c + 20], is_init[:, c:c + 20], state)
            parts.append(out[ACTION])
            state = {k: out[NEXT, k][:, -1] for k in model.state_spec()}
    assert (torch.cat(parts, 1) - whole).abs().max() < 1e-5


@pytest.mark.parametrize("name", list(FACTORIES))
def test_the_tensor_sequence_path_is_the_tensordict_one_bit_for_bit(name):
    """`Encoder.sequence` (the trainer's path) gives what sequence mode writes, from a carried state
    and in train mode with gradients (dropout drawn from the same seed), and the same gradients."""
    model = make(name).train()
    obs, is_init = episodes(2, 30, resets=[(1, 17)])
    with torch.no_grad():
        first = run_sequence(model, obs[:, :10], is_init[:, :10])
    state = {k: first[NEXT, k][:, -1] for k in model.state_spec()}
    torch.manual_seed(5)
    out = run_sequence(model, obs[:, 10:], is_init[:, 10:], state)
    torch.manual_seed(5)
    pred, traces = model.sequence(obs[:, 10:], is_init[:, 10:], state)
    assert pred.shape == (2, 20, model.chunk, 16) and torch.equal(pred[..., 0, :], out[ACTION])
    assert sorted(traces) == sorted(model.state_spec())
    assert all(torch.equal(traces[k], out[NEXT, k]) for k in traces)
    params = [p for p in model.parameters() if p.requires_grad]
    if params:
        want = torch.autograd.grad(out[ACTION].square().sum(), params)
        got = torch.autograd.grad(pred[..., 0, :].square().sum(), params)
        assert all(torch.equal(a, b) for a, b in zip(want, got))
    with pytest.raises(ValueError, match="shape"):
        model.sequence(obs, is_init, {k: v[:1] for k, v in state.items()}) if state else model.sequence(obs[0], is_init)


@pytest.mark.parametrize("name", list(FACTORIES))
def test_is_init_mid_row_resets_exactly_there(name):
    """Row = episode A then, from step k, episode B: equals A alone before k and B alone from k."""
    model = make(name)
    k = 13
    obs_a, init_a = episodes(1, 25, seed=2)
    obs_b, init_b = episodes(1, 25, seed=3)
    row = torch.cat([obs_a[:, :k], obs_b[:, :25 - k]], 1)
    row_init = torch.cat([init_a[:, :k], init_b[:, :25 - k]], 1)
    with torch.no_grad():
        both = run_sequence(model, row, row_init)[ACTION]
        alone_a = run_sequence(model, obs_a, init_a)[ACTION]
        alone_b = run_sequence(model, obs_b, init_b)[ACTION]
        no_reset = run_sequence(model, row, init_a)[ACTION]
    assert (both[:, :k] - alone_a[:, :k]).abs().max() < 1e-10
    assert (both[:, k:] - alone_b[:, :25 - k]).abs().max() < 1e-10
    assert (no_reset[:, k] - alone_b[:, 0]).abs().max() > 1e-4  # the reset is what makes them equal


def test_transformer_sees_only_its_context():
    model = make("transformer_w5")
    obs, is_init = episodes(1, 20)
    with torch.no_grad():
        base = run_sequence(model, obs, is_init)[ACTION][:, 12]
        for lag, changes in ((5, False), (4, True)):
            moved = obs.clone()
            moved[:, 12 - lag] += 1.0
            out = run_sequence(model, moved, is_init)[ACTION][:, 12]
            assert ((out - base).abs().max() > 1e-6) == changes


@pytest.mark.parametrize("mode", ["train_no_dropout", "eval", "eval_grad"])
def test_transformer_last_row_path_equals_full_encoder_pass(mode):
    """The last layer run for the used rows only == the last rows of nn.TransformerEncoder on all rows."""
    torch.manual_seed(0)
    model = Transformer(context=5, dropout=0.0 if mode == "train_no_dropout" else 0.25).double()
    model.train(mode == "train_no_dropout")
    inputs = []  # (h, additive mask) that layer 0 receives: the encoder's input
    hook = model.layers.layers[0].register_forward_pre_hook(
        lambda _, args, kwargs: inputs.append((args[0], kwargs["src_mask"])), with_kwargs=True)
    obs, is_init = episodes(2, 9, resets=[(1, 6)])
    with torch.set_grad_enabled(mode != "eval"):
        state = {}
        for t in range(3):  # steps (T = 1) of a filling context: the one-pass branch, 1, 2, 3 rows
            step = model(TensorDict({OBSERVATION: obs[:, t], IS_INIT: is_init[:, t], **state}, [2]))
            state = {k: step[NEXT, k] for k in model.state_spec()}
        seq = run_sequence(model, obs, is_init)  # windows cut by the capacity: one pass per window
        hook.remove()
        (step_h, step_mask), (win_h, win_mask) = inputs[2], inputs[3]
        assert step_h.shape == (2, 3, 32) and win_h.shape == (18, 5, 32)
        full_step = model.head(model.layers(step_h, mask=step_mask))[:, -1]
        full_seq = model.head(model.layers(win_h, mask=win_mask))[:, -1]
    assert (model.normalize_action(step[ACTION]) - full_step).abs().max() < 1e-12
    assert (model.normalize_action(seq[ACTION]).reshape(18, 16) - full_seq).abs().max() < 1e-12


def _oracle_scan(x, delta, a, b, c, h0, reset):
    """Independent reference: the ZOH recursion step by step."""
    h, ys, hs = h0, [], []
    for t in range(x.shape[1]):
        z = delta[:, t, :, None] * a
        h = torch.exp(z) * h * (~reset[:, t]).to(x.dtype)[:, None, None] + torch.expm1(z) / a * b[:, t, None] * x[:, t, :, None]
        hs.append(h)
        ys.append((h * c[:, t, None]).sum(-1))
    return torch.stack(ys, 1), torch.stack(hs, 1)


def test_selective_scan_matches_zoh_and_gradients():
    g = torch.Generator().manual_seed(0)
    bs, t, d, n = 3, 7, 3, 3
    f64 = dict(dtype=torch.float64)
    x, b, c = (torch.randn(bs, t, k, generator=g, **f64) for k in (d, n, n))
    delta = torch.nn.functional.softplus(torch.randn(bs, t, d, generator=g, **f64))
    a = -torch.rand(d, n, generator=g, **f64) * 3 - 0.1
    h0 = torch.randn(bs, d, n, generator=g, **f64)
    reset = torch.zeros(bs, t, dtype=torch.bool)
    reset[1, 4] = reset[2, 0] = True
    args = [v.requires_grad_() for v in (x, delta, a, b, c, h0)]
    y, hs = selective_scan(*args, reset)
    y_ref, hs_ref = _oracle_scan(*args, reset)
    assert (y - y_ref).abs().max() < 1e-12 and (hs - hs_ref).abs().max() < 1e-12
    assert torch.autograd.gradcheck(lambda *v: selective_scan(*v, reset), args)
    # dA -> 0: Bbar -> delta * B (no 0/0), gradients still exact
    tiny = torch.full((d, n), -1e-9, **f64, requires_grad=True)
    y0, hs0 = selective_scan(x, delta, tiny, b, c)
    assert torch.allclose(hs0[:, 0], (delta[:, 0, :, None] * b[:, 0, None] * x[:, 0, :, None]), atol=1e-8)
    assert torch.autograd.gradcheck(lambda a_: selective_scan(x, delta, a_, b, c, h0, reset), (tiny,))


@numba.njit
def _expm1_each(z, out):
    for i in range(z.shape[0]):
        out[i] = _expm1(z[i])


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_kernel_expm1_matches_libm_over_the_range(dtype):
    """The scan kernels' vectorisable expm1: within a few ulp of libm's from tiny to large |z|."""
    z = np.concatenate([np.linspace(-87.0, 88.0, 20001), -np.logspace(-12, 1.9, 2001), np.logspace(-12, 1.9, 2001),
                        [0.0]]).astype(dtype)
    out = np.empty_like(z)
    _expm1_each(z, out)
    ref = np.expm1(z.astype(np.float64))
    rel = np.abs(out - ref) / np.maximum(np.abs(ref), np.finfo(dtype).tiny)
    assert out.dtype == dtype and rel.max() < 8 * np.finfo(dtype).eps, float(rel.max())
    # past float32's range it saturates (exp(-87) ~ 2e-38) rather than returning garbage; NaN stays NaN
    _expm1_each(np.array([-1e4, -np.inf, np.nan], dtype), out[:3])
    assert np.all(out[:2] == dtype(-1.0)) and np.isnan(out[2])


def test_a_fixed_is_a_buffer_and_learned_a_trains():
    fixed = Mamba(a_init={"learn": False, "init": "geometric", "value": -12.5, "ratio": 0.4})
    learned = Mamba(a_init={"learn": True, "init": "constant", "value": -1.0})
    assert torch.allclose(fixed.blocks[0].A, torch.tensor([-12.5, -5.0, -2.0, -0.8]).expand(32, 4))
    assert torch.allclose(learned.blocks[0].A, torch.full((32, 4), -1.0))
    assert all("A" not in name for name, _ in fixed.named_parameters())
    obs, is_init = episodes(2, 20, dtype=torch.float32)
    for model in (fixed, learned):
        before = model.blocks[0].A.detach().clone()
        opt = torch.optim.AdamW(model.parameters(), lr=1e-2)
        loss = model.normalize_action(run_sequence(model.train(), obs, is_init)[ACTION]).pow(2).mean()
        loss.backward()
        opt.step()
        changed = not torch.equal(before, model.blocks[0].A.detach())
        assert changed == (model is learned)
    assert initial_a({"learn": True, "init": "s4d_real", "value": None}, 3)[0].tolist() == [-1.0, -2.0, -3.0]
    with pytest.raises(ValueError, match="value"):
        Mamba(a_init={"learn": False, "init": "geometric", "value": 2.0})


@pytest.mark.parametrize("name", list(FACTORIES))
def test_shapes_keys_and_normalisation(name):
    model = make(name, torch.float32)
    states = {k: (shape, dt or torch.float32) for k, (shape, dt) in model.state_spec().items()}
    assert model.in_keys == [OBSERVATION, IS_INIT, *states] and model.out_keys == [ACTION, *[(NEXT, k) for k in states]]
    obs, is_init = episodes(4, 6, dtype=torch.float32)
    seq = run_sequence(model, obs, is_init)
    assert seq[ACTION].shape == (4, 6, 16)
    for k, (shape, dt) in states.items():
        assert seq[NEXT, k].shape == (4, 6, *shape) and seq[NEXT, k].dtype == dt
    single = model(TensorDict({OBSERVATION: obs[0, 0], IS_INIT: is_init[0, 0]}, []))
    assert single[ACTION].shape == (16,) and all(single[NEXT, k].shape == s for k, (s, _) in states.items())
    with set_recurrent_mode(True):  # batch [T] in sequence mode = one row
        row = model(TensorDict({OBSERVATION: obs[0], IS_INIT: is_init[0]}, [6]))
    assert torch.allclose(row[ACTION], seq[ACTION][0], atol=1e-6)
    # ACTION is physical: normalize_action of it is the network's raw output scale
    assert torch.allclose(model.normalize_action(model.act_mean), torch.zeros(16))
    assert {"obs_mean", "obs_std", "act_mean", "act_std"} <= set(model.state_dict())
    if name == "mamba":
        assert seq[NEXT, MAMBA_SSM].shape == (4, 6, 2, 32, 4) and seq[NEXT, MAMBA_CONV].shape == (4, 6, 2, 32, 3)
    if name == "transformer_w5":
        assert seq[NEXT, TRANSFORMER_CONTEXT].shape == (4, 6, 5, 16)
        assert seq[NEXT, TRANSFORMER_FILL][0, :, 0].tolist() == [1, 2, 3, 4, 5, 5]


def test_clear_errors_on_bad_input():
    model = make("mamba", torch.float32)
    with pytest.raises(ValueError, match="observation"):
        model(TensorDict({OBSERVATION: torch.zeros(3, 15), IS_INIT: torch.zeros(3, 1, dtype=torch.bool)}, [3]))
    with pytest.raises(KeyError, match="is_init"):
        model(TensorDict({OBSERVATION: torch.zeros(3, 16)}, [3]))
    with pytest.raises(ValueError, match="recurrent_state_ssm"):
        model(TensorDict({OBSERVATION: torch.zeros(3, 16), IS_INIT: torch.zeros(3, 1, dtype=torch.bool),
                          MAMBA_SSM: torch.zeros(3, 2, 32, 5)}, [3]))
    with pytest.raises(ValueError, match="act_std"):
        model.set_normalization(torch.zeros(16), torch.ones(16), torch.zeros(16), torch.zeros(16))
    with pytest.raises(ValueError, match="context"):
        Transformer(context=None, max_len=None)


class EchoEnv(EnvBase):
    """Tiny env: the next observation is a squashed copy of the action; episodes of 7 steps."""

    def __init__(self, horizon: int = 7):
        super().__init__(batch_size=torch.Size([]))
        self.horizon = horizon
        self.observation_spec = Composite({OBSERVATION: Unbounded((16,)), "count": Unbounded((1,), dtype=torch.int64)})
        self.action_spec = Unbounded((16,))
        self.reward_spec = Unbounded((1,))

    def _reset(self, td):
        return TensorDict({OBSERVATION: torch.linspace(-1, 1, 16), "count": torch.zeros(1, dtype=torch.int64)}, [])

    def _step(self, td):
        count = td["count"] + 1
        done = count >= self.horizon
        obs = 0.5 * torch.tanh(td[ACTION]) + 0.1 * count.float()
        return TensorDict({OBSERVATION: obs, "count": count, REWARD: torch.zeros(1), DONE: done, TERMINATED: done}, [])

    def _set_seed(self, seed):
        return seed


@pytest.mark.parametrize("name", ["mamba", "lstm", "transformer_w5", "replay_mean"])
def test_primer_and_collector(name):
    """A Collector on an InitTracker env: the actions it records equal one sequence-mode replay."""
    model = make(name, torch.float32)
    env = TransformedEnv(EchoEnv(), Compose(InitTracker(), model.make_tensordict_primer()))
    reset = env.reset()
    for k, (shape, _) in model.state_spec().items():
        assert reset[k].shape == shape and not reset[k].any()
    collector = Collector(env, model, frames_per_batch=20, total_frames=20)
    data = next(iter(collector))
    collector.shutdown()
    assert int(data[IS_INIT].sum()) == 3  # episodes start at steps 0, 7, 14
    with torch.no_grad():
        replay = run_sequence(model, data[OBSERVATION][None], data[IS_INIT][None])
    assert (replay[ACTION][0] - data[ACTION]).abs().max() < 1e-5


def test_replay_plays_its_trajectory_by_the_clock_whatever_it_sees():
    """The calibration baselines: "demo" is the first demonstration as recorded, "mean" the
    time-normalised mean (equal demos resampled give that demo back); the command at step t of an
    episode is row t, the last row held after the end, and the observation changes nothing."""
    targets = _targets()
    demo = _fitted_replay("demo")
    demo.set_normalization(torch.zeros(16), torch.ones(16), torch.zeros(16), torch.ones(16))
    obs, is_init = episodes(2, 40)
    with torch.no_grad():
        a = run_sequence(demo, obs, is_init)[ACTION]
        b = run_sequence(demo, obs * 5.0 + 1.0, is_init)[ACTION]
    assert torch.equal(a, b)
    assert torch.allclose(a[0, :30], targets[0]) and torch.allclose(a[0, 30:], targets[0][-1].expand(10, 16))
    mean = Replay(mode="mean", max_len=64).double()
    mean.fit([targets[1], targets[1].clone()])
    assert torch.allclose(mean.trajectory[:38], targets[1]) and int(mean.length) == 38
    assert not any(p.requires_grad for p in mean.parameters())  # the trainer fits it, no gradient steps
    with pytest.raises(ValueError, match="mode"):
        Replay(mode="median")


@pytest.mark.parametrize("batch", [[], [2]])
def test_fused_mamba_step_keeps_normalisation_and_execution_bounds(batch):
    """The TensorDict call without autograd (one numba kernel) equals the torch step, bounds included."""
    model = make("mamba_gmlp", torch.float32)
    model.bound_actions(torch.full((16,), -0.5), torch.full((16,), 0.4))
    model.clip_inputs(1.5)
    g = torch.Generator().manual_seed(5)
    td = TensorDict({OBSERVATION: torch.randn(*batch, 16, generator=g) * 4, IS_INIT: torch.zeros(*batch, 1, dtype=torch.bool)},
                    batch)
    outs = []
    for grad in (True, False, False):  # torch step; the kernel (writes "next"); the kernel again (finds "next")
        with torch.set_grad_enabled(grad):
            out = model(td.clone() if grad else td)
        outs.append({k: out[k].detach().clone() for k in (ACTION, (NEXT, MAMBA_SSM), (NEXT, MAMBA_CONV))})
        if not grad:
            td = td.update({MAMBA_SSM: out[NEXT, MAMBA_SSM], MAMBA_CONV: out[NEXT, MAMBA_CONV]})
    assert ((outs[0][ACTION] == 0.4) | (outs[0][ACTION] == -0.5)).any()  # the bounds bind
    for k in outs[0]:
        assert (outs[0][k] - outs[1][k]).abs().max() < 1e-6
    assert not torch.equal(outs[1][ACTION], outs[2][ACTION])  # the second call read the state the first wrote


def test_a_whole_episode_transformer_holds_an_episode_that_ran_to_the_limit():
    """With context=None an episode of max_len periods (max_len + 1 recorded observations, the
    initial one too) fits the capacity: the last output still sees the episode's first row."""
    torch.manual_seed(0)
    model = Transformer(context=None, max_len=8, dropout=0.0).double().eval()
    assert model.capacity == 9
    obs, is_init = episodes(1, 9)
    out = run_sequence(model, obs, is_init)[ACTION]
    moved = obs.clone()
    moved[:, 0] += 1.0  # only the first observation differs
    assert (run_sequence(model, moved, is_init)[ACTION][:, -1] - out[:, -1]).abs().max() > 1e-6


@pytest.mark.parametrize("skips", [True, False])
def test_without_skips_every_path_passes_through_the_ssm_state(skips):
    """`skips=False` removes the residual and the D skip: with the SSM's output projection zeroed the
    action no longer depends on the observation; with the skips it still does (the linear path)."""
    torch.manual_seed(0)
    model = Mamba(skips=skips).double().eval()
    with torch.no_grad():
        for block in model.blocks:
            block.out_proj.weight.zero_()
    obs, is_init = episodes(2, 6)
    with torch.no_grad():
        a = run_steps(model, obs, is_init)[0]
        b = run_steps(model, obs + 1.0, is_init)[0]
    assert torch.equal(a, b) != skips
    assert ("D" in dict(model.blocks[0].named_parameters())) == skips
