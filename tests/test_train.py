"""Trainer: targets and masks, splits, normalisation, truncated BPTT chunks, resume, checkpoints."""

from __future__ import annotations

import pytest
import torch
from synthetic_demos import write_synthetic_demos

from ssm_imitation import load_policy
from ssm_imitation.config import ConfigError, compose, resolved
from ssm_imitation.data.batching import make_batch
from ssm_imitation.evaluate.offline import evaluate_offline
from ssm_imitation.keys import ACTION, IS_INIT, LEADER, OBSERVATION, POS, TORQUE
from ssm_imitation.models.sequence import eval_pass
from ssm_imitation.train import CheckpointError, train, train_key
from ssm_imitation.train import trainer as trainer_mod
from ssm_imitation.train.checkpoint import MODEL_FILE, TRAIN_STATE_FILE, load_train_state
from ssm_imitation.train.trainer import normalization_stats, split_train_val

LENGTHS = [30, 34, 38, 30, 42, 36, 31, 40]  # model steps per synthetic demo


def tiny_cfg(tmp_path, *overrides):
    return compose(["+model=mamba", f"data.root={tmp_path / 'demos'}", "collect.n_demos=8", "collect.n_train=6",
                    "train.epochs=3", "train.checkpoint_every=1", *overrides])


def fit(cfg, demos, run):
    """The app's train stage: `train` on the config's subtrees."""
    return train(cfg.train, cfg.model, cfg.window, demos, run, seed=int(cfg.seed), key=train_key(cfg),
                 record=resolved(cfg))


def predict(model, episodes, horizon):
    batch = make_batch(episodes, horizon)
    return batch, eval_pass(model, batch.obs, batch.is_init)[ACTION]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return write_synthetic_demos(tiny_cfg(tmp_path_factory.mktemp("data")), LENGTHS)


@pytest.fixture(scope="module")
def trained(demos, tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    return fit(tiny_cfg(run), demos, run), run


def test_targets_are_the_leader_horizon_steps_ahead_and_masked(demos):
    eps = demos.episodes("train")[:3]
    batch = make_batch(eps, horizon=2)
    for i, ep in enumerate(eps):
        n = ep.batch_size[0]
        want = torch.cat([ep[LEADER, POS], ep[LEADER, TORQUE]], -1)[2:]
        assert torch.equal(batch.target[i, : n - 2], want)
        assert batch.mask[i, : n - 2].all() and not batch.mask[i, n - 2:].any()  # last 2 steps and padding
        assert torch.equal(batch.obs[i, :n], ep[OBSERVATION])
    assert batch.is_init[:, 0].all() and not batch.is_init[:, 1:].any()


def test_validation_split_never_includes_test_demos(demos):
    train_ids, test_ids = demos.indices("train"), demos.indices("test")
    for seed in range(20):
        fit, val = split_train_val(train_ids, 0.17, seed)
        assert val and fit and sorted(fit + val) == sorted(train_ids)
        assert not set(val) & set(test_ids) and not set(fit) & set(test_ids)
    with pytest.raises(ConfigError, match="at least 2 training demos"):
        split_train_val([3], 0.17, 0)


def test_normalisation_comes_from_the_fitting_demos_only(trained, demos):
    result, _ = trained
    fitting = [ep for ep in demos.episodes("train") if int(ep["episode"][0]) in result.fit_episodes]
    obs_mean, obs_std, act_mean, act_std = normalization_stats(fitting, 1)
    assert torch.equal(result.model.obs_mean, obs_mean) and torch.equal(result.model.act_std, act_std)
    everything = normalization_stats(demos.episodes("all"), 1)
    assert not torch.allclose(result.model.obs_mean, everything[0])


def test_recurrent_models_train_in_chunks_with_carried_state(demos, tmp_path, monkeypatch):
    calls = []
    real = trainer_mod.run_sequence

    def spy(model, obs, is_init, state=None):
        calls.append((obs.shape[1], sorted(state or {}), bool(is_init[:, 0].all())))
        return real(model, obs, is_init, state)

    monkeypatch.setattr(trainer_mod, "run_sequence", spy)
    fit(tiny_cfg(tmp_path, "train.epochs=1", "train.batch_size=6"), demos, tmp_path)
    # 5 fitting demos in one batch padded to the longest: chunks of 20, the state carried after the first
    longest = max(LENGTHS[i] for i in demos.indices("train"))
    assert [c[0] for c in calls] == [20] * (longest // 20) + ([longest % 20] if longest % 20 else [])
    assert calls[0][1] == [] and calls[0][2]
    assert all(c[1] == ["recurrent_state_conv", "recurrent_state_ssm"] and not c[2] for c in calls[1:])


def test_loss_falls_and_run_folder_has_curves(trained):
    result, run = trained
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"]
    assert (run / "loss_curve.csv").read_text().splitlines()[0] == "epoch,train_loss,val_loss,wall_s"
    assert (run / "figures" / "loss_curve.png").stat().st_size > 1000


def test_checkpoint_reload_gives_identical_predictions(trained, demos):
    result, run = trained
    test = demos.episodes("test")
    _, want = predict(result.model, test, 1)
    for path in (run, run / MODEL_FILE):
        policy = load_policy(path)
        assert not policy.training
        _, got = predict(policy, test, 1)
        assert torch.equal(got, want)
    # step mode by default: one control step of a batch of 2
    from tensordict import TensorDict

    td = TensorDict({OBSERVATION: test[0][OBSERVATION][:2], IS_INIT: torch.ones(2, 1, dtype=torch.bool)}, [2])
    assert policy(td)[ACTION].shape == (2, 16)


def test_resume_after_interruption_ends_like_an_uninterrupted_run(demos, tmp_path, monkeypatch):
    straight = fit(tiny_cfg(tmp_path / "a"), demos, tmp_path / "a")
    real, calls = trainer_mod._train_epoch, []

    def interrupted(*args):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(trainer_mod, "_train_epoch", interrupted)
    with pytest.raises(KeyboardInterrupt):
        fit(tiny_cfg(tmp_path / "b"), demos, tmp_path / "b")
    assert len(load_train_state(tmp_path / "b" / TRAIN_STATE_FILE)["history"]) == 2
    monkeypatch.setattr(trainer_mod, "_train_epoch", real)
    resumed = fit(tiny_cfg(tmp_path / "b"), demos, tmp_path / "b")
    assert resumed.resumed_from_epoch == 2
    assert [h["train_loss"] for h in resumed.history] == [h["train_loss"] for h in straight.history]
    for k, v in straight.model.state_dict().items():
        assert torch.equal(resumed.model.state_dict()[k], v), k
    # a finished run is not trained again
    again = fit(tiny_cfg(tmp_path / "b"), demos, tmp_path / "b")
    assert again.resumed_from_epoch == 3 and again.best_epoch == straight.best_epoch


def test_a_run_folder_of_another_config_is_not_resumed(trained, demos):
    _, run = trained
    with pytest.raises(ConfigError, match="another config"):
        fit(tiny_cfg(run, "train.lr=0.01"), demos, run)


def test_window_longer_than_an_episode_is_rejected(demos, tmp_path):
    with pytest.raises(ConfigError, match="longer than the shortest training episode"):
        fit(tiny_cfg(tmp_path, "window.length=35"), demos, tmp_path)


def test_damaged_checkpoint_is_a_clear_error(trained, tmp_path):
    _, run = trained
    bad = tmp_path / "cut.safetensors"
    bad.write_bytes((run / MODEL_FILE).read_bytes()[:100])
    with pytest.raises(CheckpointError, match="not a readable safetensors"):
        load_policy(bad)
    with pytest.raises(CheckpointError, match="has no model.safetensors"):
        load_policy(tmp_path)


def test_offline_rmse_joins_angles_and_torques(trained, demos):
    result, run = trained
    cfg = tiny_cfg(run)
    m = evaluate_offline(result.model, demos, horizon=int(cfg.train.horizon))
    assert m["episodes"] == demos.indices("test") and m["n_trials"] == 2
    for a, p, t in zip(m["rmse"]["per_trial"], m["rmse_pos_rad"]["per_trial"], m["rmse_torque_nm"]["per_trial"]):
        assert a == pytest.approx(((p**2 + t**2) / 2) ** 0.5, rel=1e-5)  # 8 angles + 8 torques
    assert m["rmse"]["std"] == pytest.approx(torch.tensor(m["rmse"]["per_trial"]).std().item(), rel=1e-5)
