"""Closed-loop evaluation: metrics, low-pass filter, outputs, and rollouts in the task envs."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import SerialEnv

from ssm_imitation.config import compose
from ssm_imitation.envs.factory import make_eval_env, make_policy_env, with_transforms
from ssm_imitation.evaluate.metrics import (
    FAILURE_KINDS,
    UpDownAxis,
    failure_tally,
    high_frequency_rms,
    high_frequency_share,
    mean_squared_jerk,
    tracking_error,
    trajectory_error,
    wilson_interval,
)
from ssm_imitation.evaluate.online import (
    evaluate_online, run_trials, success_by_misalignment, summarize, trial_record, trial_seeds,
)
from ssm_imitation.evaluate.online_report import (
    details_table,
    success_table,
    success_table_from_runs,
    write_records,
    write_video,
)
from ssm_imitation.envs.detect import PHASES
from ssm_imitation.keys import ACTION, FOLLOWER, IS_INIT, LEADER, LPF_STATE, NEXT, POS, TORQUE
from ssm_imitation.models import Replay
from ssm_imitation.policy import LowPassFilter, execution_period, make_policy, policy_primers

# ---------------------------------------------------------------- metrics


def test_wilson_interval_matches_hand_computed_values():
    lo, hi = wilson_interval(16, 20)
    assert lo == pytest.approx(0.5840, abs=1e-4) and hi == pytest.approx(0.9193, abs=1e-4)
    assert wilson_interval(0, 20)[0] == pytest.approx(0.0, abs=1e-12) and wilson_interval(0, 20)[1] == pytest.approx(0.1611, abs=1e-4)
    assert wilson_interval(20, 20)[1] == pytest.approx(1.0, abs=1e-12) and wilson_interval(20, 20)[0] == pytest.approx(0.8389, abs=1e-4)
    # a wider confidence gives a wider interval
    assert wilson_interval(16, 20, 0.99)[0] < lo
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(21, 20)
    with pytest.raises(ValueError, match="trials > 0"):
        wilson_interval(0, 0)


def test_failure_tally_counts_every_kind_and_rejects_unknown():
    tally = failure_tally([None, "dropped", "timeout", "dropped", None])
    assert list(tally) == list(FAILURE_KINDS)
    assert tally["dropped"] == 2 and tally["timeout"] == 1 and sum(tally.values()) == 3
    with pytest.raises(ValueError, match="unknown failure kind 'exploded'"):
        failure_tally(["exploded"])


def test_jerk_and_high_frequency_share_separate_smooth_from_vibrating():
    dt = 0.1
    t = np.arange(200) * dt
    cubic = (t**3)[:, None]
    assert mean_squared_jerk(cubic, dt) == pytest.approx(36.0, rel=1e-6)  # d3/dt3 t^3 = 6
    slow = 0.3 * np.sin(2 * np.pi * 0.3 * t)
    vib = 0.3 * np.sin(2 * np.pi * 3.0 * t)
    assert high_frequency_share(slow[:, None], dt, 2.0) < 1e-3
    assert high_frequency_share((slow + vib)[:, None], dt, 2.0) == pytest.approx(0.5, abs=0.02)
    assert high_frequency_rms(slow[:, None], dt, 2.0) < 1e-3
    assert high_frequency_rms((slow + vib)[:, None], dt, 2.0) == pytest.approx(0.3 / math.sqrt(2), rel=0.02)
    assert high_frequency_share(vib[:, None], dt, 2.0) == pytest.approx(1.0, abs=0.01)
    # slow motions that end elsewhere than they start do not leak into the high band
    assert high_frequency_share(t[:, None], dt, 2.0) < 1e-9 and high_frequency_share((t**2)[:, None], dt, 2.0) < 1e-9
    assert high_frequency_rms(np.cos(2 * np.pi * 0.1 * t)[:, None], dt, 2.0) < 1e-3
    assert high_frequency_share(np.ones((50, 2)), dt, 2.0) == 0.0  # still
    with pytest.raises(ValueError, match="Nyquist"):
        high_frequency_share(slow[:, None], dt, 6.0)
    with pytest.raises(ValueError, match="non-finite"):
        mean_squared_jerk(np.full((10, 2), np.nan), dt)


def test_tracking_and_trajectory_errors_use_arm_joints():
    ref = np.zeros((10, 8))
    fol = np.zeros((10, 8))
    fol[:, 7] = 1.0  # gripper off: ignored
    fol[:, 0] = 0.07
    assert tracking_error(ref, fol) == pytest.approx(math.sqrt(0.07**2 / 7))
    near, far = np.zeros((12, 8)), np.ones((8, 8))
    assert trajectory_error(fol, [far, near]) == pytest.approx(math.sqrt(0.07**2 / 7))
    with pytest.raises(ValueError, match="no demonstrations"):
        trajectory_error(fol, [])


def _up_down(n_cycles: int, hold_s: float, dt: float = 0.1, drift: float = 0.0) -> np.ndarray:
    """Joint 2 and 4 move together through n raised-cosine cycles of 2 s, then hold."""
    t = np.arange(int(n_cycles * 2.0 / dt)) * dt
    p = np.concatenate([0.5 - 0.5 * np.cos(np.pi * t), drift * np.arange(int(hold_s / dt)) * dt])
    q = np.zeros((len(p), 8))
    q[:, 1], q[:, 3] = 0.4 * p, -0.6 * p
    return q


def test_validation_test_and_demonstration_seeds_are_disjoint():
    """The selection protocol looks only at validation trials: their seeds are neither test-trial
    seeds nor any demonstration attempt's seed, for every task and root seed."""
    from ssm_imitation.seeding import derive_seed

    for seed in range(3):
        for task in ("cup_placing", "case_loading"):
            val, test = (set(trial_seeds(seed, task, 200, split)) for split in ("validation", "test"))
            demos = {derive_seed(seed, "collect", i, a) for i in range(100) for a in range(5)}
            assert len(val) == len(test) == 200 and not val & test and not (val | test) & demos
    with pytest.raises(ValueError, match="evaluate.split"):
        trial_seeds(0, "cup_placing", 1, "train")


def test_first_trial_takes_the_split_s_later_trials_and_keeps_old_keys():
    """evaluate.first_trial=k gives the stream's trials k, k + 1, ... (the seeds a longer run has
    after its first k); its default 0 leaves the cache key of a run recorded before the option."""
    from omegaconf import OmegaConf

    from ssm_imitation.config import compose, evaluation_record

    assert trial_seeds(0, "case_loading", 5, "validation", 10) == trial_seeds(0, "case_loading", 15, "validation")[10:]
    with pytest.raises(ValueError, match="first_trial"):
        trial_seeds(0, "case_loading", 5, "validation", -1)
    ev = compose(["+model=mamba"]).evaluate
    before = {k: v for k, v in OmegaConf.to_container(ev, resolve=True).items() if k != "first_trial"}
    assert evaluation_record(ev) == before
    assert evaluation_record(compose(["+model=mamba", "evaluate.first_trial=10"]).evaluate) == {**before, "first_trial": 10}


def test_envelope_exit_names_the_first_step_and_channel_outside():
    from ssm_imitation.evaluate.envelope import Envelope, channel_names

    t = np.arange(50) * 0.1
    demos = [np.stack([np.sin(t + p)] * 16, axis=1) for p in (0.0, 0.1, 0.2)]
    env = Envelope.from_demos(demos, 0.1, channel_names(["pos", "torque"]), tolerance_s=0.2, margin=0.05)
    assert env.first_exit(demos[1]) is None and env.first_exit(demos[0][:30]) is None
    bad = demos[1].copy()
    bad[27:, 10] += 0.5  # J3 torque pushed out from 2.7 s
    assert env.first_exit(bad) == (pytest.approx(2.7), "J3 torque")
    longer = np.concatenate([demos[1], np.repeat(demos[1][-1:], 10, 0)])  # holds still after the demos end
    assert env.first_exit(longer) is None


def test_up_down_axis_counts_cycles_and_detects_the_stop():
    axis = UpDownAxis.from_demos([_up_down(2, 3.0), _up_down(2, 2.5)])
    dt = 0.1
    assert axis.cycles(_up_down(2, 3.0)) == 2
    assert axis.stops_after(_up_down(2, 3.0), dt)
    assert axis.cycles(_up_down(3, 1.5)) == 3 and not axis.stops_after(_up_down(3, 1.5), dt)
    assert not axis.stops_after(_up_down(2, 3.0, drift=0.2), dt)  # creeps away instead of stopping
    assert not axis.stops_after(_up_down(1, 5.0), dt)
    with pytest.raises(ValueError, match="do not move"):
        UpDownAxis.from_demos([np.zeros((30, 8))])


# ---------------------------------------------------------------- low-pass filter


def _filter_steps(lpf: LowPassFilter, inputs: torch.Tensor, init: torch.Tensor) -> torch.Tensor:
    """Run the filter over inputs [T, B, 16] with is_init [T, B] as a rollout would (step_mdp)."""
    state, out = None, []
    for u, i in zip(inputs, init):
        td = TensorDict({ACTION: u.clone(), IS_INIT: i[:, None]}, batch_size=[u.shape[0]])
        if state is not None:
            td.set(LPF_STATE, state)
        lpf(td)
        out.append(td[ACTION])
        state = td[NEXT, LPF_STATE]
    return torch.stack(out)


@pytest.mark.parametrize("period", [0.1, 0.025])
def test_lpf_step_response_is_exact_for_the_period(period):
    tau = 0.3
    n = int(round(1.2 / period))
    u = torch.ones(n + 1, 1, 16, dtype=torch.float64)
    u[0] = 0.0  # at rest, then a unit step
    init = torch.zeros(n + 1, 1, dtype=torch.bool)
    init[0] = True
    y = _filter_steps(LowPassFilter(tau, period), u, init)[:, 0, 0]
    t = torch.arange(n + 1, dtype=torch.float64) * period
    torch.testing.assert_close(y, 1.0 - torch.exp(-t / tau), rtol=0, atol=1e-12)
    k = int(round(tau / period))
    assert y[k].item() == pytest.approx(1 - math.exp(-1), abs=1e-12)  # 63.2 % after one time constant


def test_lpf_resets_only_the_trial_that_starts():
    lpf = LowPassFilter(0.3, 0.1)
    u = torch.ones(6, 2, 16)
    u[3, 1] = 5.0
    init = torch.zeros(6, 2, dtype=torch.bool)
    init[0] = True
    init[3, 1] = True  # trial 1 starts anew at step 3: its output jumps to its input at once
    y = _filter_steps(lpf, u, init)
    torch.testing.assert_close(y[:, 0], torch.ones(6, 16))  # trial 0 is untouched
    torch.testing.assert_close(y[3, 1], torch.full((16,), 5.0))
    a = math.exp(-1 / 3)
    torch.testing.assert_close(y[4, 1], torch.full((16,), 5 * a + (1 - a)))
    with pytest.raises(ValueError, match="tau_s > 0"):
        LowPassFilter(0.0, 0.1)


# ---------------------------------------------------------------- outputs


def test_success_table_has_the_paper_layout():
    rows = [
        {"label": "Mamba (w=20)", "task": "cup_placing", "successes": 20, "trials": 20},
        {"label": "Mamba (w=20)", "task": "case_loading", "successes": 18, "trials": 20},
        {"label": "Transformer (w=T)", "task": "cup_placing", "successes": 16, "trials": 20},
    ]
    text = success_table(rows).splitlines()
    assert text[0] == "| Model | cup_placing | case_loading |"
    assert text[2] == "| Mamba (w=20) | 20/20 | 18/20 |"
    assert text[3] == "| Transformer (w=T) | 16/20 | - |"
    with pytest.raises(ValueError, match="two rows"):
        success_table(rows + [rows[0]])


def test_success_table_from_run_folders(tmp_path):
    for name, label, task, k in (("a", "Mamba (w=20)", "cup_placing", 19), ("b", "Mamba (w=20)", "case_loading", 14),
                                 ("c", "Mamba (w=20)", "up_down_twice", None)):
        (tmp_path / name / "online").mkdir(parents=True)
        (tmp_path / name / "online" / "summary.json").write_text(
            json.dumps({"label": label, "task": task, "successes": k, "trials": 20}))
    lines = success_table_from_runs([tmp_path / n for n in "abc"]).splitlines()
    assert lines[2] == "| Mamba (w=20) | 19/20 | 14/20 | -/20 |"
    with pytest.raises(FileNotFoundError, match="evaluate_online"):
        success_table_from_runs([tmp_path / "missing"])


def test_video_round_trip(tmp_path):
    import cv2

    frames = [np.full((48, 64, 3), 20 * i, np.uint8) for i in range(6)]
    path = write_video(tmp_path / "v.mp4", frames, fps=10)
    cap = cv2.VideoCapture(str(path))
    assert cap.get(cv2.CAP_PROP_FRAME_COUNT) == 6 and cap.get(cv2.CAP_PROP_FRAME_WIDTH) == 64
    assert [p.name for p in tmp_path.iterdir()] == ["v.mp4"]  # no temporary left
    with pytest.raises(ValueError, match="no frames"):
        write_video(tmp_path / "w.mp4", [], fps=10)


def test_records_round_trip_and_details_table(tmp_path):
    recs = [{"trial": 0, "seed": 11, "success": True, "failure_kind": None, "tracking_rms": 0.01},
            {"trial": 1, "seed": 12, "success": False, "failure_kind": "dropped", "tracking_rms": 0.02}]
    csv_path, json_path = write_records(tmp_path, recs)
    assert json.loads(json_path.read_text()) == recs
    lines = csv_path.read_text().splitlines()
    assert lines[0] == "trial,seed,success,failure_kind,tracking_rms" and lines[2] == "1,12,False,dropped,0.02"
    with pytest.raises(ValueError, match="differ"):
        write_records(tmp_path, recs + [{"trial": 2}])
    summary = {"successes": 1, "trials": 2, "success_ci95": wilson_interval(1, 2),
               "failures": failure_tally([None, "dropped"]), "tracking_rms": 0.015}
    table = details_table(summary)
    assert "1/2 (95% Wilson 0.09-0.91)" in table and "dropped 1" in table and "0.015" in table


def test_success_by_misalignment_splits_the_trials_in_thirds_least_misaligned_first():
    """A policy that succeeds only where the scene is aligned shows it in the first third, whatever
    the trials' order; without a scene or a success criterion there is no split."""
    mis = [30.0, 1.0, 12.0, 2.0, 25.0, 8.0, 0.5]  # mm, trials 0..6
    recs = [{"success": m < 5.0, "misalignment_mm": m} for m in mis]
    assert success_by_misalignment(recs) == [[3, 3], [0, 2], [0, 2]]
    feels = [{"success": True, "misalignment_mm": m} for m in mis]
    assert success_by_misalignment(feels) == [[3, 3], [2, 2], [2, 2]]
    assert success_by_misalignment(recs[:2]) is None  # fewer trials than thirds
    assert success_by_misalignment([{**r, "misalignment_mm": None} for r in recs]) is None
    assert success_by_misalignment([{**r, "success": None} for r in recs]) is None
    table = details_table({"successes": 3, "trials": 7, "success_ci95": wilson_interval(3, 7),
                           "failures": failure_tally([None] * 3 + ["tipped"] * 4),
                           "success_by_misalignment": success_by_misalignment(recs)})
    assert "| success in the thirds of the trials by the scene's misalignment, least to most | 3/3, 0/2, 0/2 |" in table


# ---------------------------------------------------------------- rollouts in the task env


class Constant(TensorDictModuleBase):
    """Outputs the same leader reference every period."""

    in_keys = [IS_INIT]
    out_keys = [ACTION]
    act_dim = 16

    def __init__(self, action: torch.Tensor):
        super().__init__()
        self.action = action

    def forward(self, td):
        td.set(ACTION, self.action.expand(*td.batch_size, 16).clone())
        return td


def _cfg(*over: str, model: str = "mamba") -> DictConfig:
    return compose([f"+model={model}", "task=cup_placing", "evaluate.trials=1", *over])


def _seeds(cfg) -> list[int]:
    return trial_seeds(cfg.seed, cfg.task.name, cfg.evaluate.trials)


def _policy_env(cfg, period):
    return make_policy_env(cfg.task, cfg.bilateral, period, cfg.collect.obs_signals)


def _eval_env(cfg, policy, period, batch=1):
    return make_eval_env(cfg.task, cfg.bilateral, period, cfg.collect.obs_signals, primers=policy_primers(policy),
                         batch=batch)


def _session(cfg):
    from ssm_imitation.teleop.session import Teleoperation

    return Teleoperation(cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))


def _home_action(cfg) -> torch.Tensor:
    """The follower's angles right after a reset, as a leader command with zero torque."""
    env = _policy_env(cfg, 0.1)
    try:
        q0 = env.reset()[FOLLOWER, POS]
    finally:
        env.close()
    return torch.cat([q0, torch.zeros_like(q0)])


@pytest.fixture(scope="module")
def home() -> torch.Tensor:
    return _home_action(_cfg())


def test_constant_policy_holds_still_and_times_out(home):
    cfg = _cfg("task.max_duration=2.0")
    policy = make_policy(Constant(home))
    env, subs = _eval_env(cfg, policy, 0.1)
    try:
        (trial,) = run_trials(env, subs, policy, _seeds(cfg))
    finally:
        env.close()
    assert len(trial.reference) == 20  # the env truncates at task.max_duration
    assert trial.success is False and trial.failure_kind == "timeout"
    assert trial.phase is None and trial.phase_times == {}  # it never reached the cup
    assert not trial.saturated and not trial.at_joint_limit
    drift = np.abs(trial.follower - home[:8].numpy()).max()
    assert drift < 0.01, f"a constant command should hold the arm still, it moved {drift:.4f} rad"


def test_a_command_outside_the_robot_is_held_counted_and_recorded(home):
    """In process the controller holds an action to the joint ranges and torque limits: a command
    5 rad and 50 N*m outside, and one infinite (a diverging model's float32 overflow), moves the arm
    exactly as the held command does (bit for bit), each such period is counted in the trial, the
    trial records the command as held (its metrics finite), and a command inside is never counted."""
    from ssm_imitation.robot.limits import reference_envelope

    cfg = _cfg("task.max_duration=1.0")
    low, high = reference_envelope()
    outside = home.clone()
    outside[0], outside[9] = float(high[0]) + 5.0, float(low[9]) - 50.0  # joint 1 angle, joint 2 torque
    outside[2] = float("inf")  # joint 3 angle
    held = torch.as_tensor(np.clip(outside.double().numpy(), low, high), dtype=torch.float32)
    policy = make_policy(Constant(outside))
    env, subs = _eval_env(cfg, policy, 0.1)
    try:
        (wild,) = run_trials(env, subs, policy, _seeds(cfg))
        (tame,) = run_trials(env, subs, make_policy(Constant(held)), _seeds(cfg))
    finally:
        env.close()
    assert wild.held_commands == len(wild.reference) == 10 and tame.held_commands == 0
    np.testing.assert_array_equal(wild.follower, tame.follower)  # held, not refused: the same motion
    np.testing.assert_array_equal(wild.reference, tame.reference)  # recorded as held
    assert np.abs(wild.follower[-1] - home[:8].numpy()).max() > 0.05  # the held command moved the arm
    records = [trial_record(t, 0.1, 2.0, None, None) for t in (wild, tame)]
    assert [r["held_commands"] for r in records] == [10, 0] and [r["link_held"] for r in records] == [None, None]
    assert all(math.isfinite(r[k]) for r in records for k in ("jerk_reference", "hf_rms_reference", "tracking_rms"))
    summary = summarize(records, 2.0)
    assert summary["held_commands"] == 10 and summary["trials_with_held_commands"] == 1
    assert "| commands held to the robot's joint ranges and torque limits | 10 (in 1 trials) |" in details_table(summary)


def test_trial_placements_are_within_5_mm_and_differ(home):
    cfg = _cfg("task.max_duration=0.2", "evaluate.trials=4", "evaluate.batch=4")
    policy = make_policy(Constant(home))
    env, subs = _eval_env(cfg, policy, 0.1, batch=4)
    try:
        trials = run_trials(env, subs, policy, _seeds(cfg))
    finally:
        env.close()
    mm = [t.placement_mm for t in trials]
    assert all(0 < m <= 5.0 for m in mm), mm
    assert len(set(mm)) == 4  # each trial seed places the cup anew
    for t in trials:  # the record's scene draw is where the cup started
        r = trial_record(t, 0.1, 2.0, None, None)
        assert np.hypot(r["object_dx_mm"], r["object_dy_mm"]) == pytest.approx(t.placement_mm, abs=1e-3)
        assert r["mass_scale"] == t.scene["mass_scale"]


class Step(TensorDictModuleBase):
    """Commands `before` at the first step of a trial and `after` from then on."""

    in_keys = [IS_INIT]
    out_keys = [ACTION]
    act_dim = 16

    def __init__(self, before: torch.Tensor, after: torch.Tensor):
        super().__init__()
        self.before, self.after = before, after

    def forward(self, td):
        td.set(ACTION, torch.where(td[IS_INIT], self.before, self.after).expand(*td.batch_size, 16).clone())
        return td


def test_quarter_period_runs_the_model_four_times_as_often(home):
    """Over 1 s, 100 ms calls the policy 10 times and 25 ms 40 times; the low-pass filter in the
    loop gives both the same exact step response at the same times (tau 0.3 s)."""
    calls, sim_time = {}, {}
    delta = torch.zeros(16)
    delta[0] = 0.05  # rad on joint 1
    for period in (0.1, 0.025):
        cfg = _cfg("task.max_duration=1.0", f"evaluate.control_period={period}")
        period = execution_period(cfg.task.control_period, cfg.evaluate.control_period)
        policy = make_policy(Step(home, home + delta), 0.3, period)
        env, subs = _eval_env(cfg, policy, period)
        try:
            (trial,) = run_trials(env, subs, policy, _seeds(cfg))
            sim_time[period] = subs[0].cur_time
        finally:
            env.close()
        calls[period] = policy.calls
        assert len(trial.reference) == policy.calls
        t = np.arange(policy.calls) * period
        np.testing.assert_allclose(trial.reference[:, 0] - home[0].item(), 0.05 * (1 - np.exp(-t / 0.3)), atol=1e-6)
    assert calls == {0.1: 10, 0.025: 40}
    assert sim_time[0.1] == pytest.approx(1.0) and sim_time[0.025] == pytest.approx(1.0)


def _small_mamba(home: torch.Tensor):
    """An untrained Mamba commanding angles within ~0.2 rad of the home pose (it moves the arm)."""
    torch.manual_seed(3)
    model = instantiate(_cfg("objective=absolute").model).eval()  # one-step absolute commands
    std = torch.cat([torch.full((8,), 0.2), torch.full((8,), 0.05)])
    obs_std = torch.cat([torch.full((8,), 0.02), torch.full((8,), 0.1)])  # sensitive to the follower
    model.set_normalization(home, obs_std, home, std)
    return model


def test_batched_trials_keep_their_states_apart(home):
    """Two trials side by side whose followers respond differently (different position gains)
    give exactly what each gives alone: no state crosses between batch elements."""
    # ideal sensors: with 1.5 mrad encoder counts a 1e-8 float difference between batched and
    # single matrix products may flip a count, which the closed loop then amplifies
    ideal = ("task.max_duration=1.5", "bilateral.encoder_counts=0", "bilateral.torque_quantisation=false")
    cfgs = [_cfg(*ideal), _cfg(*ideal, "bilateral.kp=100.0")]
    seeds = [11, 12]
    model = _small_mamba(home)
    alone = []
    for cfg, seed in zip(cfgs, seeds):
        policy = make_policy(model)
        base = _policy_env(cfg, 0.1)
        env = with_transforms(base, policy_primers(policy))
        try:
            alone += run_trials(env, [base.task_env], policy, [seed])
        finally:
            env.close()
    policy = make_policy(model)
    bases = [_policy_env(c, 0.1) for c in cfgs]
    env = with_transforms(SerialEnv(2, [lambda b=b: b for b in bases]), policy_primers(policy))
    try:
        together = run_trials(env, [b.task_env for b in bases], policy, seeds)
    finally:
        env.close()
    # the two trials really differ, so mixed states would show
    assert np.abs(alone[0].reference - alone[1].reference).max() > 1e-2
    for a, b in zip(alone, together):
        assert a.seed == b.seed
        np.testing.assert_allclose(b.reference, a.reference, atol=1e-5)
        np.testing.assert_allclose(b.follower, a.follower, atol=1e-5)


def _replay_of(demo, cfg) -> Replay:
    """The blind calibration baseline fitted to one demonstration (leader one step ahead)."""
    replay = instantiate(cfg.model)
    target = torch.cat([demo[(LEADER, POS)], demo[(LEADER, TORQUE)]], -1)
    replay.set_normalization(torch.zeros(16), torch.ones(16), target.mean(0), target.std(0) + 1e-3)
    replay.fit([target[1:]])
    return replay


def test_replaying_a_demonstration_succeeds_on_its_seed():
    """Teleoperate one cup-placing demonstration, then let the blind replay baseline command its
    recorded leader stream in closed loop on the same seed: the trial must succeed (and it ends at
    the success, before the demonstration's settling tail), every task phase reached in order."""
    cfg = _cfg(model="replay")
    demo, info = _session(cfg).demo(0)
    policy = make_policy(_replay_of(demo, cfg))
    env, subs = _eval_env(cfg, policy, 0.1)
    try:
        (trial,) = run_trials(env, subs, policy, [info["seed"]])
    finally:
        env.close()
    assert trial.success, f"replaying demo (seed {info['seed']}) failed: {trial.failure_kind}"
    assert trial.phase == "released" and list(trial.phase_times) == list(PHASES)
    assert list(trial.phase_times.values()) == sorted(trial.phase_times.values())
    assert len(trial.reference) < demo.batch_size[0]
    # the follower retraces the demonstration (hold reference: within a few centiradians; the
    # operator's fast, skewed moves and back-offs are where it lags most)
    err = np.abs(trial.follower - demo[(FOLLOWER, POS)][1 : len(trial.follower) + 1].numpy()).max(0)
    assert err[:7].max() < 0.08, f"the arm left the demonstrated path by {err[:7].max():.3f} rad"


def test_a_blind_replay_fails_where_the_case_moved():
    """Case loading with the case at its nominal place: the replayed demonstration succeeds on its
    seed. The same seed with the case 15 mm further along its length, which the arm would feel at
    the end wall: the blind replay lands the box on the wall and fails; the demonstrations'
    envelope shows where."""
    still = ("task=case_loading", "scene.case_loading.target_offset_m=[0.0,0.0]", "scene.case_loading.object_offset_m=[0.0,0.0]")
    cfg = _cfg(*still, model="replay")
    demo, info = _session(cfg).demo(0)
    outcomes = {}
    for name, over in (("nominal", ()), ("moved", ("task.case_pos=[0.275,-0.1]",))):
        c = _cfg(*still, *over, model="replay")
        policy = make_policy(_replay_of(demo, c))
        env, subs = _eval_env(c, policy, 0.1)
        try:
            (outcomes[name],) = run_trials(env, subs, policy, [info["seed"]])
        finally:
            env.close()
    assert outcomes["nominal"].success, outcomes["nominal"].failure_kind
    moved = outcomes["moved"]
    assert moved.success is False and moved.failure_kind in ("tipped", "outside", "dropped"), moved.failure_kind
    assert moved.phase in ("carried", "placed") and any(k == "fixture_side" for _, k in moved.contacts)


def _stage(cfg, policy, run_dir, demos):
    return evaluate_online(cfg.evaluate, cfg.task, cfg.bilateral, policy, demos, run_dir, seed=int(cfg.seed),
                           obs_signals=cfg.collect.obs_signals, label="Constant (w=20, LPF 0.3 s)")


def test_stage_writes_table_records_and_figure(tmp_path, home):
    """The app's stage on up_down_twice (no success criterion) with a held pose, 3 trials in
    batches of 2: per-trial records in seed order, demo-based metrics, table and figure; trial
    seeds that collide with demonstration seeds are refused."""
    from synthetic_demos import write_synthetic_demos

    cfg = _cfg("task=up_down_twice", "task.max_duration=1.0", "evaluate.trials=3", "evaluate.batch=2",
               "evaluate.lpf_tau=0.3", f"data.root={tmp_path / 'demos'}", "collect.n_demos=3", "collect.n_train=2")
    demos = write_synthetic_demos(cfg, [30, 30, 30])
    summary = _stage(cfg, Constant(home), tmp_path / "run", demos)
    out = tmp_path / "run" / "online"
    records = json.loads((out / "trials.json").read_text())
    assert [r["seed"] for r in records] == _seeds(cfg) and [r["steps"] for r in records] == [10] * 3
    assert summary["successes"] is None and summary["label"] == "Constant (w=20, LPF 0.3 s)"
    assert summary["success_by_misalignment"] is None  # no success criterion, no scene
    assert all(r["cycles"] == 0 and r["stops_after_two"] is False for r in records)  # it never moved
    assert summary["trajectory_rms"] > 0.05 and summary["demo_hf_share_reference"] < 0.01
    assert "| Constant (w=20, LPF 0.3 s) | -/3 |" in (out / "table.md").read_text()
    assert (out / "reference_vs_follower.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((out / "summary.json").read_text())["trials"] == 3

    clash = [{**e, "seed": _seeds(cfg)[1]} for e in demos.meta["episodes"]]
    with pytest.raises(ValueError, match="are demonstration seeds"):
        _stage(cfg, Constant(home), tmp_path / "run2", replace(demos, meta={**demos.meta, "episodes": clash}))


def test_up_down_detector_on_teleoperated_demonstrations():
    """On real demonstrations: up_down_twice counts two cycles and stops, up_down_repetitive keeps
    going; and the demonstrated motion has almost no power above the 2 Hz cut-off."""
    from ssm_imitation.evaluate.metrics import ARM

    got = {}
    for task in ("up_down_twice", "up_down_repetitive"):
        demo, _ = _session(_cfg(f"task={task}")).demo(0)
        q = demo[(FOLLOWER, POS)].double().numpy()
        axis = UpDownAxis.from_demos([q])
        got[task] = (axis.cycles(q), axis.stops_after(q, 0.1))
        assert high_frequency_share(demo[(LEADER, POS)].double().numpy()[:, ARM], 0.1, 2.0) < 1e-3
    assert got["up_down_twice"] == (2, True)
    assert got["up_down_repetitive"][0] > 2 and got["up_down_repetitive"][1] is False
