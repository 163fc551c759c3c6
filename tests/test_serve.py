"""The UDP learning server answers like a local step-mode rollout, resets per episode, rejects bad input."""

from __future__ import annotations

import math
import socket
import struct
import subprocess
import sys
import threading

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from ssm_imitation import load_policy
from ssm_imitation.config import compose, resolved
from ssm_imitation.keys import ACTION, IS_INIT, OBSERVATION
from ssm_imitation.serve import REQUEST, PolicyClient, make_server
from ssm_imitation.train.checkpoint import MODEL_FILE, build_model, save_checkpoint

STEPS = 30


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A run folder as the trainer writes it: an untrained Mamba with non-trivial normalisation."""
    torch.manual_seed(0)
    config = resolved(compose(["+model=mamba"]))
    model = build_model(config["model"])
    g = torch.Generator().manual_seed(1)
    model.set_normalization(torch.randn(16, generator=g), 0.5 + torch.rand(16, generator=g),
                            torch.randn(16, generator=g), 0.5 + torch.rand(16, generator=g))
    folder = tmp_path_factory.mktemp("run")
    save_checkpoint(folder / MODEL_FILE, model.state_dict(), config, {"complete": True})
    return folder


def episode(seed: int) -> np.ndarray:
    """[STEPS, 16] float32 observations: follower angles (rad) and torques (N*m)."""
    rng = np.random.default_rng(seed)
    t = np.arange(STEPS)[:, None] * 0.1
    return (np.sin(t + rng.uniform(0, 6, 16)) * rng.uniform(0.2, 1.5, 16)).astype(np.float32)


def local_rollout(policy, obs: np.ndarray) -> np.ndarray:
    """Step-mode rollout in this process, the state carried the TorchRL way (step_mdp)."""
    td, out = TensorDict({}, []), []
    with torch.no_grad():
        for k, o in enumerate(obs):
            td.update({OBSERVATION: torch.from_numpy(o), IS_INIT: torch.tensor([k == 0])})
            td = policy(td)
            out.append(td[ACTION].numpy().copy())
            td = step_mdp(td, keep_other=False, exclude_action=True)
    return np.stack(out)


@pytest.fixture
def serving(run):
    """(server, client) with the server answering in a thread (bounded: 200 datagrams or 10 s idle)."""
    server = make_server(run)
    thread = threading.Thread(target=server.serve, kwargs={"max_requests": 200, "idle_timeout_s": 10.0}, daemon=True)
    thread.start()
    client = PolicyClient(*server.address, timeout_s=2.0)
    yield server, client
    server.stop()
    thread.join(5)
    server.close()
    client.close()


def test_episode_matches_local_rollout_and_episode_start_resets(run, serving):
    server, client = serving
    policy = load_policy(run)
    first, second = episode(0), episode(1)
    second[0] = first[0]
    got1 = np.stack([client.step(o, episode_start=k == 0) for k, o in enumerate(first)])
    got2 = np.stack([client.step(o, episode_start=k == 0) for k, o in enumerate(second)])
    np.testing.assert_allclose(got1, local_rollout(policy, first), rtol=0, atol=1e-6)
    np.testing.assert_allclose(got2, local_rollout(policy, second), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(got2[0], got1[0])  # the state was reset at the episode start
    assert not np.allclose(got1[1:], got1[:-1], atol=1e-4)  # the policy is not constant: the test can fail
    assert server.answered == 2 * STEPS and not server.rejected


def test_malformed_requests_are_rejected_and_the_state_survives(run, serving):
    server, client = serving
    obs = episode(2)
    want = local_rollout(load_policy(run), obs)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.settimeout(0.3)
    got = [client.step(obs[0], episode_start=True), client.step(obs[1])]
    nan = obs[2].copy()
    nan[5] = math.nan
    bad = {
        "size": REQUEST.pack(client.seq + 1, 0, *obs[2])[:-1],
        "non_finite": REQUEST.pack(client.seq + 1, 0, *nan),
        "flags": REQUEST.pack(client.seq + 1, 0x80, *obs[2]),
        "stale": REQUEST.pack(client.seq - 1, 0, *obs[2]),
    }
    for data in bad.values():
        raw.sendto(data, server.address)
        with pytest.raises(TimeoutError):
            raw.recv(1024)  # no reply to a malformed request
    assert server.rejected == {reason: 1 for reason in bad}
    # a repeated request (a client's retry) gets the same reply without stepping the policy
    raw.sendto(REQUEST.pack(client.seq, 0, *obs[1]), server.address)
    assert struct.unpack("<I16f", raw.recv(1024))[1:] == tuple(got[-1].tolist())
    got += [client.step(o) for o in obs[2:]]
    np.testing.assert_allclose(np.stack(got), want, rtol=0, atol=1e-6)
    raw.close()


def test_low_pass_filter_smooths_the_served_actions(run, serving):
    server, client = serving
    obs = episode(3)
    raw = np.stack([client.step(o, episode_start=k == 0) for k, o in enumerate(obs)])
    tau, period = 0.3, 0.1
    filtered = make_server(run, lpf_tau=tau, period_s=period)
    thread = threading.Thread(target=filtered.serve, kwargs={"max_requests": STEPS, "idle_timeout_s": 10.0}, daemon=True)
    thread.start()
    other = PolicyClient(*filtered.address, timeout_s=2.0)
    got = np.stack([other.step(o, episode_start=k == 0) for k, o in enumerate(obs)])
    thread.join(5)
    filtered.close()
    other.close()
    a, want = math.exp(-period / tau), [raw[0]]
    for u in raw[1:]:
        want.append(a * want[-1] + (1 - a) * u)
    np.testing.assert_allclose(got, np.stack(want), rtol=0, atol=1e-5)


def test_cli_prints_the_port_and_stops_after_max_requests(run):
    proc = subprocess.Popen([sys.executable, "-m", "ssm_imitation.serve", str(run), "--max-requests", "3",
                             "--idle-timeout", "20"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"serving {run} on 127.0.0.1:"), line
        client = PolicyClient("127.0.0.1", int(line.rsplit(":", 1)[1]), timeout_s=5.0)
        obs = episode(4)[:3]
        got = np.stack([client.step(o, episode_start=k == 0) for k, o in enumerate(obs)])
        client.close()
        assert proc.wait(timeout=20) == 0, proc.stderr.read()
    finally:
        proc.kill()
    np.testing.assert_allclose(got, local_rollout(load_policy(run), obs), rtol=0, atol=1e-6)
    assert "answered 3 of 3 requests" in proc.stderr.read()


@pytest.mark.parametrize("args,message", [(["--port", "70000"], "not a UDP port"),
                                          (["--lpf-tau", "-1"], "is not a number > 0"),
                                          (["--max-requests", "1.5"], "is not an integer > 0"),
                                          (["--idle-timeout", "nan"], "is not a number > 0"),
                                          (["--period", "0.1"], "it needs --lpf-tau")])
def test_cli_rejects_bad_arguments_with_usage_and_exit_code_2(run, args, message, capsys):
    from ssm_imitation.serve import main

    with pytest.raises(SystemExit) as e:
        main([str(run), *args])
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_cli_stops_cleanly_on_ctrl_c(run):
    import os
    import signal
    from pathlib import Path

    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    proc = subprocess.Popen([sys.executable, "-m", "ssm_imitation.serve", str(run)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout.readline().startswith(f"serving {run} on 127.0.0.1:")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err and "answered 0 of 0 requests" in err, err
