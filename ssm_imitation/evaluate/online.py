"""Closed-loop evaluation (paper section IV-C, Table II): the policy replaces leader and operator.

Every control period the policy (step mode, its state carried by TorchRL's primer and
`InitTracker`) reads the follower's `observation` and outputs the leader reference `action`
[16], which the BILATERAL controller tracks at 500 Hz. The period is `evaluate.control_period`
(null = the task's; 0.025 s runs a 100 ms model "4x speed"). An optional first-order low-pass
filter (`evaluate.lpf_tau`) smooths the output. Trials run through the TorchRL wrapper with
`env.rollout`; `evaluate.batch` > 1 runs that many trials side by side in a `SerialEnv` (one
trial per sub-env, each with its own state; a finished sub-env is no longer stepped).

Trial seeds come from `seeding.derive_seed(seed, "evaluate_online", task, trial)`, a stream
distinct from the collection's; they are checked against the demonstration seeds.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs import Compose, InitTracker, SerialEnv, TransformedEnv
from tqdm import tqdm

from ssm_imitation.data.atomic import atomic_write_json, atomic_write_text
from ssm_imitation.evaluate import metrics as M
from ssm_imitation.evaluate.lpf import LowPassFilter
from ssm_imitation.evaluate.online_report import (
    details_table,
    plot_reference_vs_follower,
    success_table,
    write_records,
    write_video,
)
from ssm_imitation.keys import ACTION, DONE, FOLLOWER, LEADER, N_AXES, NEXT, OBJECTS, POS
from ssm_imitation.seeding import derive_seed

log = logging.getLogger(__name__)

UP_DOWN_TASKS = ("up_down_repetitive", "up_down_twice")
OUT_DIR = "online"  # sub-folder of the run folder
JOINT_LIMIT_MARGIN = 0.01  # rad: a follower angle this close to its range counts as at the joint limit


# ---------------------------------------------------------------- configuration


def execution_period(cfg: DictConfig) -> float:
    """Model period at execution (s): `evaluate.control_period`, or the task's."""
    period = cfg.evaluate.control_period
    period = float(cfg.task.control_period if period is None else period)
    if not period > 0:
        raise ValueError(f"evaluate.control_period must be > 0 s, got {period}")
    return period


def trial_seeds(cfg: DictConfig, n: int | None = None) -> list[int]:
    """The seeds of the closed-loop trials (stream "evaluate_online", distinct from collection)."""
    n = int(cfg.evaluate.trials if n is None else n)
    if n < 1:
        raise ValueError(f"evaluate.trials must be >= 1, got {n}")
    return [derive_seed(int(cfg.seed), "evaluate_online", str(cfg.task.name), i) for i in range(n)]


def model_label(cfg: DictConfig, policy) -> str:
    """Row label in the paper's style, e.g. "Mamba (w=20, 4x speed)" or "Transformer (w=T, LPF 0.3 s)"."""
    parts = [f"w={cfg.window.name.removeprefix('w')}" if cfg.window.name != "full" else "w=T"]
    speed = float(cfg.task.control_period) / execution_period(cfg)
    if not math.isclose(speed, 1.0):
        parts.append(f"{speed:g}x speed")
    if cfg.evaluate.lpf_tau is not None:
        parts.append(f"LPF {float(cfg.evaluate.lpf_tau):g} s")
    return f"{type(policy).__name__} ({', '.join(parts)})"


# ---------------------------------------------------------------- policy and env


class TimedModule(TensorDictModuleBase):
    """Wrap a TensorDict module to count its calls and its wall time (s)."""

    def __init__(self, module: TensorDictModuleBase):
        super().__init__()
        self.module = module
        self.in_keys, self.out_keys = list(module.in_keys), list(module.out_keys)
        self.calls, self.seconds = 0, 0.0

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        t0 = time.perf_counter()
        out = self.module(td)
        self.seconds += time.perf_counter() - t0
        self.calls += 1
        return out


def make_actor(policy: TensorDictModuleBase, lpf_tau: float | None, period_s: float) -> TimedModule:
    """The executed policy: the encoder, then the low-pass filter if `lpf_tau` (s) is set, timed."""
    mod = policy if lpf_tau is None else TensorDictSequential(policy, LowPassFilter(lpf_tau, period_s))
    return TimedModule(mod)


def _primers(actor: TimedModule) -> list:
    mods = actor.module.module if isinstance(actor.module, TensorDictSequential) else [actor.module]
    return [m.make_tensordict_primer() for m in mods if hasattr(m, "make_tensordict_primer")]


def make_policy_env(cfg: DictConfig, period_s: float, seed: int = 0, render: bool = False):
    """One task env under TorchRL whose BILATERAL controller follows the policy's action.

    The controller's reference is a `PolicyReference(bilateral.policy_reference, period_s)`: the
    action is held ("hold") or interpolated ("interpolate") over the period. `render` builds the
    offscreen renderer (for the video).
    """
    from ssm_imitation.envs.factory import make_torchrl_env  # first: registers robot and controller
    from ssm_imitation.control.reference import PolicyReference

    env = make_torchrl_env(cfg.task, cfg.bilateral, seed=seed, control_period=period_s,
                           obs_signals=tuple(cfg.collect.obs_signals), render=render)
    reference = PolicyReference(str(cfg.bilateral.policy_reference), period_s)
    env.task_env.robots[0].composite_controller.set_reference(reference)  # kept across resets
    return env


def with_policy_transforms(base, actor: TimedModule) -> TransformedEnv:
    """`base` (one env or a SerialEnv) + InitTracker + the actor's primers (its state keys)."""
    return TransformedEnv(base, Compose(InitTracker(), *_primers(actor)))


def make_eval_env(cfg: DictConfig, actor: TimedModule, period_s: float, batch: int = 1, seed: int = 0,
                  render: bool = False) -> TransformedEnv:
    """The env of the trials: one policy env, or `batch` of them side by side in a SerialEnv."""
    def make_one():
        return make_policy_env(cfg, period_s, seed=seed, render=render)

    return with_policy_transforms(make_one() if batch == 1 else SerialEnv(batch, make_one), actor)


def _sub_envs(env: TransformedEnv) -> list:
    """The task envs (robosuite) under the transforms: the SerialEnv's workers, or the one env."""
    base = env.base_env
    if isinstance(base, SerialEnv):
        if base.is_closed:
            base.start()
        return [e.task_env for e in base._envs]  # SerialEnv keeps its workers in `_envs` (same process)
    return [base.task_env]


def _frame(task_env, camera: str, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """One RGB frame [H, W, 3] uint8 of the offscreen renderer."""
    return task_env.sim.render(width=size[0], height=size[1], camera_name=camera)[::-1].copy()


# ---------------------------------------------------------------- trials


@dataclass
class Trial:
    """One closed-loop trial: commands [T, 16] and the follower angles after each [T, 8] (rad)."""

    index: int
    seed: int
    reference: np.ndarray
    follower: np.ndarray
    success: bool | None  # None: the task has no success criterion (up-down motions)
    failure_kind: str | None
    saturated: bool  # some axis hit its torque limit
    at_joint_limit: bool  # some arm joint came within JOINT_LIMIT_MARGIN of its range
    placement_mm: float | None  # object placement error at the start: distance (mm) on the table
                                # from its nominal place (None without objects)


def _outcome(task_env) -> tuple[bool | None, str | None]:
    """(success, failure kind) at the end of a trial; success is None for the motion-only tasks."""
    if not task_env.object_poses():  # up-down tasks: no success criterion (paper), only saturation
        return None, task_env.failure_kind()
    success = bool(task_env.success())
    return success, None if success else task_env.failure_kind()


def run_trials(env: TransformedEnv, actor: TimedModule, seeds: list[int], max_steps: int, first_index: int = 0,
               frames: list | None = None, camera: str = "sideview") -> list[Trial]:
    """Run one trial per seed side by side (len(seeds) = the env's batch; 1 for an unbatched env).

    A finished sub-env is no longer stepped (TorchRL partial steps) and each trial's data ends at
    its first done. `frames`, if given, receives the first trial's frame after every control
    period from robosuite camera `camera` (the env needs `render`).
    """
    subs = _sub_envs(env)
    if len(seeds) != len(subs):
        raise ValueError(f"{len(seeds)} seeds for an env of {len(subs)} trials")
    for sub, s in zip(subs, seeds):
        sub.set_seed(int(s))  # the next reset places the objects from this seed
    callback = None if frames is None else (lambda *_: frames.append(_frame(subs[0], camera)))
    with torch.no_grad():
        if env.batch_size:
            data = env.rollout(max_steps, actor, callback=callback, break_when_all_done=True, break_when_any_done=False)
        else:
            data = env.rollout(max_steps, actor, callback=callback, break_when_any_done=True)[None]
    if frames is not None:  # rollout calls back after every step but the last
        frames.append(_frame(subs[0], camera))
    spec = env.action_spec
    low = spec.low.reshape(-1, 2 * N_AXES)[0, M.ARM].double().numpy()  # joint ranges (rad)
    high = spec.high.reshape(-1, 2 * N_AXES)[0, M.ARM].double().numpy()
    trials = []
    for i, (sub, s) in enumerate(zip(subs, seeds)):
        d = data[i]
        done = d[NEXT, DONE].reshape(-1)
        n = int(done.nonzero()[0, 0]) + 1 if done.any() else len(done)
        follower = d[NEXT, FOLLOWER, POS][:n].double().numpy()
        arm = follower[:, M.ARM]
        success, kind = _outcome(sub)
        nominal = sub.anchors()
        offsets = [float(np.linalg.norm(d[OBJECTS, name][0, :2].double().numpy() - nominal[name][:2])) * 1e3
                   for name in sub.object_poses() if name in nominal]
        trials.append(Trial(
            index=first_index + i, seed=int(s), reference=d[ACTION][:n].double().numpy(), follower=follower,
            success=success, failure_kind=kind, saturated=bool(sub.saturated),
            at_joint_limit=bool(((arm < low + JOINT_LIMIT_MARGIN) | (arm > high - JOINT_LIMIT_MARGIN)).any()),
            placement_mm=max(offsets) if offsets else None))
    return trials


# ---------------------------------------------------------------- metrics per trial and summary


MIN_STEPS = 10  # smoothness and stop metrics need at least this many steps (the FFT, 1 s of stillness)


def trial_record(trial: Trial, dt: float, cutoff_hz: float, demos_pos: list[np.ndarray] | None,
                 updown: M.UpDownAxis | None) -> dict:
    """The per-trial metrics (plain JSON values); smoothness is None for a trial under MIN_STEPS."""
    ref_arm, fol_arm = trial.reference[:, M.ARM], trial.follower[:, M.ARM]
    long = len(trial.reference) >= MIN_STEPS
    return {
        "trial": trial.index, "seed": trial.seed, "success": trial.success, "failure_kind": trial.failure_kind,
        "placement_mm": trial.placement_mm, "saturated": trial.saturated, "at_joint_limit": trial.at_joint_limit,
        "steps": len(trial.reference), "duration_s": round(len(trial.reference) * dt, 6),
        "jerk_reference": M.mean_squared_jerk(ref_arm, dt) if long else None,
        "jerk_follower": M.mean_squared_jerk(fol_arm, dt) if long else None,
        "hf_share_reference": M.high_frequency_share(ref_arm, dt, cutoff_hz) if long else None,
        "hf_share_follower": M.high_frequency_share(fol_arm, dt, cutoff_hz) if long else None,
        "hf_rms_reference": M.high_frequency_rms(ref_arm, dt, cutoff_hz) if long else None,
        "hf_rms_follower": M.high_frequency_rms(fol_arm, dt, cutoff_hz) if long else None,
        "tracking_rms": M.tracking_error(trial.reference[:, :N_AXES], trial.follower),
        "trajectory_rms": M.trajectory_error(trial.follower, demos_pos) if demos_pos else None,
        "cycles": updown.cycles(trial.follower) if updown is not None else None,
        "stops_after_two": updown.stops_after(trial.follower, dt) if updown is not None and long else None,
    }


def _mean(records: list[dict], key: str):
    vals = [float(r[key]) for r in records if r[key] is not None]
    return float(np.mean(vals)) if vals else None


def summarize(records: list[dict], cutoff_hz: float) -> dict:
    """Success count with its Wilson interval (None for tasks without a success criterion),
    failure tally, and the trial means of the metrics."""
    n = len(records)
    judged = [r["success"] for r in records if r["success"] is not None]
    k = sum(judged) if judged else None
    out = {"trials": n, "successes": k, "success_rate": None if k is None else k / n,
           "success_ci95": None if k is None else list(M.wilson_interval(k, n)),
           "failures": M.failure_tally([r["failure_kind"] for r in records]), "hf_cutoff_hz": cutoff_hz}
    placements = [r["placement_mm"] for r in records if r["placement_mm"] is not None]
    out["placement_mm_max"] = max(placements) if placements else None
    for key in ("saturated", "at_joint_limit", "jerk_reference", "jerk_follower", "hf_share_reference",
                "hf_share_follower", "hf_rms_reference", "hf_rms_follower", "tracking_rms", "trajectory_rms",
                "stops_after_two"):
        out[key] = _mean(records, key)
    return out


# ---------------------------------------------------------------- demonstrations


def _load_demos(cfg: DictConfig):
    """The task's demonstration set if it was collected (for seeds and the up-down references)."""
    from ssm_imitation.data import demo_folder, is_finalized, load_demos

    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    return load_demos(folder) if is_finalized(folder) else None


def _demo_references(cfg: DictConfig, demos) -> tuple[list[np.ndarray] | None, M.UpDownAxis | None, dict]:
    """Test-split follower angles (up-down tasks), the up-down axis (up_down_twice), demo smoothness."""
    if demos is None:
        return None, None, {}
    eps = demos.episodes("test") or demos.episodes("all")
    period = float(demos.meta["task"]["control_period"])
    leader = [e[(LEADER, POS)].double().numpy()[:, M.ARM] for e in eps]
    cutoff = float(cfg.evaluate.hf_cutoff_hz)
    baseline = {"demo_jerk_reference": float(np.mean([M.mean_squared_jerk(x, period) for x in leader])),
                "demo_hf_share_reference": float(np.mean([M.high_frequency_share(x, period, cutoff) for x in leader])),
                "demo_hf_rms_reference": float(np.mean([M.high_frequency_rms(x, period, cutoff) for x in leader]))}
    if cfg.task.name not in UP_DOWN_TASKS:
        return None, None, baseline
    pos = [e[(FOLLOWER, POS)].double().numpy() for e in eps]
    axis = M.UpDownAxis.from_demos(pos) if cfg.task.name == "up_down_twice" else None
    return pos, axis, baseline


def _check_seeds_disjoint(seeds: list[int], demos) -> None:
    if demos is None:
        return
    shared = set(seeds) & {int(e["seed"]) for e in demos.meta["episodes"]}
    if shared:
        raise ValueError(f"closed-loop trial seeds {sorted(shared)} are demonstration seeds; "
                         "trials must use unseen object placements")


# ---------------------------------------------------------------- the stage


def evaluate_online(cfg: DictConfig, policy: TensorDictModuleBase, run_dir, demos=None) -> dict:
    """Run `evaluate.trials` closed-loop trials of `policy` on `cfg.task`; write the outputs.

    Writes under `run_dir/online/`: `table.md` (Table II row + details), `trials.csv` /
    `trials.json` (per trial), `summary.json`, `reference_vs_follower.png`, and `trial.mp4`
    when `evaluate.video`. `demos` (a `Demos`) defaults to the task's cached set when present.
    Returns the summary dict.
    """
    ev = cfg.evaluate
    period = execution_period(cfg)
    speed = float(cfg.task.control_period) / period
    cutoff = float(ev.hf_cutoff_hz) * speed  # the motion runs `speed` times faster
    seeds = trial_seeds(cfg)
    demos = _load_demos(cfg) if demos is None else demos
    _check_seeds_disjoint(seeds, demos)
    demos_pos, updown, baseline = _demo_references(cfg, demos)
    max_steps = int(math.ceil(float(cfg.task.max_duration) / period - 1e-9))
    if int(ev.batch) < 1:
        raise ValueError(f"evaluate.batch must be >= 1 (trials side by side), got {ev.batch}")
    batch = min(int(ev.batch), len(seeds))

    policy.eval()
    actor = make_actor(policy, ev.lpf_tau, period)
    trials: list[Trial] = []
    frames: list | None = [] if ev.video else None
    run_s = 0.0
    env = make_eval_env(cfg, actor, period, batch=batch, seed=seeds[0], render=bool(ev.video))
    try:
        with tqdm(total=len(seeds), desc=f"online {cfg.task.name}", unit="trial") as bar:
            for start in range(0, len(seeds), batch):
                chunk = seeds[start:start + batch]
                if len(chunk) < batch:  # the last, smaller group gets its own env
                    env.close()
                    env = make_eval_env(cfg, actor, period, batch=len(chunk), seed=chunk[0])
                t0 = time.perf_counter()
                trials += run_trials(env, actor, chunk, max_steps, first_index=start,
                                     frames=frames if start == 0 else None, camera=str(ev.video_camera))
                run_s += time.perf_counter() - t0
                bar.update(len(chunk))
    finally:
        env.close()

    records = [trial_record(t, period, cutoff, demos_pos, updown) for t in trials]
    summary = {"task": str(cfg.task.name), "label": model_label(cfg, policy), "control_period": period,
               "lpf_tau": ev.lpf_tau, "reference": str(cfg.bilateral.policy_reference), **summarize(records, cutoff), **baseline,
               "trial_wall_s": run_s / len(trials), "model_share": actor.seconds / run_s}
    out = Path(run_dir) / OUT_DIR
    write_records(out, records)
    atomic_write_json(out / "summary.json", summary)
    row = {"label": summary["label"], "task": summary["task"],
           "successes": "-" if summary["successes"] is None else summary["successes"], "trials": summary["trials"]}
    atomic_write_text(out / "table.md", success_table([row]) + "\n" + details_table(summary))
    plot_reference_vs_follower(out / "reference_vs_follower.png", _figure_traces(trials), period)
    if frames:
        write_video(out / "trial.mp4", frames, fps=1.0 / period)
    log.info("online %s: %s/%d successes, results in %s", cfg.task.name, row["successes"], len(trials), out)
    return summary


def _figure_traces(trials: list[Trial]) -> dict:
    """A success and a failure if both occurred, else the first and the last trial."""
    ok = [t for t in trials if t.success]
    bad = [t for t in trials if t.success is False]
    picks = [ok[0], bad[0]] if ok and bad else [trials[0], trials[-1]][: min(2, len(trials))]
    traces = {}
    for t in picks:
        verdict = {True: "success", False: f"failure ({t.failure_kind})", None: "no success criterion"}[t.success]
        traces[f"trial {t.index}: {verdict}"] = {"reference": t.reference[:, :N_AXES], "follower": t.follower}
    return traces
