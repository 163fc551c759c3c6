"""Closed-loop evaluation through the control-PC link (evaluate.link=udp): the same trials as in
process, late replies hold the last reference, and a lost link stops the trial (failure link_lost)."""

from __future__ import annotations

import functools
import json
import socket
import time

import numpy as np
import pytest
import torch
from hydra.utils import instantiate
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase

from ssm_imitation.config import compose
from ssm_imitation.evaluate.control_pc import LinkPolicy, local_server
from ssm_imitation.evaluate.online import evaluate_online
from ssm_imitation.envs.factory import make_policy_env
from ssm_imitation.keys import ACTION, FOLLOWER, IS_INIT, LINK_LOST, OBSERVATION, POS
from ssm_imitation.policy import make_policy
from ssm_imitation.policy.udp_link import PolicyClient, make_key_file

KEY = bytes(range(32))


def _cfg(*over: str):
    return compose(["+model=lstm", "model.hidden=16", "task=cup_placing", "task.max_duration=1.0",
                    "evaluate.trials=2", *over])


@functools.cache
def _home() -> torch.Tensor:
    """The follower's angles right after a reset (rad), then zero torques: a command that holds still."""
    cfg = _cfg()
    env = make_policy_env(cfg.task, cfg.bilateral, 0.1, cfg.collect.obs_signals)
    try:
        q0 = env.reset()[FOLLOWER, POS]
    finally:
        env.close()
    return torch.cat([q0, torch.zeros_like(q0)])


def _encoder(cfg):
    """An untrained LSTM whose commands wander around the home pose (inside the robot's envelope)."""
    torch.manual_seed(0)
    encoder = instantiate(cfg.model)
    encoder.set_normalization(torch.zeros(16), torch.ones(16), _home(), torch.full((16,), 0.05))
    return encoder.eval()


def _stage(cfg, encoder, run_dir):
    return evaluate_online(cfg.evaluate, cfg.task, cfg.bilateral, encoder, None, run_dir, seed=int(cfg.seed),
                           obs_signals=cfg.collect.obs_signals, label="LSTM (w=20)")


def test_trials_through_the_link_equal_the_trials_in_process(tmp_path):
    cfg = _cfg()
    encoder = _encoder(cfg)
    here = _stage(cfg, encoder, tmp_path / "here")
    linked = _stage(_cfg("evaluate.link=udp"), encoder, tmp_path / "udp")
    a = json.loads((tmp_path / "here/online/trials.json").read_text())
    b = json.loads((tmp_path / "udp/online/trials.json").read_text())
    for r, s in zip(a, b):
        assert {k: v for k, v in r.items() if not k.startswith("link_")} == \
            {k: v for k, v in s.items() if not k.startswith("link_")}  # the same outcomes and the same motion
        assert r["link_replies"] is None and s["link_replies"] == s["steps"] and s["link_misses"] == 0
        assert s["link_rtt_p99_ms"] < s["link_rtt_max_ms"] + 1e-9 < 1e3 * 0.05
    assert a[0]["tracking_rms"] > 0 and a[0]["jerk_reference"] > 0  # the policy moves the arm: the test can fail
    assert a[0]["placement_mm"] != a[1]["placement_mm"]  # two different scenes
    assert here["link"] is None and linked["link"]["replies"] == sum(s["steps"] for s in b)
    assert linked["link"]["server"]["answered"] == linked["link"]["replies"]
    assert not sum(linked["link"]["server"]["rejected"].values())
    assert "link round trip p50 / p99 / max (ms)" in (tmp_path / "udp/online/table.md").read_text()


class Slow(TensorDictModuleBase):
    """An executed policy that takes `delay_s` at the steps in `slow` (counted from 0)."""

    def __init__(self, actor, slow: set[int], delay_s: float):
        super().__init__()
        self.actor, self.slow, self.delay_s, self.k = actor, slow, delay_s, 0
        self.in_keys, self.out_keys = actor.in_keys, actor.out_keys

    def forward(self, td):
        if self.k in self.slow:
            time.sleep(self.delay_s)
        self.k += 1
        return self.actor(td)


def _observations(n: int) -> np.ndarray:
    t = np.arange(n)[:, None] * 0.1
    obs = 0.2 * np.sin(t + np.arange(16)[None] * 0.4)
    obs[:, 3], obs[:, 7] = -np.abs(obs[:, 3]), np.abs(obs[:, 7])
    return obs.astype(np.float32)


def _drive(link: LinkPolicy, obs: np.ndarray) -> list[np.ndarray]:
    out = []
    for k, o in enumerate(obs):
        td = link(TensorDict({OBSERVATION: torch.from_numpy(o), IS_INIT: torch.tensor([k == 0])}, []))
        out.append(td[ACTION].numpy().copy())
        if link.stopped:
            break
    return out


def test_a_late_reply_holds_the_last_reference_and_n_misses_stop_the_trial():
    cfg = _cfg()
    actor = make_policy(_encoder(cfg))
    obs = _observations(8)
    deadline = 0.2  # s; a slow step takes 1.5 x as long: late for its own deadline, done before the next one's
    with local_server(actor, KEY) as server:  # the reference: every reply in time
        client = PolicyClient(*server.address, KEY)
        on_time = _drive(LinkPolicy(client, deadline, 3), obs)
    slow = Slow(make_policy(_encoder(cfg)), {2, 5, 6, 7}, 1.5 * deadline)
    with local_server(slow, KEY) as server:
        client = PolicyClient(*server.address, KEY)
        link = LinkPolicy(client, deadline, 3)
        got = _drive(link, obs)
        assert len(got) == 8 and link.stopped and link.misses == 4
        np.testing.assert_array_equal(got[2], got[1])  # step 2 late: the last reference held
        for k in (0, 1, 3, 4):
            np.testing.assert_array_equal(got[k], on_time[k])  # after a miss the replies go on as before
        np.testing.assert_array_equal(got[5], got[4])
        np.testing.assert_array_equal(got[6], got[4])
        # the third miss in a row: hold position (the follower's angles) with the last torques
        np.testing.assert_array_equal(got[7], np.concatenate([obs[7][:8], got[4][8:]]))
        assert link.trial_stats()["replies"] >= 5  # late replies are measured when they arrive


def test_references_the_server_held_are_counted_per_trial():
    """Commands far outside the robot (normalisation std 5): every reference the control PC gets is
    inside the envelope, and the trial's link figures count the replies the server held."""
    from ssm_imitation.robot.limits import reference_envelope

    encoder = _encoder(_cfg())
    encoder.set_normalization(torch.zeros(16), torch.ones(16), _home(), torch.full((16,), 5.0))
    with local_server(make_policy(encoder), KEY) as server:
        link = LinkPolicy(PolicyClient(*server.address, KEY), 1.0, 3)
        got = np.stack(_drive(link, _observations(12)))
        low, high = reference_envelope()
        assert ((got >= low) & (got <= high)).all()
        assert 0 < link.trial_stats()["held"] == server.held <= 12
        before = server.held
        _drive(link, _observations(3))  # the next trial counts its own
        assert link.trial_stats()["held"] == server.held - before > 0


def test_a_silent_server_stops_every_trial_as_link_lost(tmp_path):
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))
    key = make_key_file(tmp_path / "link.key")
    try:
        cfg = _cfg("evaluate.link=udp", f"evaluate.link_address=127.0.0.1:{silent.getsockname()[1]}",
                   f"evaluate.link_key_file={key}", "evaluate.link_deadline=0.2", "evaluate.link_max_misses=3")
        summary = _stage(cfg, _encoder(cfg), tmp_path / "run")
    finally:
        silent.close()
    records = json.loads((tmp_path / "run/online/trials.json").read_text())
    assert [r["failure_kind"] for r in records] == [LINK_LOST] * 2 and [r["steps"] for r in records] == [3, 3]
    assert all(r["link_stopped"] and r["link_misses"] == 3 and r["link_replies"] == 0 for r in records)
    assert summary["failures"][LINK_LOST] == 2 and summary["successes"] == 0
    assert summary["link"]["stopped"] == 2 and summary["link"]["server"] is None


@pytest.mark.slow
def test_twenty_trials_through_the_link_equal_twenty_in_process(tmp_path):
    """The issue's check at full length: 20 trials of the default duration, the same outcomes."""
    cfg = compose(["+model=lstm", "task=cup_placing", "evaluate.trials=20"])
    encoder = _encoder(cfg)
    here = _stage(cfg, encoder, tmp_path / "here")
    linked = _stage(compose(["+model=lstm", "task=cup_placing", "evaluate.trials=20", "evaluate.link=udp"]),
                    encoder, tmp_path / "udp")
    a = json.loads((tmp_path / "here/online/trials.json").read_text())
    b = json.loads((tmp_path / "udp/online/trials.json").read_text())
    assert [(r["success"], r["failure_kind"]) for r in a] == [(r["success"], r["failure_kind"]) for r in b]
    assert here["successes"] == linked["successes"] and linked["link"]["misses"] == 0
