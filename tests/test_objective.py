"""The training objective's options (conf/objective): motion targets, chunked prediction with temporal
ensembling, and the loss through the closed loop; each the same for every encoder."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from synthetic_demos import write_synthetic_demos
from tensordict import TensorDict
from torchrl.modules import set_recurrent_mode

from ssm_imitation.config import compose, resolved
from ssm_imitation.config_schema import InvalidConfig, validate_config
from ssm_imitation.data.batching import make_batch
from ssm_imitation.keys import ACTION, ACTION_CHUNK, IS_INIT, NEXT, OBSERVATION
from ssm_imitation.models import LSTM, Mamba, Transformer
from ssm_imitation.policy import TemporalEnsemble, make_policy
from ssm_imitation.policy.export import example_inputs, export_step
from ssm_imitation.train import train, train_key
from ssm_imitation.train.objective import (LossPlan, action_base, closed_loop_inputs, objective_loss,
                                           target_stats)

CHUNK = 3
ENCODERS = {
    "mamba": lambda: Mamba(n_blocks=2, chunk=CHUNK, ensemble_decay=0.3),
    "lstm": lambda: LSTM(chunk=CHUNK, ensemble_decay=0.3),
    "transformer": lambda: Transformer(context=5, chunk=CHUNK, ensemble_decay=0.3),
}


def _motion_model(name: str, dtype=torch.float64):
    torch.manual_seed(0)
    model = ENCODERS[name]().to(dtype).eval()
    model.set_action_base(action_base("motion", ["pos", "torque"]))
    model.set_normalization(torch.linspace(-1, 1, 16), torch.linspace(0.5, 2, 16),
                            torch.linspace(0.1, -0.1, 16 * CHUNK), torch.linspace(0.2, 0.05, 16 * CHUNK))
    return model


def _episodes(b: int, t: int, dtype=torch.float64):
    g = torch.Generator().manual_seed(1)
    obs = (torch.randn(b, t, 16, generator=g, dtype=dtype).cumsum(1) * 0.3)
    is_init = torch.zeros(b, t, 1, dtype=torch.bool)
    is_init[:, 0] = True
    is_init[min(1, b - 1), 11] = True  # a second episode inside a row
    return obs, is_init


@pytest.mark.parametrize("name", list(ENCODERS))
def test_chunked_motion_step_mode_equals_sequence_mode(name):
    """Every chunk row in step mode (Mamba: its fused numba kernel) equals sequence mode, and
    `action` is the chunk's row 0."""
    model = _motion_model(name)
    obs, is_init = _episodes(3, 24)
    with torch.no_grad():
        with set_recurrent_mode(True):
            seq = model(TensorDict({OBSERVATION: obs, IS_INIT: is_init}, [3, 24]))
        state, rows = {}, []
        for t in range(24):
            td = model(TensorDict({OBSERVATION: obs[:, t], IS_INIT: is_init[:, t], **state}, [3]))
            rows.append(td[ACTION_CHUNK])
            assert torch.equal(td[ACTION], td[ACTION_CHUNK][:, 0])
            state = {k: td[NEXT, k] for k in model.state_spec()}
    assert seq[ACTION_CHUNK].shape == (3, 24, CHUNK, 16)
    assert (torch.stack(rows, 1) - seq[ACTION_CHUNK]).abs().max() < 1e-5


@pytest.mark.parametrize("fused", [True, False], ids=["fused-step", "torch"])
def test_motion_targets_add_the_follower_back(fused):
    """With the network's output at its mean, the command is the follower's angles and the opposite
    of its torques, plus the mean motion (and at that, within the execution bounds)."""
    model = _motion_model("mamba", torch.float32)
    with torch.no_grad():
        model.head[-1].weight.zero_()
        model.head[-1].bias.zero_()
    obs = torch.randn(4, 16)
    with torch.set_grad_enabled(not fused):
        out = model(TensorDict({OBSERVATION: obs, IS_INIT: torch.ones(4, 1, dtype=torch.bool)}, [4]))
    mean = model.act_mean.view(CHUNK, 16)
    want = torch.cat([obs[:, :8], -obs[:, 8:]], -1)[:, None] + mean
    assert torch.allclose(out[ACTION_CHUNK], want, atol=1e-6)
    model.bound_actions(torch.full((16,), -0.05), torch.full((16,), 0.05))
    with torch.set_grad_enabled(not fused):
        out = model(TensorDict({OBSERVATION: obs, IS_INIT: torch.ones(4, 1, dtype=torch.bool)}, [4]))
    assert out[ACTION_CHUNK].abs().max() <= 0.05 + 1e-7


def test_temporal_ensemble_is_the_weighted_mean_of_every_prediction_for_the_period():
    """ACT's rule by brute force: the command at t is sum_i w_i c_{s_i}[t - s_i] / sum_i w_i over the
    chunks s_0 < s_1 < ... that predicted period t, w_i = exp(-m i); a reset restarts it."""
    k, m, steps, reset_at = 4, 0.5, 12, 7
    g = torch.Generator().manual_seed(3)
    chunks = torch.randn(steps, 2, k, 16, generator=g, dtype=torch.float64)
    ens = TemporalEnsemble(k, m)
    state, got = {}, []
    for t in range(steps):
        td = TensorDict({ACTION_CHUNK: chunks[t], IS_INIT: torch.full((2, 1), t in (0, reset_at)), **state}, [2])
        td = ens(td)
        got.append(td[ACTION])
        state = {key: td[NEXT, key] for key in ens.in_keys[2:]}
    for t in range(steps):
        start = reset_at if t >= reset_at else 0
        sources = list(range(max(start, t - k + 1), t + 1))
        w = torch.tensor([math.exp(-m * i) for i in range(len(sources))], dtype=torch.float64)
        want = sum(wi * chunks[s, :, t - s] for wi, s in zip(w, sources)) / w.sum()
        assert torch.allclose(got[t], want, atol=1e-12), t


def test_the_exported_step_ensembles_as_the_executed_policy():
    enc = _motion_model("mamba", torch.float32)
    policy = make_policy(enc)
    step = export_step(enc).module()
    obs, is_init = _episodes(1, 20, torch.float32)
    _, _, *state = example_inputs(enc)
    td_state, diff = {}, 0.0
    for t in range(20):
        td = TensorDict({OBSERVATION: obs[:, t], IS_INIT: is_init[:, t], **td_state}, [1])
        with torch.no_grad():
            td = policy(td)
        td_state = {k: td[NEXT, k] for k in td.get(NEXT).keys()}
        action, *state = step(obs[:, t], is_init[:, t], *state)
        diff = max(diff, float((action - td[ACTION]).abs().max()))
    assert diff < 1e-5


def test_target_statistics_are_those_of_the_motion(tmp_path):
    cfg = compose(["+model=mamba", f"data.root={tmp_path}", "collect.n_demos=8", "collect.n_train=6"])
    demos = _synthetic(cfg)
    eps = demos.episodes("train")
    base = action_base("motion", ["pos", "torque"])
    mean, std = target_stats(eps, 1, 2, base)
    motion = torch.cat([ep[ACTION][2:] - ep[OBSERVATION][:-2] @ base.T for ep in eps])  # chunk row 1
    assert torch.allclose(mean[16:], motion.mean(0)) and torch.allclose(std[16:], motion.std(0, unbiased=False))
    absolute = target_stats(eps, 1, 1, torch.zeros(16, 16))[1]
    assert (std[:7] < 0.5 * absolute[:7]).all()  # the motion is far smaller than the spread of the angles
    angles_only = action_base("motion_angles", ["pos", "torque"])
    assert torch.equal(angles_only[:8], base[:8]) and not angles_only[8:].any()  # the torques stay absolute


def test_the_closed_loop_passes_feed_the_commands_back_and_the_gradient_runs_through_them():
    obs, is_init = _episodes(2, 12)
    command = torch.randn(2, 12, 16, dtype=torch.float64)
    fed = closed_loop_inputs(obs, command, 1)
    assert torch.equal(fed[:, 1:, :7], command[:, :-1, :7])  # the arm angles follow the command
    assert torch.equal(fed[:, :1], obs[:, :1]) and torch.equal(fed[:, :, 7:], obs[:, :, 7:])  # gripper, torques
    model = _motion_model("lstm").train()
    batch_targets = torch.randn(2, 12, CHUNK, 16, dtype=torch.float64)
    masks = torch.ones(2, 12, CHUNK, dtype=torch.bool)
    one, n1, _ = objective_loss(model, obs, is_init, {}, batch_targets, masks, None, LossPlan(1, rollout=1))
    three, n3, outs = objective_loss(model, obs, is_init, {}, batch_targets, masks, None, LossPlan(1, rollout=3))
    assert n3 == 3 * n1 and len(outs) == 3
    # the third pass's first-step input is recorded, its later inputs are the second pass's commands
    probe = torch.autograd.grad(outs[2][0][:, 5, 0].sum(), outs[1][0], retain_graph=True)[0][..., 0, :]
    assert probe[:, 4, :7].abs().sum() > 0 and probe[:, 5:].abs().sum() == 0 and probe[:, 4, 7:].abs().sum() == 0
    assert three > one


def test_objective_options_train_every_encoder_and_execute(tmp_path):
    """Motion targets, a chunk of 3 with ensembling and 2 closed-loop passes: training runs, the
    checkpoint is self-contained (base, chunk and decay come back with load_policy) and the key
    differs from the absolute objective's."""
    from ssm_imitation import load_policy

    for model in ("mamba", "lstm", "transformer"):
        cfg = compose([f"+model={model}", f"data.root={tmp_path / 'demos'}", "collect.n_demos=8", "collect.n_train=6",
                       "train.epochs=2", "objective=motion", "objective.chunk=3", "objective.rollout=2",
                       "objective.ensemble_decay=0.2", "objective.keyframe_weight=1.0"])
        demos = _synthetic(cfg)
        run = tmp_path / model
        result = train(cfg.train, cfg.model, cfg.window, demos, run, seed=0, key=train_key(cfg),
                       record=resolved(cfg), objective=cfg.objective)
        policy = load_policy(run)
        assert policy.chunk == 3 and policy.ensemble_decay == 0.2
        assert torch.equal(policy.act_base, action_base("motion", ["pos", "torque"]))
        assert result.history[-1]["val_loss"] > 0
        plain = compose([f"+model={model}", f"data.root={tmp_path / 'demos'}", "collect.n_demos=8",
                         "collect.n_train=6", "train.epochs=2"])
        assert train_key(plain) != train_key(cfg)
    batch = make_batch(demos.episodes("train")[:2], 1, 3)
    assert batch.targets.shape[2] == 3 and not batch.masks[0, batch.lengths[0] - 3:, 2].any()


def test_a_blind_replay_refuses_a_learned_objective():
    for override in ("objective=motion", "objective.chunk=4", "objective.rollout=3", "+objective.refit_head=all"):
        cfg = compose(["+model=replay", override])
        with pytest.raises(InvalidConfig, match="blind replay"):
            validate_config(cfg, {"model": "replay"})


_SETS: dict = {}


def _synthetic(cfg):
    key = str(cfg.data.root)
    if key not in _SETS:
        _SETS[key] = write_synthetic_demos(cfg, [30, 34, 38, 30, 42, 36, 31, 40])
    return _SETS[key]


@pytest.mark.parametrize("name", list(ENCODERS))
def test_the_head_refit_is_the_least_squares_optimum_of_the_teacher_forced_loss(name, tmp_path):
    """Only the head's last layer changes, the loss does not rise, and its gradient there is zero."""
    from ssm_imitation.train.refit import last_linear, refit_head

    cfg = compose(["+model=mamba", f"data.root={tmp_path}", "collect.n_demos=8", "collect.n_train=6"])
    batch = make_batch(_synthetic(cfg).episodes("train"), 1, CHUNK)
    batch.obs, batch.targets = batch.obs.double(), batch.targets.double()
    model = _motion_model(name)
    layer = last_linear(model)
    others = {k: v.clone() for k, v in model.state_dict().items() if not k.startswith(_prefix(model, layer))}
    plan = LossPlan(1)

    def loss():
        se, n, _ = objective_loss(model, batch.obs, batch.is_init, {}, batch.targets, batch.masks, None, plan)
        return se / n

    with torch.no_grad():
        before = float(loss())
    refit_head(model, batch)
    after = loss()
    grads = torch.autograd.grad(after, [layer.weight, layer.bias])
    assert float(after.detach()) < before
    assert max(float(g.abs().max()) for g in grads) < 1e-9
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in others.items())


@pytest.mark.parametrize("name", list(ENCODERS))
def test_an_arm_angles_refit_sets_the_arm_rows_of_the_full_refit_and_keeps_the_rest(name, tmp_path):
    """refit_head=arm_angles: each chunk row's arm-angle outputs get the weights a full refit gives
    them (least squares solves each output alone); the gripper and torque outputs keep theirs."""
    from ssm_imitation.train.objective import ARM_ANGLES
    from ssm_imitation.train.refit import last_linear, refit_head

    cfg = compose(["+model=mamba", f"data.root={tmp_path}", "collect.n_demos=8", "collect.n_train=6"])
    batch = make_batch(_synthetic(cfg).episodes("train"), 1, CHUNK)
    batch.obs, batch.targets = batch.obs.double(), batch.targets.double()
    model = _motion_model(name)
    full = copy.deepcopy(model)
    trained = {k: v.clone() for k, v in last_linear(model).state_dict().items()}
    refit_head(model, batch, outputs="arm_angles")
    refit_head(full, batch, outputs="all")
    arm = torch.zeros(model.act_dim, dtype=torch.bool)
    arm[ARM_ANGLES] = True
    arm = arm.repeat(CHUNK)
    for key in ("weight", "bias"):
        got, want, before = last_linear(model).state_dict()[key], last_linear(full).state_dict()[key], trained[key]
        assert torch.allclose(got[arm], want[arm], rtol=1e-7, atol=1e-9)
        assert torch.equal(got[~arm], before[~arm]) and not torch.allclose(got[arm], before[arm])
    with pytest.raises(ValueError, match="refit outputs must be one of all, arm_angles"):
        refit_head(model, batch, outputs="gripper")


def _prefix(model, layer) -> str:
    return next(name for name, module in model.named_modules() if module is layer) + "."


@pytest.mark.parametrize("preset", ["motion_chunk_refit", "motion_chunk_refit_arm"])
def test_a_refit_run_keeps_its_refit_when_run_again(preset, tmp_path):
    from ssm_imitation import load_policy

    cfg = compose(["+model=mamba_paper", "pick=none", f"data.root={tmp_path / 'demos'}", "collect.n_demos=8", "collect.n_train=6",
                   "train.epochs=2", f"objective={preset}", "objective.chunk=3"])
    demos = _synthetic(cfg)
    run = tmp_path / "run"
    first = train(cfg.train, cfg.model, cfg.window, demos, run, seed=0, key=train_key(cfg), record=resolved(cfg),
                  objective=cfg.objective)
    assert first.best_val_loss < min(h["val_loss"] for h in first.history)  # the refit lowered it
    again = train(cfg.train, cfg.model, cfg.window, demos, run, seed=0, key=train_key(cfg), record=resolved(cfg),
                  objective=cfg.objective)
    assert again.best_val_loss == first.best_val_loss
    assert all(torch.equal(a, b) for a, b in zip(load_policy(run).state_dict().values(), first.model.state_dict().values()))
