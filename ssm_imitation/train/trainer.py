"""Offline behaviour cloning with truncated backpropagation through time (paper III, IV-A).

Inputs are the follower's `observation`, targets the leader's angles and torques `horizon` model
steps ahead (absolute, or relative to the follower, over one or `chunk` periods, teacher-forced or
through the closed loop: the `objective` group, `train/objective.py`); MSE on signals normalised
with statistics of the fitting episodes (stored in the model); AdamW. Encoders that carry a state (Mamba, LSTM) run each batch of episodes in chunks of
`window.length` steps and carry the detached state from chunk to chunk; Mamba's state includes
its convolution buffer, so a chunk sees the d_conv - 1 inputs before it and never padding inside
an episode. The Transformer runs whole episodes, its `context` limits what it attends to.
`window=full` trains every encoder on whole episodes.

A validation split carved from the training demos (never the test demos) selects the best epoch.
The run folder gets `model.safetensors` (best validation), `train_state.pt` (resume),
`loss_curve.csv` and `figures/loss_curve.png`; an interrupted run resumes from its last
checkpoint and ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tqdm.auto import tqdm

from ssm_imitation.config import ConfigError
from ssm_imitation.files import atomic_write_text
from ssm_imitation.data.batching import EpisodeBatch, PaddedEpisodes, make_batch
from ssm_imitation.data.store import collection_identity
from ssm_imitation.keys import ACTION, EPISODE, OBSERVATION
from ssm_imitation.models.ensemble import SeedEnsemble, member_key
from ssm_imitation.models.sequence import last_state
from ssm_imitation.seeding import derive_seed, numpy_rng
from ssm_imitation.policy.checkpoint import MODEL_FILE, build_model, save_checkpoint, snapshot_dir, snapshot_epochs
from ssm_imitation.train.checkpoint import TRAIN_STATE_FILE, check_train_state, load_train_state, save_train_state
from ssm_imitation.train.device import resolve_device
from ssm_imitation.train.refit import refit_head
from ssm_imitation.train.objective import (
    ARM_ANGLES,
    LossPlan,
    action_base,
    objective_loss,
    squared_error,
    target_stats,
)

log = logging.getLogger(__name__)

STD_FLOOR = 1e-4  # smallest normalisation std, in the channel's unit (rad or N*m): constant channels
LOSS_CSV = "loss_curve.csv"
LOSS_PNG = "figures/loss_curve.png"
# Config subtrees that decide what a training run computes (data.root, train.checkpoint_every, and the
# execution choices train.device and model.scan do not).
TRAIN_KEY_GROUPS = ("seed", "task", "collect", "bilateral", "data", "model", "window", "a_init", "objective", "train")


@dataclass
class TrainResult:
    """What `train` returns: the best-validation model (eval mode) and how it got there."""

    model: torch.nn.Module
    checkpoint: Path
    history: list[dict]  # per epoch: epoch, train_loss, val_loss (normalised MSE), wall_s, steps (optimiser steps)
    best_epoch: int
    best_val_loss: float
    fit_episodes: list[int]
    val_episodes: list[int]
    resumed_from_epoch: int | None = None  # epochs already done when this call started
    members: list[dict] | None = None  # a seed ensemble's members: their training seeds and summaries

    def summary(self) -> dict:
        """Plain-data summary for metrics.json (a seed ensemble's: member 0's, its own validation
        loss, and every member's under "members")."""
        return {**({"members": self.members} if self.members else {}),
            "epochs": len(self.history),
            "best_epoch": self.best_epoch,
            "best_val_loss": self.best_val_loss,
            "final_train_loss": self.history[-1]["train_loss"],
            "first_train_loss": self.history[0]["train_loss"],
            "wall_s": sum(h["wall_s"] for h in self.history),
            "optimizer_steps": _steps(self.history),  # one per chunk of a batch: whole episodes take few
            "optimizer_steps_to_best": _steps(self.history[:self.best_epoch]),
            "fit_episodes": self.fit_episodes,
            "val_episodes": self.val_episodes,
            "n_parameters": sum(p.numel() for p in self.model.parameters()),
        }


def _steps(history: list[dict]) -> int | None:
    """Optimiser steps over these epochs (None for a history resumed from before steps were kept)."""
    return sum(h["steps"] for h in history) if all("steps" in h for h in history) else None


def train_key(cfg: DictConfig) -> str:
    """Short stable hash of everything that decides the trained weights."""
    parts = {k: (OmegaConf.to_container(cfg[k], resolve=True) if OmegaConf.is_config(cfg[k]) else cfg[k])
             for k in TRAIN_KEY_GROUPS if k in cfg}
    if isinstance(parts.get("data"), dict):
        parts["data"] = {k: v for k, v in parts["data"].items() if k != "root"}
    mean = parts["train"].get("pick", "mean") == "mean"  # the key of the runs before the pick
    parts["train"] = {k: v for k, v in parts["train"].items() if k not in ("checkpoint_every", "device")
                      and not (k == "members" and v == 1)  # one encoder: the key of the runs before members
                      and not (mean and k in ("pick", "pick_trials"))
                      and not (k in ("pick_every", "pick_target") and v is None)}  # the key before these options
    if "collect" in parts:  # how the demos are collected (workers) is not what they are
        parts["collect"] = collection_identity(parts["collect"])
    if isinstance(parts.get("model"), dict):  # how the scan is computed: the same numbers to rounding
        parts["model"] = {k: v for k, v in parts["model"].items() if k != "scan"}
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def split_train_val(train_ids: list[int], val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Seeded split of the training episodes into fitting and validation (at least one each)."""
    if len(train_ids) < 2:
        raise ConfigError(f"need at least 2 training demos to hold one out for validation, got {len(train_ids)}")
    if not 0.0 < val_fraction < 1.0:
        raise ConfigError(f"train.val_fraction must be in (0, 1), got {val_fraction}")
    n_val = min(len(train_ids) - 1, max(1, round(len(train_ids) * val_fraction)))
    perm = numpy_rng(seed, "train", "val_split").permutation(len(train_ids))
    ids = sorted(train_ids)
    val = sorted(ids[i] for i in perm[:n_val])
    return [i for i in ids if i not in val], val


def normalization_stats(episodes, horizon: int, chunk: int = 1, base: torch.Tensor | None = None
                        ) -> tuple[torch.Tensor, ...]:
    """(obs_mean, obs_std [obs], target mean, target std [chunk * 16]) over all steps with a target;
    the target is the leader less `base` @ observation (`objective.action_base`; None: absolute)."""
    obs = torch.cat([ep[OBSERVATION] for ep in episodes])
    if base is None:
        base = torch.zeros(episodes[0][ACTION].shape[-1], obs.shape[-1])
    act_mean, act_std = target_stats(episodes, horizon, chunk, base)
    return obs.mean(0), obs.std(0, unbiased=False).clamp_min(STD_FLOOR), act_mean, act_std.clamp_min(STD_FLOOR)


def check_lengths(window_length: int | None, horizon: int, period_s: float, episodes) -> None:
    """Reject a window or horizon (model steps of `period_s` s) that does not fit the shortest episode."""
    shortest = min(int(ep.batch_size[0]) for ep in episodes)
    w = window_length
    if w is not None and w > shortest:
        raise ConfigError(
            f"window.length={w} steps ({w * period_s:g} s) is longer than the shortest training episode "
            f"({shortest} steps, {shortest * period_s:g} s); use a shorter window or window=full")
    if horizon >= shortest:
        raise ConfigError(f"train.horizon={horizon} steps leaves no target in a {shortest}-step episode")


def _train_epoch(model, optimizer, fit: PaddedEpisodes, tc, window: int | None, gen: torch.Generator,
                 plan: LossPlan) -> tuple[float, float, int]:
    """One pass over the fitting episodes (padded once); returns the mean normalised squared error, the mean
    global gradient norm before clipping and the number of optimiser steps (one per window of
    `window` steps, None: whole episodes)."""
    model.train()
    order = torch.randperm(len(fit), generator=gen).tolist()
    total, count = 0.0, 0
    norms = []
    params = [p for p in model.parameters() if p.requires_grad]
    # plain values: a DictConfig's attribute costs tens of microseconds, and these are read at every step
    batch_size, horizon, self_feedback = int(tc.batch_size), int(tc.horizon), float(tc.robust.self_feedback)
    grad_clip = None if tc.grad_clip is None else float(tc.grad_clip)
    for start in range(0, len(order), batch_size):
        batch = fit.take(order[start:start + batch_size])
        batch.obs = perturb_inputs(model, batch.obs, tc.robust, gen)
        weights = plan.weights(batch.targets, batch.masks)
        t_max = batch.obs.shape[1]
        step = window or t_max
        state: dict = {}
        for s in range(0, t_max, step):
            masks = batch.masks[:, s:s + step]
            if not masks[..., 0].any():  # masks are prefixes: nothing valid beyond this window either
                break
            obs, init, targets = batch.obs[:, s:s + step], batch.is_init[:, s:s + step], batch.targets[:, s:s + step]
            w = None if weights is None else weights[:, s:s + step]
            se, n, passes = objective_loss(model, obs, init, state, targets, masks, w, plan)
            if self_feedback > 0:  # the same targets from inputs that carry its own predictions
                fed = feed_back(obs, passes[0][0][..., 0, :].detach(), self_feedback, horizon, gen)
                e, m = squared_error(model, model.sequence(fed, init, state)[0], targets, masks, w)
                se, n = se + e, n + m
            optimizer.zero_grad(set_to_none=True)
            (se / n).backward()
            se = se.detach()
            if grad_clip is not None:
                norms.append(float(torch.nn.utils.clip_grad_norm_(params, grad_clip)))
            else:
                norms.append(float(torch.nn.utils.get_total_norm([p.grad for p in params if p.grad is not None])))
            optimizer.step()
            total, count = total + se.item(), count + n
            if window:
                state = last_state(passes[-1][1])
    return total / count, sum(norms) / len(norms), len(norms)


def perturb_inputs(model, obs: torch.Tensor, robust: DictConfig, gen: torch.Generator) -> torch.Tensor:
    """A training batch's inputs [B, T, obs] (physical) with the robustness perturbations of
    `train.robust`: Gaussian noise of `input_noise_std` normalised units, and each input channel of
    a sequence hidden (set to the demos' mean) with probability `channel_dropout`. Drawn from `gen`
    (the batch-order generator: a resumed run draws the same)."""
    noise, drop = float(robust.input_noise_std), float(robust.channel_dropout)
    if noise > 0:  # drawn on the CPU (the generator's device), so every device draws the same
        obs = obs + noise * model.obs_std * torch.randn(obs.shape, generator=gen).to(obs.device)
    if drop > 0:
        hidden = (torch.rand(obs.shape[0], 1, obs.shape[2], generator=gen) < drop).to(obs.device)
        obs = torch.where(hidden, model.obs_mean.expand_as(obs), obs)
    return obs


def feed_back(obs: torch.Tensor, predicted: torch.Tensor, share: float, horizon: int,
              gen: torch.Generator) -> torch.Tensor:
    """Inputs [B, T, obs] whose follower arm angles at step t + horizon are, at a share `share` of
    the steps, the model's own prediction of the leader angles made at step t (`predicted`
    [B, T, act], physical): under the bilateral controller the follower goes where the command
    goes, so this is what the policy will see of its own errors in closed loop. The gripper
    (held by the object when grasping) and the torques keep their recorded values."""
    fed = obs.clone()
    use = (torch.rand(obs.shape[0], obs.shape[1] - horizon, 1, generator=gen) < share).to(obs.device)
    fed[:, horizon:, ARM_ANGLES] = torch.where(use, predicted[:, :-horizon, ARM_ANGLES], obs[:, horizon:, ARM_ANGLES])
    return fed


def execution_bounds(model, fit, horizon: int, robust: DictConfig) -> None:
    """Set the execution-time bounds of `train.robust` on `model`: commands within the fitting demos'
    [min, max] widened by `output_margin` of the range, normalised inputs within +- `input_clip`."""
    if robust.output_margin is not None:
        act = torch.cat([ep[ACTION][horizon:] for ep in fit])
        lo, hi = act.min(0).values, act.max(0).values
        widen = float(robust.output_margin) * (hi - lo)
        model.bound_actions(lo - widen, hi + widen)
    if robust.input_clip is not None:
        model.clip_inputs(float(robust.input_clip))


def validation_loss(model, batch: EpisodeBatch, plan: LossPlan) -> float:
    """The training objective's mean normalised squared error on whole episodes (`make_batch` of
    them, on the model's device; eval mode, no gradient)."""
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            se, n, _ = objective_loss(model, batch.obs, batch.is_init, {}, batch.targets, batch.masks,
                                      plan.weights(batch.targets, batch.masks), plan)
    finally:
        model.train(was_training)
    return float(se) / n


def _write_loss_curve(run_dir: Path, history: list[dict]) -> None:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=["epoch", "train_loss", "val_loss", "wall_s", "lr", "grad_norm", "steps"],
                            extrasaction="ignore")
    writer.writeheader()
    writer.writerows(history)
    atomic_write_text(run_dir / LOSS_CSV, buf.getvalue())


def train(train_cfg: DictConfig, model_cfg: DictConfig, window_cfg: DictConfig, demos, run_dir: str | Path, *,
          seed: int, key: str, record: dict, logger=None, objective: DictConfig | None = None,
          figures: bool = True, enough: Callable[[int, TrainResult], bool] | None = None) -> TrainResult:
    """Train the encoder of `model_cfg` on `demos` (a `Demos`); checkpoints and loss curves go to `run_dir`
    (the curve's figure too, with `figures`).

    `objective` (the `objective` config section; None: absolute targets, teacher-forced) sets what
    the encoder predicts and the loss (`train/objective.py`); the model's `chunk` comes with `model_cfg`.

    `key` (`train_key`) identifies the run for resuming; `record` (the resolved run config, plain
    data) is stored with the weights, so `load_policy` can rebuild the encoder. A finished run of
    the same key in `run_dir` is returned without training again; an unfinished one resumes from
    `train_state.pt`. `enough(i, result)`, where given, is asked after each member i of a seed
    ensemble is trained (`train.pick_target`): True trains no more members. `logger` (a
    `torchrl.record.loggers.Logger`, optional) gets per epoch train/loss, train/val_loss, train/lr,
    train/grad_norm and train/epoch_time_s (step = epoch; after a resume, the epochs since the last
    checkpoint are logged again). With `train.pick_every` each member also writes its weights at
    those epochs, refit as its best ones, to `<member>/epoch<E>/model.safetensors`.
    """
    run_dir = Path(run_dir)
    tc = train_cfg
    if int(tc.epochs) < 1 or int(tc.batch_size) < 1 or int(tc.checkpoint_every) < 1:
        raise ConfigError(f"train.epochs, train.batch_size and train.checkpoint_every must be >= 1, got "
                          f"{tc.epochs}, {tc.batch_size}, {tc.checkpoint_every}")
    by_id = {int(ep[EPISODE][0]): ep for ep in demos.episodes("train")}
    fit_ids, val_ids = split_train_val(list(by_id), float(tc.val_fraction), int(seed))
    fit, val = [by_id[i] for i in fit_ids], [by_id[i] for i in val_ids]
    check_lengths(window_cfg.length, int(tc.horizon), float(demos.meta["task"]["control_period"]), fit + val)
    threads = torch.get_num_threads()
    if tc.num_threads:
        torch.set_num_threads(int(tc.num_threads))
    try:
        train_seed = int(seed) if tc.seed is None else int(tc.seed)  # a replicate's weights and batch order
        fit_args = dict(ids=(fit_ids, val_ids), episodes=(fit, val), label=demos.meta["task"]["name"], logger=logger,
                        objective=objective, obs_signals=list(demos.meta["collect"]["obs_signals"]), figures=figures)
        members = int(tc.get("members", 1))
        if members > 1 or _picks(tc):
            return _fit_members(tc, model_cfg, window_cfg.length, run_dir, seed=train_seed, members=members, key=key,
                                record=record, enough=enough, **fit_args)
        return _fit(tc, model_cfg, window_cfg.length, run_dir, seed=train_seed, key=key, record=record, **fit_args)
    finally:
        torch.set_num_threads(threads)


def _fit(tc: DictConfig, model_cfg: DictConfig, window_length: int | None, run_dir: Path, *, seed: int, key: str,
         record: dict, ids, episodes, label: str, logger=None, objective: DictConfig | None = None,
         obs_signals: list[str], figures: bool) -> TrainResult:
    """The training loop of `train` (resume, epochs, checkpoints, loss curve)."""
    (fit_ids, val_ids), (fit, val) = ids, episodes
    device = resolve_device(tc.get("device"))
    torch.manual_seed(derive_seed(seed, "train", "init"))
    model = build_model(model_cfg)  # initialised on the CPU: the same weights whatever the device
    base = action_base("absolute" if objective is None else str(objective.target), obs_signals)
    model.set_action_base(base)
    model.set_normalization(*normalization_stats(fit, int(tc.horizon), model.chunk, base))
    execution_bounds(model, fit, int(tc.horizon), tc.robust)
    plan = LossPlan.of(objective, int(tc.horizon), fit)
    if not any(p.requires_grad for p in model.parameters()):  # nothing to train: fitted on the CPU
        return _fit_baseline(model, tc, run_dir, key=key, record=record, ids=ids, episodes=episodes, plan=plan,
                             figures=figures)
    model.to(device)
    # fused: one kernel over all parameters (4x faster a step than the per-tensor loop on the CPU,
    # the same update to float rounding)
    optimizer = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad],
                                  lr=float(tc.lr), weight_decay=float(tc.weight_decay), fused=True)
    gen = torch.Generator().manual_seed(derive_seed(seed, "train", "shuffle"))
    window = window_length if model.carries_state else None

    fit_batches = PaddedEpisodes(fit, int(tc.horizon), model.chunk, device)
    val_batch = make_batch(val, int(tc.horizon), model.chunk).to(device)
    history: list[dict] = []
    best = {"epoch": 0, "val_loss": math.inf, "weights": None}
    keep = set(snapshot_epochs(tc.get("pick_every") if _picks(tc) else None,
                               int(tc.epochs)))
    snapshots: dict[int, dict] = {}  # epoch -> weights at its end, for the pick (train.pick_every)
    saved = load_train_state(run_dir / TRAIN_STATE_FILE)
    resumed_from = None
    if saved is not None:
        if saved["key"] != key:
            raise ConfigError(f"{run_dir} holds a training run of another config (key {saved['key']}, this one {key});"
                              " use a new run folder")
        check_train_state(run_dir, saved)
        model.load_state_dict(saved["model"])
        optimizer.load_state_dict(saved["optimizer"])
        torch.set_rng_state(saved["torch_rng"])
        gen.set_state(saved["shuffle_rng"])
        history, best, snapshots = saved["history"], saved["best"], saved.get("snapshots", {})
        resumed_from = len(history)
        log.info("resuming %s from epoch %d", run_dir, resumed_from)

    def checkpoint() -> None:  # the policy first: a resumable state always has its policy beside it
        info = {"train_key": key, "best_epoch": best["epoch"], "best_val_loss": best["val_loss"],
                "epochs_trained": len(history), "epochs": int(tc.epochs), "complete": len(history) >= tc.epochs}
        save_checkpoint(run_dir / MODEL_FILE, best["weights"], record, info)
        _write_loss_curve(run_dir, history)
        save_train_state(run_dir / TRAIN_STATE_FILE, {
            "key": key, "model": _on_cpu(model.state_dict()), "optimizer": optimizer.state_dict(),
            "torch_rng": torch.get_rng_state(), "shuffle_rng": gen.get_state(), "history": history, "best": best,
            **({"snapshots": snapshots} if keep else {})})

    epochs = int(tc.epochs)
    bar = tqdm(range(len(history), epochs), initial=len(history), total=epochs,
               desc=f"train {type(model).__name__} {label}", dynamic_ncols=True, leave=False)
    for epoch in bar:
        t0 = time.perf_counter()
        lr = float(optimizer.param_groups[0]["lr"])
        train_loss, grad_norm, steps = _train_epoch(model, optimizer, fit_batches, tc, window, gen, plan)
        val_loss = validation_loss(model, val_batch, plan)
        history.append({"epoch": epoch + 1, "train_loss": train_loss, "val_loss": val_loss,
                        "wall_s": time.perf_counter() - t0, "lr": lr, "grad_norm": grad_norm, "steps": steps})
        if logger is not None:
            for name, field in (("loss", "train_loss"), ("val_loss", "val_loss"), ("lr", "lr"),
                                ("grad_norm", "grad_norm"), ("epoch_time_s", "wall_s")):
                logger.log_scalar(f"train/{name}", history[-1][field], step=epoch + 1)
        if not (math.isfinite(train_loss) and math.isfinite(val_loss)):
            fix = "lower train.lr" if tc.grad_clip is not None else "lower train.lr or set train.grad_clip"
            raise ConfigError(f"training diverged at epoch {epoch + 1} (train loss {train_loss}, val loss {val_loss});"
                              f" {fix} (train.lr={tc.lr}, train.grad_clip={tc.grad_clip})")
        if val_loss < best["val_loss"]:
            best = {"epoch": epoch + 1, "val_loss": val_loss, "weights": _on_cpu(model.state_dict())}
        if epoch + 1 in keep:
            snapshots[epoch + 1] = _on_cpu(model.state_dict())
        bar.set_postfix(train=f"{train_loss:.4f}", val=f"{val_loss:.4f}", best=best["epoch"])
        if (epoch + 1) % int(tc.checkpoint_every) == 0 or epoch + 1 == epochs:
            checkpoint()
    bar.close()
    finished_before = resumed_from is not None and resumed_from >= epochs
    if finished_before and not (run_dir / MODEL_FILE).is_file():
        checkpoint()
    if figures and (not finished_before or not (run_dir / LOSS_PNG).is_file()):
        from ssm_imitation.report.figures import plot_loss_curve  # matplotlib, only where a figure is drawn

        plot_loss_curve(history, run_dir / LOSS_PNG)

    refit = "none" if objective is None else str(objective.get("refit_head", "none"))

    def refit_scored(weights: dict) -> float:
        """Load `weights`, refit the head (objective.refit_head) on the fitting demos; the validation loss."""
        model.load_state_dict(weights)
        if refit != "none":
            every = fit_batches.padded  # the fitting demos, one batch
            refit_head(model, every, plan.weights(every.targets, every.masks), refit)
        return validation_loss(model, val_batch, plan)

    if refit != "none" and not best.get("refit"):
        best = {**best, "val_loss": refit_scored(best["weights"]), "weights": _on_cpu(model.state_dict()),
                "refit": True}
        log.info("head refit by least squares (%s): val %.5f", refit, best["val_loss"])
        checkpoint()
    for e in sorted(set(snapshots) - {best["epoch"]}):  # the pick's other candidates, refit as the best is
        file = snapshot_dir(run_dir, e) / MODEL_FILE
        if finished_before and file.is_file():  # this training wrote it (the state's key is this run's)
            continue
        info = {"train_key": key, "best_epoch": e, "best_val_loss": refit_scored(snapshots[e]),
                "epochs_trained": e, "epochs": int(tc.epochs), "complete": True}
        save_checkpoint(file, _on_cpu(model.state_dict()), record, info)
    model.load_state_dict(best["weights"])
    model.cpu().eval()  # executed on the CPU (Mamba's fused step kernel) whatever it trained on
    log.info("trained %d epochs, best val %.5f at epoch %d", len(history), best["val_loss"], best["epoch"])
    return TrainResult(model=model, checkpoint=run_dir / MODEL_FILE, history=history, best_epoch=best["epoch"],
                       best_val_loss=best["val_loss"], fit_episodes=fit_ids, val_episodes=val_ids,
                       resumed_from_epoch=resumed_from)


def _picks(tc: DictConfig) -> bool:
    """Whether the run picks its executed weights by validation trials (`train.pick=validation`)."""
    return tc.get("pick", "mean") == "validation"


def _fit_members(tc: DictConfig, model_cfg: DictConfig, window_length: int | None, run_dir: Path, *, seed: int,
                 members: int, key: str, record: dict, enough: Callable[[int, TrainResult], bool] | None = None,
                 **fit_args) -> TrainResult:
    """A seed ensemble (`train.members`): member i trained by `_fit` from training seed
    seed * members + i in run_dir/member<i> (its own checkpoint, loss curve and resumable state, a
    run of one encoder), then their `SeedEnsemble` as the run's checkpoint (unless `train.pick`
    chooses among them; with one member, the pick's, the model is that member), with its own
    validation loss. `enough` (see `train`) may stop before the last member. The history is member
    0's; the summary lists every trained member's."""
    seeds = [seed * members + i for i in range(members)]
    results = []
    for i, member_seed in enumerate(seeds):
        (run_dir / member_key(i)).mkdir(parents=True, exist_ok=True)
        member_record = {**record, "train": {**record.get("train", {}), "members": 1, "seed": member_seed}}
        args = {**fit_args, "logger": fit_args.get("logger") if i == 0 else None}  # member 0's curves logged
        results.append(_fit(tc, model_cfg, window_length, run_dir / member_key(i), seed=member_seed,
                            key=f"{key}/{member_key(i)}", record=member_record, **args))
        if enough is not None and i + 1 < members and enough(i, results[-1]):
            break
    seeds = seeds[:len(results)]
    ensemble = SeedEnsemble([r.model for r in results]).eval() if len(results) > 1 else results[0].model
    horizon, (fit, val) = int(tc.horizon), fit_args["episodes"]
    plan = LossPlan.of(fit_args.get("objective"), horizon, fit)
    val_loss = results[0].best_val_loss if len(results) == 1 else \
        validation_loss(ensemble, make_batch(val, horizon, ensemble.chunk), plan)
    if not _picks(tc):  # with pick=validation the run's checkpoint is the picked member's (the app's)
        info = {"train_key": key, "members": members, "best_val_loss": val_loss, "epochs": int(tc.epochs),
                "complete": True}
        save_checkpoint(run_dir / MODEL_FILE, ensemble.state_dict(), record, info)
    if len(results) > 1:
        log.info("seed ensemble of %d members (training seeds %d-%d): val %.5f", len(results), seeds[0], seeds[-1],
                 val_loss)
    first = results[0]
    return TrainResult(model=ensemble, checkpoint=run_dir / MODEL_FILE, history=first.history,
                       best_epoch=first.best_epoch, best_val_loss=val_loss, fit_episodes=first.fit_episodes,
                       val_episodes=first.val_episodes, resumed_from_epoch=first.resumed_from_epoch,
                       members=[{"seed": s, **r.summary()} for s, r in zip(seeds, results)])


def _on_cpu(state: dict) -> dict:
    """A detached CPU copy of a state dict (what checkpoints store, whatever the training device)."""
    return {k: v.detach().to("cpu", copy=True) for k, v in state.items()}


def _fit_baseline(model, tc: DictConfig, run_dir: Path, *, key: str, record: dict, ids, episodes,
                  plan: LossPlan, figures: bool) -> TrainResult:
    """A model without trainable parameters (a calibration baseline, `models.Replay`) is fitted from
    the fitting demos' targets in one pass, recorded as one epoch with its losses."""
    (fit_ids, val_ids), (fit, val) = ids, episodes
    horizon = int(tc.horizon)
    t0 = time.perf_counter()
    model.fit([ep[ACTION][horizon:] for ep in fit])
    loss = [validation_loss(model, make_batch(eps, horizon, model.chunk), plan) for eps in (fit, val)]
    history = [{"epoch": 1, "train_loss": loss[0], "val_loss": loss[1],
                "wall_s": time.perf_counter() - t0}]
    info = {"train_key": key, "best_epoch": 1, "best_val_loss": history[0]["val_loss"], "epochs_trained": 1,
            "epochs": 1, "complete": True}
    save_checkpoint(run_dir / MODEL_FILE, model.state_dict(), record, info)
    _write_loss_curve(run_dir, history)
    if figures:
        from ssm_imitation.report.figures import plot_loss_curve

        plot_loss_curve(history, run_dir / LOSS_PNG)
    log.info("fitted %s from %d demos (no parameters), val %.5f", type(model).__name__, len(fit), history[0]["val_loss"])
    return TrainResult(model=model.eval(), checkpoint=run_dir / MODEL_FILE, history=history, best_epoch=1,
                       best_val_loss=history[0]["val_loss"], fit_episodes=fit_ids, val_episodes=val_ids)
