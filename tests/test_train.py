"""Trainer: targets and masks, splits, normalisation, truncated BPTT chunks, resume, checkpoints."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from interrupt import interrupt_training_at
from synthetic_demos import write_synthetic_demos

from ssm_imitation import load_policy
from ssm_imitation.config import ConfigError, compose, resolved
from ssm_imitation.data.batching import PaddedEpisodes, make_batch
from ssm_imitation.evaluate.offline import evaluate_offline
from ssm_imitation.keys import ACTION, IS_INIT, LEADER, OBSERVATION, POS, TORQUE
from ssm_imitation.models.sequence import eval_pass
from ssm_imitation.policy.checkpoint import MODEL_FILE, CheckpointError
from ssm_imitation.train import train, train_key
from ssm_imitation.models.base import Encoder
from ssm_imitation.train import trainer as trainer_mod
from ssm_imitation.train.checkpoint import TRAIN_STATE_FILE, load_train_state
from ssm_imitation.train.trainer import normalization_stats, split_train_val

LENGTHS = [30, 34, 38, 30, 42, 36, 31, 40]  # model steps per synthetic demo


def tiny_cfg(tmp_path, *overrides):
    # absolute one-step targets, whose statistics are the demos' (test_objective.py: the other targets)
    return compose(["+model=mamba", "objective=absolute", f"data.root={tmp_path / 'demos'}", "collect.n_demos=8",
                    "collect.n_train=6", "train.epochs=3", "train.checkpoint_every=1", *overrides])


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


def test_a_batch_taken_from_the_episodes_padded_once_is_make_batchs(demos):
    """Training pads its episodes once and takes each batch's rows: the very tensors `make_batch`
    builds of those episodes (padded to the batch's longest, not to the longest of all)."""
    eps = demos.episodes("train")
    padded = PaddedEpisodes(eps, horizon=1, chunk=3)
    lengths = [int(ep.batch_size[0]) for ep in eps]
    rows = sorted(range(len(eps)), key=lambda i: lengths[i])[:2][::-1]  # the two shortest, out of order
    got, want = padded.take(rows), make_batch([eps[i] for i in rows], 1, 3)
    assert got.obs.shape[1] == max(lengths[i] for i in rows) < max(lengths)
    for name in ("obs", "is_init", "targets", "masks"):
        assert torch.equal(getattr(got, name), getattr(want, name)), name
    assert got.lengths == want.lengths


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
    real = Encoder.sequence

    def spy(model, obs, is_init, state=None):
        if model.training:  # (not the validation passes)
            calls.append((obs.shape[1], sorted(state or {}), bool(is_init[:, 0].all())))
        return real(model, obs, is_init, state)

    monkeypatch.setattr(Encoder, "sequence", spy)
    result = fit(tiny_cfg(tmp_path, "train.epochs=1", "train.batch_size=6"), demos, tmp_path)
    # 5 fitting demos in one batch padded to the longest: chunks of 20, the state carried after the first
    longest = max(LENGTHS[i] for i in demos.indices("train"))
    assert [c[0] for c in calls] == [20] * (longest // 20) + ([longest % 20] if longest % 20 else [])
    assert calls[0][1] == [] and calls[0][2]
    assert all(c[1] == ["recurrent_state_conv", "recurrent_state_ssm"] and not c[2] for c in calls[1:])
    # one optimiser step per chunk; a whole episode is one chunk (metrics.json says how many)
    assert result.summary()["optimizer_steps"] == len(calls) >= 2
    whole = fit(tiny_cfg(tmp_path / "full", "train.epochs=2", "train.batch_size=6", "window=full"), demos, tmp_path / "full")
    assert whole.summary()["optimizer_steps"] == 2 and whole.summary()["optimizer_steps_to_best"] == whole.best_epoch


def test_loss_falls_and_run_folder_has_curves(trained):
    result, run = trained
    assert result.history[-1]["train_loss"] < result.history[0]["train_loss"]
    assert (run / "loss_curve.csv").read_text().splitlines()[0] == "epoch,train_loss,val_loss,wall_s,lr,grad_norm,steps"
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
    restore = interrupt_training_at(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):
        fit(tiny_cfg(tmp_path / "b"), demos, tmp_path / "b")
    assert len(load_train_state(tmp_path / "b" / TRAIN_STATE_FILE)["history"]) == 2
    restore()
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


def test_a_diverged_training_stops_and_says_what_to_lower(demos, tmp_path, monkeypatch):
    """A NaN loss ends training with the epoch and the settings to change (with a gradient clip
    already set, only the learning rate is left to lower)."""
    import ssm_imitation.train.trainer as trainer

    monkeypatch.setattr(trainer, "_train_epoch", lambda *a, **k: (float("nan"), 1.0, 1))
    with pytest.raises(ConfigError, match=r"diverged at epoch 1 .*; lower train.lr \(train.lr=0.001, train.grad_clip=1.0\)"):
        fit(tiny_cfg(tmp_path), demos, tmp_path)
    with pytest.raises(ConfigError, match="lower train.lr or set train.grad_clip"):
        fit(tiny_cfg(tmp_path / "noclip", "train.grad_clip=null"), demos, tmp_path / "noclip")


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


def test_robustness_perturbations_only_in_training_passes(demos, tmp_path, monkeypatch):
    """Input noise and channel dropout change the inputs of training batches only: validation
    (model selection) and the offline RMSE see the demonstrations as recorded."""
    cfg = tiny_cfg(tmp_path, "train.epochs=2", "robust=all", "train.robust.channel_dropout=0.5")
    calls = []
    real = trainer_mod.perturb_inputs
    monkeypatch.setattr(trainer_mod, "perturb_inputs", lambda *a: calls.append(1) or real(*a))
    val_inputs = []
    real_val = trainer_mod.validation_loss

    def spy_val(model, batch, plan):
        val_inputs.append(batch.obs.clone())
        return real_val(model, batch, plan)

    monkeypatch.setattr(trainer_mod, "validation_loss", spy_val)
    result = fit(cfg, demos, tmp_path)
    assert len(calls) == 2  # one batch per epoch (5 fitting demos, batches of 6)
    assert all(torch.equal(x, val_inputs[0]) for x in val_inputs)  # the recorded inputs, every epoch

    model = result.model
    g = torch.Generator().manual_seed(0)
    obs = torch.cat([ep[OBSERVATION] for ep in demos.episodes("train")])[None].expand(4, -1, -1)
    rob = OmegaConf.create({"input_noise_std": 0.0, "channel_dropout": 0.0})
    assert torch.equal(trainer_mod.perturb_inputs(model, obs, rob, g), obs)
    rob.channel_dropout = 0.5
    hidden = trainer_mod.perturb_inputs(model, obs, rob, g)
    masked = (hidden == model.obs_mean).all(dim=1)  # [4, 16]: a channel hidden for the whole sequence
    assert masked.any() and not masked.all() and torch.equal(hidden[~masked[:, None, :].expand_as(obs)],
                                                             obs[~masked[:, None, :].expand_as(obs)])
    rob.channel_dropout, rob.input_noise_std = 0.0, 0.1
    noisy = trainer_mod.perturb_inputs(model, obs, rob, g)
    ratio = ((noisy - obs) / model.obs_std).std()
    assert 0.09 < float(ratio) < 0.11  # 0.1 in normalised units


def test_output_bound_and_input_clip_hold_in_execution(demos, tmp_path):
    """robust=bound: the checkpoint carries the bounds (the fitting demos' range + 10 %, inputs
    within 4 stds); in eval mode (execution, offline evaluation) no command leaves them, whatever the
    input; in training the network's output is not clipped."""
    cfg = tiny_cfg(tmp_path, "train.epochs=1", "robust=bound")
    result = fit(cfg, demos, tmp_path)
    policy = load_policy(tmp_path)
    targets = torch.cat([torch.cat([ep[LEADER, POS], ep[LEADER, TORQUE]], -1)[1:] for ep in demos.episodes("train")
                         if int(ep["episode"][0]) in result.fit_episodes])
    span = targets.max(0).values - targets.min(0).values
    assert torch.allclose(policy.act_hi, targets.max(0).values + 0.1 * span)
    assert float(policy.obs_clip) == 4.0
    absurd = TensorDict({OBSERVATION: torch.full((3, 16), 1e3), IS_INIT: torch.ones(3, 1, dtype=torch.bool)}, [3])
    for _ in range(5):
        a = policy(absurd.clone())[ACTION]
        assert bool(((a >= policy.act_lo) & (a <= policy.act_hi)).all())
    policy.train()
    with torch.no_grad():
        raw = policy(absurd.clone())[ACTION]
    assert not bool(((raw >= policy.act_lo) & (raw <= policy.act_hi)).all())  # unbounded while training


def _flip_a_weight_byte(path, state: dict) -> None:
    """Flip one byte inside the stored bytes of the best weights' first tensor (the zip and pickle
    around it stay intact: a loader without a digest reads other weights without an error)."""
    name = sorted(state["best"]["weights"])[0]
    raw = state["best"]["weights"][name].numpy().tobytes()
    data = bytearray(path.read_bytes())
    at = data.find(raw[:64])
    assert at >= 0
    data[at + 3] ^= 0x40
    path.write_bytes(bytes(data))


def _snapshot(run):
    return {p.name: p.read_bytes() for p in run.iterdir() if p.is_file()}


def test_a_damaged_or_edited_train_state_is_refused_before_anything_is_used(trained, demos, tmp_path):
    """A flipped byte, best weights scaled by 100 and re-saved (its digest then right), a state of
    the old format: one-line CheckpointError on resume, nothing rewritten (also with
    model.safetensors deleted: no checkpoint is re-derived from the state)."""
    import shutil

    _, source = trained
    state = load_train_state(source / TRAIN_STATE_FILE)
    run = tmp_path / "flipped"
    shutil.copytree(source, run)
    _flip_a_weight_byte(run / TRAIN_STATE_FILE, state)
    before = _snapshot(run)
    with pytest.raises(CheckpointError, match="train_state.pt is damaged: its state does not match the sha256"):
        fit(tiny_cfg(run), demos, run)
    (run / MODEL_FILE).unlink()
    with pytest.raises(CheckpointError, match="is damaged"):
        fit(tiny_cfg(run), demos, run)
    assert _snapshot(run) == {k: v for k, v in before.items() if k != MODEL_FILE}  # nothing re-derived

    run = tmp_path / "scaled"
    shutil.copytree(source, run)
    edited = {**state, "best": {**state["best"], "weights": {k: v * 100 for k, v in state["best"]["weights"].items()}}}
    trainer_mod.save_train_state(run / TRAIN_STATE_FILE, edited)
    before = _snapshot(run)
    with pytest.raises(CheckpointError, match=r"train_state.pt: its best weights \(epoch \d\) are not those of "
                                              r"model.safetensors"):
        fit(tiny_cfg(run), demos, run)
    assert _snapshot(run) == before

    run = tmp_path / "old"
    shutil.copytree(source, run)
    torch.save(state, run / TRAIN_STATE_FILE)  # as train states were written before the digest
    with pytest.raises(CheckpointError, match="is not a training state of format 'ssm_imitation.train_state/2'"):
        fit(tiny_cfg(run), demos, run)


def test_a_kill_between_the_checkpoint_and_the_train_state_still_resumes(trained, demos, tmp_path, monkeypatch):
    """model.safetensors is written before train_state.pt: killed in between, the checkpoint is an
    epoch ahead of the state; that is no mismatch, and the resumed run ends as an uninterrupted one."""
    straight, _ = trained
    real, calls = trainer_mod.save_train_state, []

    def killed_before_the_last(path, state):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(path, state)

    monkeypatch.setattr(trainer_mod, "save_train_state", killed_before_the_last)
    with pytest.raises(KeyboardInterrupt):
        fit(tiny_cfg(tmp_path / "b"), demos, tmp_path / "b")
    monkeypatch.setattr(trainer_mod, "save_train_state", real)
    assert len(load_train_state(tmp_path / "b" / TRAIN_STATE_FILE)["history"]) == 2
    resumed = fit(tiny_cfg(tmp_path / "b"), demos, tmp_path / "b")
    assert resumed.resumed_from_epoch == 2 and resumed.best_epoch == straight.best_epoch
    for k, v in straight.model.state_dict().items():
        assert torch.equal(resumed.model.state_dict()[k], v), k


def test_a_seed_ensemble_trains_runs_of_its_members_seeds_and_executes_their_mean(demos, tmp_path):
    """train.members=2 at train.seed=1: members from training seeds 2 and 3, each bit for bit what a
    run of one encoder at that seed trains; the run's policy is their mean (sequence and step mode),
    reloaded from its checkpoint; the train key of one member is that of the runs before members."""
    from ssm_imitation.models import SeedEnsemble
    from ssm_imitation.policy.export import export_step

    run = tmp_path / "ensemble"
    cfg = tiny_cfg(run, "train.members=2", "train.seed=1")
    result = fit(cfg, demos, run)
    test = demos.episodes("test")
    alone = []
    for i, seed in enumerate((2, 3)):
        solo = tmp_path / f"seed{seed}"
        solo_model = fit(tiny_cfg(solo, f"train.seed={seed}"), demos, solo).model
        member = load_policy(run / f"member{i}")
        assert all(torch.equal(member.state_dict()[k], v) for k, v in solo_model.state_dict().items())
        alone.append(predict(solo_model, test, 1)[1])
    assert (alone[0] - alone[1]).abs().max() > 1e-4  # the members differ
    policy = load_policy(run)
    assert isinstance(policy, SeedEnsemble) and len(policy.members) == 2 and policy.label == "Mamba x2"
    _, got = predict(policy, test, 1)
    assert torch.allclose(got, (alone[0] + alone[1]) / 2, atol=1e-6)
    batch = make_batch(test, 1)
    state, keys = {}, [k for k in policy.in_keys if k not in (OBSERVATION, IS_INIT)]
    with torch.no_grad():
        for t in range(4):  # step mode, each member carrying its own state: the sequence's numbers
            td = policy(TensorDict({OBSERVATION: batch.obs[:, t], IS_INIT: batch.is_init[:, t], **state}, [len(test)]))
            assert (td[ACTION] - got[:, t]).abs().max() < 1e-5
            state = {k: td[("next", *k)] for k in keys}
    assert [m["seed"] for m in result.summary()["members"]] == [2, 3]
    assert evaluate_offline(policy, demos, horizon=1)["rmse"]["mean"] > 0
    with pytest.raises(ValueError, match="seed ensemble"):
        export_step(policy)
    one = tiny_cfg(run)
    without = OmegaConf.create(OmegaConf.to_container(one))
    del without.train["members"]
    assert train_key(one) == train_key(without) != train_key(cfg)
