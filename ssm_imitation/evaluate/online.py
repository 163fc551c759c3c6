"""Closed-loop evaluation (paper section IV-C, Table II): the policy replaces leader and operator.

Every control period the executed policy (`ssm_imitation.policy`: the encoder in step mode, its
state carried by TorchRL's primers and `InitTracker`, optionally low-pass filtered) reads the
follower's `observation` and outputs the leader reference `action` [16], which the BILATERAL
controller tracks at 500 Hz. The period is `evaluate.control_period` (null = the task's; 0.025 s
runs a 100 ms model "4x speed"). Trials run through the TorchRL wrapper with `env.rollout`;
`evaluate.batch` > 1 runs that many trials side by side in a `SerialEnv` (one trial per sub-env,
each with its own state; a finished sub-env is no longer stepped).

With `evaluate.link=udp` the policy is served over the control-PC link and the evaluation plays
the control PC (`ssm_imitation.evaluate.control_pc`): deadlines, held references, trials stopped by a lost
link (failure kind "link_lost"), and the round trip and misses of each trial in the records.

Trial seeds come from `seeding.derive_seed(seed, "evaluate_online", task, trial)`, a stream
distinct from the collection's; they are checked against the demonstration seeds.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictModuleBase
from tqdm import tqdm

from ssm_imitation.files import atomic_write_json, atomic_write_text
from ssm_imitation.envs.factory import make_eval_env
from ssm_imitation.evaluate import metrics as M
from ssm_imitation.evaluate.online_report import (
    details_table,
    plot_envelope,
    plot_reference_vs_follower,
    success_table,
    write_records,
    write_video,
)
from ssm_imitation.envs.detect import PHASES
from ssm_imitation.envs.scene import Scene
from ssm_imitation.evaluate.envelope import Envelope, channel_names
from ssm_imitation.evaluate.control_pc import LINK_LOST, LinkPolicy, link_key, local_server, parse_address, rollout
from ssm_imitation.keys import ACTION, DONE, FOLLOWER, LEADER, N_AXES, NEXT, OBJECTS, OBSERVATION, POS
from ssm_imitation.policy import execution_period, make_policy, policy_primers
from ssm_imitation.policy.udp_link import PolicyClient, latency_stats, observation_envelope, session_mark_file
from ssm_imitation.seeding import derive_seed

log = logging.getLogger(__name__)

OUT_DIR = "online"  # sub-folder of the run folder
JOINT_LIMIT_MARGIN = 0.01  # rad: a follower angle this close to its range counts as at the joint limit


SPLITS = ("test", "validation")  # trial seed streams: the reported trials, and those a selection may look at


def trial_seeds(seed: int, task_name: str, n: int, split: str = "test", first: int = 0) -> list[int]:
    """The seeds of `n` closed-loop trials of `split`, the stream's trials `first` .. `first` + n - 1:
    "test" (stream "evaluate_online", the reported trials) or "validation" (stream
    "evaluate_online/validation", for choosing a configuration); both distinct from the
    collection's seeds and from each other."""
    if int(n) < 1:
        raise ValueError(f"evaluate.trials must be >= 1, got {n}")
    if int(first) < 0:
        raise ValueError(f"evaluate.first_trial must be >= 0, got {first}")
    if split not in SPLITS:
        raise ValueError(f"evaluate.split must be one of {SPLITS}, got {split!r}")
    stream = "evaluate_online" if split == "test" else "evaluate_online/validation"
    return [derive_seed(int(seed), stream, str(task_name), i) for i in range(int(first), int(first) + int(n))]


def model_label(model: str, window: str, speed: float = 1.0, lpf_tau_s: float | None = None) -> str:
    """Row label in the paper's style, e.g. "Mamba (w=20, 4x speed)" or "Transformer (w=T, LPF 0.3 s)"
    from the model's name, the window option's name (w20, full), the speed-up and the LPF (s)."""
    parts = [f"w={window.removeprefix('w')}" if window != "full" else "w=T"]
    if not math.isclose(speed, 1.0):
        parts.append(f"{speed:g}x speed")
    if lpf_tau_s is not None:
        parts.append(f"LPF {float(lpf_tau_s):g} s")
    return f"{model} ({', '.join(parts)})"


def _frame(task_env, camera: str, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """One RGB frame [H, W, 3] uint8 of the offscreen renderer."""
    return task_env.sim.render(width=size[0], height=size[1], camera_name=camera)[::-1].copy()


@dataclass
class Trial:
    """One closed-loop trial: commands [T, 16] as the robot got them (held to its joint ranges and
    torque limits, as the controller holds them) and the follower angles after each [T, 8] (rad)."""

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
    observation: np.ndarray  # [T, 16] what the policy saw at each step (follower angles rad, torques N*m)
    phase: str | None  # the furthest task phase reached (envs.detect.PHASES; None: nothing touched / no objects)
    phase_times: dict  # phase -> first time (s)
    contacts: list  # contact events [(t s, kind)]: "gripper", "fixture_side" (a wall or rim), "fixture_floor"
    scene: dict | None  # the trial's scene draw (envs.scene.Scene)
    link: dict | None = None  # through the link: LinkPolicy.trial_stats() (round trips ms, misses, stopped)
    held_commands: int = 0  # commands held to the robot's joint ranges and torque limits (server or controller)


def run_trials(env, subs: Sequence, policy: TensorDictModuleBase, seeds: list[int], first_index: int = 0,
               frames: list | None = None, camera: str = "sideview") -> list[Trial]:
    """Run one trial per seed side by side in `env` (from `make_eval_env`) whose task envs are `subs`
    (len(seeds) = len(subs)); each trial lasts at most the task env's horizon.

    A finished sub-env is no longer stepped (TorchRL partial steps) and each trial's data ends at
    its first done. With a `LinkPolicy` (one env) a trial also ends where the link stopped it
    (failure kind "link_lost"). `frames`, if given, receives the first trial's frame after every control
    period from robosuite camera `camera` (the env needs `render`).
    """
    if len(seeds) != len(subs):
        raise ValueError(f"{len(seeds)} seeds for an env of {len(subs)} trials")
    for sub, s in zip(subs, seeds):
        sub.set_seed(int(s))  # the next reset places the objects from this seed
    callback = None if frames is None else (lambda *_: frames.append(_frame(subs[0], camera)))
    max_steps = max(int(sub.horizon) for sub in subs)
    link = isinstance(policy, LinkPolicy)
    if link and env.batch_size:
        raise ValueError("a trial through the link runs in one env (evaluate.batch=1)")
    with torch.no_grad():
        if link:
            data = rollout(env, policy, max_steps, callback=callback)[None]
        elif env.batch_size:
            data = env.rollout(max_steps, policy, callback=callback, break_when_all_done=True, break_when_any_done=False)
        else:
            data = env.rollout(max_steps, policy, callback=callback, break_when_any_done=True)[None]
    if frames is not None:  # rollout calls back after every step but the last
        frames.append(_frame(subs[0], camera))
    spec = env.action_spec
    lo, hi = spec.low.reshape(-1, 2 * N_AXES)[0], spec.high.reshape(-1, 2 * N_AXES)[0]  # the robot's envelope
    arm_lo, arm_hi = lo[M.ARM].double().numpy(), hi[M.ARM].double().numpy()  # the arm's joint ranges (rad)
    trials = []
    for i, (sub, s) in enumerate(zip(subs, seeds)):
        d = data[i]
        done = d[NEXT, DONE].reshape(-1)
        n = int(done.nonzero()[0, 0]) + 1 if done.any() else len(done)
        follower = d[NEXT, FOLLOWER, POS][:n].double().numpy()
        arm = follower[:, M.ARM]
        outcome = sub.outcome()
        success, failure_kind = outcome.success, outcome.failure_kind
        if link and policy.stopped:
            success, failure_kind = (None if success is None else False), LINK_LOST
        history = sub.history
        held = sub.held_commands + (policy.client.held if link else 0)  # by the controller, or by the server
        if held:
            log.warning("trial %d: %d of %d commands held to the robot's joint ranges and torque limits",
                        first_index + i, held, n)
        nominal = sub.anchors()
        offsets = [float(np.linalg.norm(d[OBJECTS, name][0, :2].double().numpy() - nominal[name][:2])) * 1e3
                   for name in sub.object_poses() if name in nominal]
        trials.append(Trial(
            index=first_index + i, seed=int(s), reference=torch.clamp(d[ACTION][:n], lo, hi).double().numpy(),
            follower=follower,
            success=success, failure_kind=failure_kind, saturated=bool(sub.saturated),
            at_joint_limit=bool(((arm < arm_lo + JOINT_LIMIT_MARGIN) | (arm > arm_hi - JOINT_LIMIT_MARGIN)).any()),
            placement_mm=max(offsets) if offsets else None, observation=d[OBSERVATION][:n].double().numpy(),
            phase=history.phase_reached(bool(success)) if sub.object_poses() else None,
            phase_times={**history.phase_times, **({PHASES[-1]: round(n * sub.control_period, 6)} if success else {})},
            contacts=[list(c) for c in history.events], scene=None if sub.scene is None else sub.scene.as_dict(),
            link=policy.trial_stats() if link else None, held_commands=held))
    return trials


# ---------------------------------------------------------------- metrics per trial and summary


MIN_STEPS = 10  # smoothness and stop metrics need at least this many steps (the FFT, 1 s of stillness)


def trial_record(trial: Trial, dt: float, cutoff_hz: float, demos_pos: list[np.ndarray] | None,
                 updown: M.UpDownAxis | None, n_cycles: int | None = None, envelope: Envelope | None = None) -> dict:
    """The per-trial metrics (plain JSON values); smoothness is None for a trial under MIN_STEPS."""
    ref_arm, fol_arm = trial.reference[:, M.ARM], trial.follower[:, M.ARM]
    long = len(trial.reference) >= MIN_STEPS
    exit_ = envelope.first_exit(trial.observation) if envelope is not None else None
    fixture = [t for t, kind in trial.contacts if kind == "fixture_side"]
    return {
        "trial": trial.index, "seed": trial.seed, "success": trial.success, "failure_kind": trial.failure_kind,
        "phase": trial.phase, **{f"t_{p}": trial.phase_times.get(p) for p in PHASES},
        "left_envelope_s": None if exit_ is None else exit_[0], "left_envelope_in": None if exit_ is None else exit_[1],
        "wall_contacts": len(fixture), "first_wall_contact_s": fixture[0] if fixture else None,
        "placement_mm": trial.placement_mm, **scene_fields(trial.scene),
        "saturated": trial.saturated, "at_joint_limit": trial.at_joint_limit,
        "held_commands": trial.held_commands,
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
        "stops_after_two": updown.stops_after(trial.follower, dt, n_cycles) if updown is not None and long else None,
        **{f"link_{k}": None if trial.link is None else trial.link[k] for k in LINK_FIELDS},
    }


SCENE_FIELDS = ("object_dx_mm", "object_dy_mm", "target_dx_mm", "target_dy_mm", "target_height_mm", "mass_scale",
                "friction_scale", "misalignment_mm")


def scene_fields(scene: dict | None) -> dict:
    """A trial's scene draw (`Scene.as_dict`) as record fields: the object's and the target's
    offsets from their places (mm, table x/y), the target pad's height (mm), the mass and friction
    factors, and the target's misalignment (mm, `Scene.misalignment`); None where the trial drew no scene."""
    if scene is None:
        return dict.fromkeys(SCENE_FIELDS)
    (ox, oy), (tx, ty) = scene["object_offset"], scene["target_offset"]
    return dict(zip(SCENE_FIELDS, (1e3 * ox, 1e3 * oy, 1e3 * tx, 1e3 * ty, 1e3 * scene["target_height"],
                                   scene["mass_scale"], scene["friction_scale"], 1e3 * Scene(**scene).misalignment())))


MISALIGNMENT_PARTS = 3  # the trials' thirds by misalignment, as the reports split them


def success_by_misalignment(records: list[dict], parts: int = MISALIGNMENT_PARTS) -> list[list[int]] | None:
    """[successes, trials] in each of `parts` near-equal groups of the trials ordered by their
    scene's misalignment, least first (ties in trial order); None without a success criterion, a
    scene, or at least `parts` trials. Runs of one `seed` draw the same scenes in the same trials,
    so the groups hold the same trials in each: a policy that feels nothing succeeds where the
    scene matches the motion it replays (mostly one group), one that feels its way in every group."""
    judged = [r for r in records if r["success"] is not None and r.get("misalignment_mm") is not None]
    if len(judged) < parts or len(judged) < len(records):
        return None
    ok = [bool(r["success"]) for r in sorted(judged, key=lambda r: float(r["misalignment_mm"]))]
    return [[int(g.sum()), len(g)] for g in np.array_split(np.array(ok), parts)]


LINK_FIELDS = ("rtt_p50_ms", "rtt_p99_ms", "rtt_max_ms", "replies", "misses", "stopped", "held")  # None in-process


def phase_tally(phases: list[str | None]) -> dict[str, int]:
    """How many trials of an object task got how far: furthest phase -> count, every phase present
    ("none": the gripper never touched the object)."""
    tally = {"none": 0, **dict.fromkeys(PHASES, 0)}
    for p in phases:
        tally["none" if p is None else p] += 1
    return tally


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
    out["success_by_misalignment"] = success_by_misalignment(records)
    objects = any(r["placement_mm"] is not None for r in records)  # an object task
    out["phases"] = phase_tally([r["phase"] for r in records]) if objects else {}
    exits = [r for r in records if r["left_envelope_s"] is not None]
    out["left_envelope"] = len(exits)
    out["left_envelope_median_s"] = float(np.median([r["left_envelope_s"] for r in exits])) if exits else None
    signals: dict[str, int] = {}
    for r in exits:
        signals[r["left_envelope_in"]] = signals.get(r["left_envelope_in"], 0) + 1
    out["left_envelope_in"] = dict(sorted(signals.items(), key=lambda kv: -kv[1]))
    out["wall_contacts"] = _mean(records, "wall_contacts")
    out["held_commands"] = int(sum(r["held_commands"] for r in records))  # held to the robot's envelope
    out["trials_with_held_commands"] = int(sum(r["held_commands"] > 0 for r in records))
    for key in ("saturated", "at_joint_limit", "jerk_reference", "jerk_follower", "hf_share_reference",
                "hf_share_follower", "hf_rms_reference", "hf_rms_follower", "tracking_rms", "trajectory_rms",
                "stops_after_two"):
        out[key] = _mean(records, key)
    return out


# ---------------------------------------------------------------- demonstrations


def _demo_references(task_cfg: DictConfig, demos, cutoff_hz: float) -> tuple[list[np.ndarray] | None,
                                                                             M.UpDownAxis | None, dict]:
    """Test-split follower angles (tasks with `trajectory_reference`), the up-down axis (tasks with
    `stop_after_cycles`), the demonstrations' smoothness."""
    if demos is None:
        return None, None, {}
    eps = demos.episodes("test") or demos.episodes("all")
    period = float(demos.meta["task"]["control_period"])
    leader = [e[(LEADER, POS)].double().numpy()[:, M.ARM] for e in eps]
    baseline = {"demo_jerk_reference": float(np.mean([M.mean_squared_jerk(x, period) for x in leader])),
                "demo_hf_share_reference": float(np.mean([M.high_frequency_share(x, period, cutoff_hz) for x in leader])),
                "demo_hf_rms_reference": float(np.mean([M.high_frequency_rms(x, period, cutoff_hz) for x in leader]))}
    if not task_cfg.trajectory_reference:
        return None, None, baseline
    pos = [e[(FOLLOWER, POS)].double().numpy() for e in eps]
    axis = M.UpDownAxis.from_demos(pos) if task_cfg.stop_after_cycles is not None else None
    return pos, axis, baseline


def _envelope(demos, obs_signals: Sequence[str], period_s: float) -> Envelope | None:
    """The band of the training demonstrations' observations, on the execution period's grid."""
    if demos is None:
        return None
    demo_period = float(demos.meta["task"]["control_period"])
    obs = []
    for e in demos.episodes("train") or demos.episodes("all"):
        x = e[OBSERVATION].double().numpy()
        t = np.arange(len(x)) * demo_period
        grid = np.arange(0.0, t[-1] + 1e-9, period_s)
        obs.append(np.stack([np.interp(grid, t, x[:, c]) for c in range(x.shape[1])], axis=1))
    return Envelope.from_demos(obs, period_s, channel_names(obs_signals))


STABILITY_DEMOS = 2  # test demos the loop gains are probed along (evaluate.stability)


def _stability(policy, encoder, demos, obs_signals: Sequence[str], every: int | None) -> dict | None:
    """The closed loop's gains along the first test demos, probed every `every` steps
    (`evaluate.stability.loop_gains`); None for `every` None, without demos, or for another
    observation than [pos, torque]."""
    if every is None or demos is None or list(obs_signals) != ["pos", "torque"] or not hasattr(encoder, "obs_std"):
        return None  # (a policy that is not an Encoder: no normalisation to scale the probes)
    from ssm_imitation.evaluate.stability import loop_gains

    eps = (demos.episodes("test") or demos.episodes("all"))[:STABILITY_DEMOS]
    return loop_gains(policy, encoder, [e[OBSERVATION].double().numpy() for e in eps], every=every)


def _check_seeds_disjoint(seeds: list[int], demos) -> None:
    if demos is None:
        return
    shared = set(seeds) & {int(e["seed"]) for e in demos.meta["episodes"]}
    if shared:
        raise ValueError(f"closed-loop trial seeds {sorted(shared)} are demonstration seeds; "
                         "trials must use unseen object placements")


# ---------------------------------------------------------------- the stage


def evaluate_online(evaluate_cfg: DictConfig, task_cfg: DictConfig, bilateral_cfg: DictConfig,
                    encoder: TensorDictModuleBase, demos, run_dir, *, seed: int, obs_signals: Sequence[str],
                    label: str, logger=None, figures: bool = True, stop=None) -> dict:
    """Run `evaluate.trials` closed-loop trials of `encoder` on the task; write the outputs.
    `stop(successes, trials_done)`, if given, is asked after each group of `evaluate.batch` trials;
    True ends the run there (the outputs are those of the trials run).

    `demos` (a `Demos`, or None) gives the demonstration seeds (kept apart from the trials') and the
    references of the trajectory metrics; `label` names the row (`model_label`). Writes under
    `run_dir/online/`: `table.md` (Table II row + details), `trials.csv` / `trials.json` (per
    trial), `summary.json`, with `figures` `reference_vs_follower.png` and `envelope.png`, and
    `trial.mp4` when `evaluate.video` (also given to `logger`, a TorchRL logger, as the video
    "online/trial"). Returns the summary dict.
    """
    ev = evaluate_cfg
    period = execution_period(task_cfg.control_period, ev.control_period)
    speed = float(task_cfg.control_period) / period
    cutoff = float(ev.hf_cutoff_hz) * speed  # the motion runs `speed` times faster
    first_trial = int(ev.get("first_trial", 0))  # (configs recorded before the option have no key)
    seeds = trial_seeds(seed, task_cfg.name, ev.trials, str(ev.split), first_trial)
    _check_seeds_disjoint(seeds, demos)
    demos_pos, updown, baseline = _demo_references(task_cfg, demos, float(ev.hf_cutoff_hz))
    batch = min(int(ev.batch), len(seeds))
    n_cycles = task_cfg.stop_after_cycles

    policy = make_policy(encoder, ev.lpf_tau, period)
    udp = str(ev.get("link", "inprocess")) == "udp"  # (configs recorded before the link have no key)
    primers = [] if udp else policy_primers(policy)  # through the link the state is the server's
    trials: list[Trial] = []
    frames: list | None = [] if ev.video else None
    run_s = 0.0

    def env_for(n: int, first_seed: int):
        return make_eval_env(task_cfg, bilateral_cfg, period, obs_signals, primers=primers, batch=n,
                             seed=first_seed, render=bool(ev.video))

    with contextlib.ExitStack() as stack:
        server, actor = None, policy
        deadline_s = float(ev.link_deadline) * period if udp else None
        if udp:  # (evaluate.batch is 1: the schema's rule; run_trials refuses a batched env)
            key = link_key(ev.link_key_file)
            if ev.link_address is None:
                mark = None if ev.link_key_file is None else session_mark_file(ev.link_key_file)
                server = stack.enter_context(local_server(policy, key, observation_envelope(obs_signals), mark))
                address = server.address
            else:
                address = parse_address(ev.link_address)
                if ev.lpf_tau is not None:
                    log.warning("evaluate.lpf_tau is ignored with evaluate.link_address: the server's --lpf-tau applies")
            client = PolicyClient(*address, key)
            stack.callback(client.close)
            actor = LinkPolicy(client, deadline_s, int(ev.link_max_misses),
                               _pos_index(obs_signals))
            log.info("online %s through the link at %s:%d (deadline %g ms)", task_cfg.name, *address,
                     1e3 * actor.deadline_s)
        env, subs = env_for(batch, seeds[0])
        try:
            with tqdm(total=len(seeds), desc=f"online {task_cfg.name}", unit="trial") as bar:
                for start in range(0, len(seeds), batch):
                    chunk = seeds[start:start + batch]
                    if len(chunk) < batch:  # the last, smaller group gets its own env
                        env.close()
                        env, subs = env_for(len(chunk), chunk[0])
                    t0 = time.perf_counter()
                    trials += run_trials(env, subs, actor, chunk, first_index=start,
                                         frames=frames if start == 0 else None, camera=str(ev.video_camera))
                    run_s += time.perf_counter() - t0
                    bar.update(len(chunk))
                    if stop is not None and stop(sum(bool(t.success) for t in trials), len(trials)):
                        break
        finally:
            env.close()
        link = _link_summary(trials, server, deadline_s) if udp else None

    envelope = _envelope(demos, obs_signals, period)
    model_share = policy.seconds / run_s
    stability = _stability(policy, encoder, demos, obs_signals, ev.stability_every)
    records = [trial_record(t, period, cutoff, demos_pos, updown, n_cycles, envelope) for t in trials]
    summary = {"task": str(task_cfg.name), "label": label, "split": str(ev.split),
               "first_trial": first_trial, "control_period": period,
               "lpf_tau": ev.lpf_tau, "reference": str(bilateral_cfg.policy_reference), **summarize(records, cutoff),
               **baseline, "trial_wall_s": run_s / len(trials), "model_share": model_share, "stability": stability,
               "link": link}
    out = Path(run_dir) / OUT_DIR
    write_records(out, records)
    atomic_write_json(out / "summary.json", summary)
    row = {"label": summary["label"], "task": summary["task"],
           "successes": "-" if summary["successes"] is None else summary["successes"], "trials": summary["trials"]}
    atomic_write_text(out / "table.md", success_table([row]) + "\n" + details_table(summary))
    if figures:
        traces = _figure_traces(trials)
        plot_reference_vs_follower(out / "reference_vs_follower.png", traces, period)
        if envelope is not None:
            plot_envelope(out / "envelope.png", envelope, {k: v["observation"] for k, v in traces.items()})
    if frames:
        write_video(out / "trial.mp4", frames, fps=1.0 / period)
        if logger is not None:  # TorchRL's video layout: [N, T, C, H, W] uint8
            logger.log_video("online/trial", torch.from_numpy(np.stack(frames)).permute(0, 3, 1, 2)[None], step=0)
    log.info("online %s: %s/%d successes, results in %s", task_cfg.name, row["successes"], len(trials), out)
    return summary


def _pos_index(obs_signals: Sequence[str]) -> slice | None:
    """Where the follower angles are in the observation (None if it has none)."""
    signals = list(obs_signals)
    return slice(N_AXES * signals.index(POS), N_AXES * (signals.index(POS) + 1)) if POS in signals else None


def _link_summary(trials: list[Trial], server, deadline_s: float) -> dict:
    """The link over all trials: round trip p50 / p99 / max (ms) of every reply, misses, stopped
    trials, and the counters of a server this process ran (None for one at evaluate.link_address)."""
    rtt = [x for t in trials for x in t.link["rtt_s"]]
    misses = [t.link["misses"] for t in trials]
    return {"deadline_ms": 1e3 * deadline_s, **latency_stats(rtt), "replies": len(rtt), "misses": int(sum(misses)),
            "misses_max_per_trial": int(max(misses)), "trials_with_misses": int(sum(m > 0 for m in misses)),
            "stopped": int(sum(bool(t.link["stopped"]) for t in trials)), "held": int(sum(t.link["held"] for t in trials)),
            "server": None if server is None else {"answered": server.answered, "retries": server.retries,
                                                   "state_resets": server.state_resets, "held": server.held,
                                                   "rejected": dict(server.rejected)}}


def _figure_traces(trials: list[Trial]) -> dict:
    """A success and a failure if both occurred, else the first and the last trial."""
    ok = [t for t in trials if t.success]
    bad = [t for t in trials if t.success is False]
    picks = [ok[0], bad[0]] if ok and bad else [trials[0], trials[-1]][: min(2, len(trials))]
    traces = {}
    for t in picks:
        verdict = {True: "success", False: f"failure ({t.failure_kind})", None: "no success criterion"}[t.success]
        traces[f"trial {t.index}: {verdict}"] = {"reference": t.reference[:, :N_AXES], "follower": t.follower,
                                                  "observation": t.observation}
    return traces
