"""The UDP learning server: answers like a local step-mode rollout, signs and verifies every datagram,
one session at a time, and rejects (counts, never steps on) bad, forged, replayed or absurd input."""

from __future__ import annotations

import math
import os
import secrets
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp

from ssm_imitation import load_policy
from ssm_imitation.config import compose, resolved
from ssm_imitation.keys import ACTION, IS_INIT, OBSERVATION
from ssm_imitation.policy.link import (
    DATAGRAM_SIZE,
    EPISODE_START,
    KIND_REPLY,
    KIND_REQUEST,
    REJECT_REASONS,
    LinkError,
    PolicyClient,
    PolicyServer,
    latency_stats,
    make_key_file,
    pack,
    read_key_file,
    unpack,
)
from ssm_imitation.serve import make_server
from ssm_imitation.train.checkpoint import MODEL_FILE, build_model, save_checkpoint

STEPS = 30
KEY = bytes(range(32))
ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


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


@pytest.fixture(scope="module")
def key_file(tmp_path_factory):
    return make_key_file(tmp_path_factory.mktemp("key") / "link.key")


def episode(seed: int, steps: int = STEPS) -> np.ndarray:
    """[steps, 16] float32 observations inside the robot's envelope: angles (rad), torques (N*m)."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps)[:, None] * 0.1
    obs = np.sin(t + rng.uniform(0, 6, 16)) * rng.uniform(0.1, 0.5, 16)
    obs[:, 3], obs[:, 7] = -np.abs(obs[:, 3]), np.abs(obs[:, 7])  # joint 4 bends one way, the gripper opens from 0
    return obs.astype(np.float32)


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


@pytest.fixture(scope="module")
def want(run):
    """What an in-process rollout answers to episode(0) and episode(1)."""
    policy = load_policy(run)
    return {s: local_rollout(policy, episode(s)) for s in (0, 1)}


class Serving:
    """A server answering in a thread (bounded: 2,000 datagrams or 10 s idle) and its client."""

    def __init__(self, server: PolicyServer, key: bytes | None = KEY):
        self.server = server
        self.thread = threading.Thread(target=server.serve, kwargs={"max_requests": 2000, "idle_timeout_s": 10.0},
                                       daemon=True)
        self.thread.start()
        self.client = PolicyClient(*server.address, key, timeout_s=2.0)

    def close(self):
        self.server.stop()
        self.thread.join(5)
        self.server.close()
        self.client.close()


@pytest.fixture
def serving(run):
    s = Serving(make_server(run, KEY))
    yield s.server, s.client
    s.close()


def requests(obs: np.ndarray, session: int, key: bytes = KEY, first_seq: int = 1) -> list[bytes]:
    return [pack(key, KIND_REQUEST, EPISODE_START if k == 0 else 0, session, first_seq + k, o.tolist())
            for k, o in enumerate(obs)]


def action(reply: bytes) -> np.ndarray:
    reason, fields = unpack(KEY, reply, KIND_REPLY)
    assert not reason, reason
    return np.array(fields[3], dtype=np.float32)


def test_episode_matches_local_rollout_and_episode_start_resets(serving, want):
    server, client = serving
    first, second = episode(0), episode(1)
    got1 = np.stack([client.step(o, episode_start=k == 0) for k, o in enumerate(first)])
    session1 = client.session
    got2 = np.stack([client.step(o, episode_start=k == 0) for k, o in enumerate(second)])
    assert client.session != session1  # a new session at each episode start
    np.testing.assert_array_equal(got1, want[0])  # float32 both ways: the same numbers
    np.testing.assert_array_equal(got2, want[1])
    assert not np.allclose(got1[1:], got1[:-1], atol=1e-4)  # the policy is not constant: the test can fail
    assert server.answered == 2 * STEPS and not sum(server.rejected.values())
    assert len(client.rtt_s) == 2 * STEPS and latency_stats(client.rtt_s)["rtt_max_ms"] < 1000


def test_every_kind_of_bad_datagram_is_rejected_counted_and_never_stepped(run, want):
    """Straight through `handle` (no socket): each bad datagram gets no reply, is counted under its
    reason, and the state goes on as if it had not been sent."""
    server = make_server(run, KEY)
    try:
        obs, session = episode(0), 7
        good = requests(obs, session)
        got = [action(server.handle(good[k], ("127.0.0.1", 5000))) for k in range(3)]
        sender = ("127.0.0.1", 5000)
        nan = obs[3].copy()
        nan[5] = math.nan
        huge = obs[3].copy()
        huge[:] = 1e20
        flipped = bytearray(good[3])
        flipped[40] ^= 0x01  # one bit of the payload
        bad = {
            "size": (good[3][:-1], sender),
            "format": (b"XXXX" + good[3][4:], sender),
            "signature": (bytes(flipped), sender),
            "flags": (pack(KEY, KIND_REQUEST, 0x80, session, 4, obs[3].tolist()), sender),
            "busy": (good[3], ("127.0.0.1", 5001)),  # the right datagram from another sender
            "session": (pack(KEY, KIND_REQUEST, 0, session + 1, 4, obs[3].tolist()), sender),  # no episode start
            "stale": (good[1], sender),  # a replayed older datagram
            "repeat_mismatch": (pack(KEY, KIND_REQUEST, 0, session, 3, obs[4].tolist()), sender),
            "non_finite": (pack(KEY, KIND_REQUEST, 0, session, 4, nan.tolist()), sender),
            "envelope": (pack(KEY, KIND_REQUEST, 0, session, 4, huge.tolist()), sender),
        }
        for reason, (data, who) in bad.items():
            assert server.handle(data, who) is None, reason
        assert {k: v for k, v in server.rejected.items() if v} == {reason: 1 for reason in bad}
        assert set(server.rejected) == set(REJECT_REASONS)
        assert server.answered == 3
        # the retry of the last request (the same bytes) gets the cached reply, without stepping
        assert action(server.handle(good[2], sender)).tolist() == got[-1].tolist()
        assert server.retries == 1 and server.answered == 3
        got += [action(server.handle(d, sender)) for d in good[3:]]
        np.testing.assert_array_equal(np.stack(got), want[0])
        # an ended session's episode start, replayed, is refused: a session is never reused
        server.handle(requests(episode(1), 99)[0], sender)
        assert server.handle(good[0], sender) is None and server.rejected["replay"] == 1
    finally:
        server.close()


def test_a_datagram_with_any_byte_flipped_gets_no_reply(run, serving):
    server, client = serving
    request = client.request(episode(0)[0], episode_start=True)
    for i in range(DATAGRAM_SIZE):  # in `handle`: every one of the 116 bytes is covered
        data = bytearray(request)
        data[i] ^= 0x10
        assert server.handle(bytes(data), ("127.0.0.1", 1)) is None, i
    assert server.answered == 0 and server.rejected["signature"] + server.rejected["format"] == DATAGRAM_SIZE
    data = bytearray(request)  # and through the socket: no reply, counted
    data[60] ^= 0x01
    before = server.rejected["signature"]
    assert client.exchange(bytes(data), 0.3) is None
    assert server.rejected["signature"] == before + 1
    assert client.exchange(request, 2.0) is not None  # the intact datagram is answered


def test_a_second_client_is_refused_until_the_session_goes_silent(run, want):
    s = Serving(make_server(run, KEY, session_timeout_s=0.5))
    other = PolicyClient(*s.server.address, KEY, timeout_s=0.2, retries=0)
    try:
        obs = episode(0)
        got = [s.client.step(obs[0], episode_start=True)]
        for k in range(1, STEPS):
            got.append(s.client.step(obs[k]))
            if k % 10 == 0:  # the intruder tries to open its own session, or to join the first
                with pytest.raises(TimeoutError):
                    other.step(episode(1)[0], episode_start=True)
        np.testing.assert_array_equal(np.stack(got), want[0])  # not interleaved
        assert s.server.rejected["busy"] == 2
        time.sleep(0.6)  # the first session is silent: another control PC may take over
        np.testing.assert_array_equal(other.step(episode(1)[0], episode_start=True), want[1][0])
    finally:
        other.close()
        s.close()


def test_after_the_1e20_probe_replies_are_finite_and_equal_a_clean_run(run, want):
    obs = episode(0)
    probe = np.full(16, 1e20, dtype=np.float32)
    # the envelope rejects the probe without stepping: the run goes on exactly as a clean one
    server = make_server(run, KEY)
    try:
        session, got = 11, []
        for k, data in enumerate(requests(obs, session)):
            if k == 10:
                assert server.handle(pack(KEY, KIND_REQUEST, 0, session, 11, probe.tolist()), ("h", 1)) is None
            got.append(action(server.handle(data, ("h", 1))))
        np.testing.assert_array_equal(np.stack(got), want[0])
        assert server.rejected["envelope"] == 1 and server.state_resets == 0
    finally:
        server.close()
    # without the envelope the state guard catches it: the state restarts, no later reply is NaN
    server = make_server(run, KEY, envelope=False)
    try:
        session, got = 12, []
        datagrams = requests(obs[:10], session) + [pack(KEY, KIND_REQUEST, 0, session, 11, probe.tolist())] + \
            [pack(KEY, KIND_REQUEST, 0, session, 12 + k, o.tolist()) for k, o in enumerate(obs[10:])]
        replies = [server.handle(d, ("h", 1)) for d in datagrams]
        assert server.state_resets == 1 and replies[10] is None and server.rejected["non_finite_output"] == 1
        later = np.stack([action(r) for r in replies[11:]])
        assert np.isfinite(later).all()
        np.testing.assert_array_equal(later, local_rollout(load_policy(run), obs[10:]))  # a fresh clean run
    finally:
        server.close()


def test_under_a_flood_the_good_client_keeps_its_latency_and_nothing_forged_is_accepted(run, want):
    """A bounded flood (10x the request rate, 600 datagrams: junk and wrongly signed requests) from
    another loopback socket while the good client sends 60 requests at a 25 ms period. p99 < 5 ms
    (on a machine so loaded that the quiet run alone misses it: no worse than 1.5 x the quiet p99)."""
    s = Serving(make_server(run, KEY))
    n, period = 60, 0.025
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(0)
    wrong_key = secrets.token_bytes(32)
    forged = [pack(wrong_key, KIND_REQUEST, EPISODE_START * (i % 2), int(rng.integers(2**63)), i, episode(2)[0].tolist())
              for i in range(300)]
    junk = [rng.bytes(int(rng.integers(1, 200))) for _ in range(300)]
    stop = threading.Event()

    def flooder():
        for data in (x for pair in zip(forged, junk) for x in pair):
            if stop.is_set():
                break
            flood.sendto(data, s.server.address)
            time.sleep(period / 10 * 0.9)

    def paced_episode() -> tuple[np.ndarray, dict]:
        s.client.rtt_s.clear()
        got, t_next = [], time.monotonic()
        for k, o in enumerate(episode(0, n)):
            got.append(s.client.step(o, episode_start=k == 0))
            t_next += period
            time.sleep(max(0.0, t_next - time.monotonic()))
        return np.stack(got), latency_stats(s.client.rtt_s)

    thread = threading.Thread(target=flooder, daemon=True)
    try:
        _, quiet = paced_episode()
        thread.start()
        got, flooded = paced_episode()
        thread.join(10)
        time.sleep(0.2)
        np.testing.assert_array_equal(got[:STEPS], want[0])
        assert s.server.answered == 2 * n  # the good client's requests, and nothing forged
        rejected = s.server.rejected
        assert rejected["signature"] + rejected["size"] + rejected["format"] == 600, dict(rejected)
        assert flooded["rtt_p99_ms"] < max(5.0, 1.5 * quiet["rtt_p99_ms"]), (quiet, flooded)
    finally:
        stop.set()
        flood.close()
        s.close()


def test_an_insecure_server_binds_only_loopback_and_answers_unsigned(run, want):
    with pytest.raises(LinkError, match="loopback"):
        make_server(run, None, host="0.0.0.0")
    s = Serving(make_server(run, None), key=None)
    try:
        got = np.stack([s.client.step(o, episode_start=k == 0) for k, o in enumerate(episode(0))])
        np.testing.assert_array_equal(got, want[0])
    finally:
        s.close()


def test_key_files_are_owner_only_and_never_overwritten(tmp_path):
    path = make_key_file(tmp_path / "k")
    assert stat.S_IMODE(path.stat().st_mode) == 0o600 and len(read_key_file(path)) == 32
    assert [p.name for p in tmp_path.iterdir()] == ["k"]  # no temporary left behind
    before = path.read_bytes()
    with pytest.raises(LinkError, match="never overwritten"):
        make_key_file(path)
    assert path.read_bytes() == before
    path.chmod(0o644)
    with pytest.raises(LinkError, match="read by others"):
        read_key_file(path)
    (tmp_path / "short").write_text("abcd")
    (tmp_path / "short").chmod(0o600)
    with pytest.raises(LinkError, match="64 hex digits"):
        read_key_file(tmp_path / "short")


def test_low_pass_filter_smooths_the_served_actions(run, want):
    tau, period = 0.3, 0.1
    s = Serving(make_server(run, KEY, lpf_tau=tau, period_s=period))
    try:
        got = np.stack([s.client.step(o, episode_start=k == 0) for k, o in enumerate(episode(0))])
    finally:
        s.close()
    a, smooth = math.exp(-period / tau), [want[0][0]]
    for u in want[0][1:]:
        smooth.append(a * smooth[-1] + (1 - a) * u)
    np.testing.assert_allclose(got, np.stack(smooth), rtol=0, atol=1e-5)


def test_cli_makes_a_key_serves_and_counts_every_rejection_reason(run, tmp_path):
    key = tmp_path / "link.key"
    from ssm_imitation.serve import main

    main(["--make-key", str(key)])
    assert stat.S_IMODE(key.stat().st_mode) == 0o600
    proc = subprocess.Popen([sys.executable, "-m", "ssm_imitation.serve", str(run), "--key-file", str(key),
                             "--max-requests", "4", "--idle-timeout", "20"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"serving {run} on 127.0.0.1:"), line
        client = PolicyClient("127.0.0.1", int(line.rsplit(":", 1)[1]), read_key_file(key), timeout_s=5.0)
        obs = episode(4)[:3]
        got = np.stack([client.step(o, episode_start=k == 0) for k, o in enumerate(obs)])
        client.sock.sendto(b"junk", client.address)
        client.close()
        assert proc.wait(timeout=20) == 0, proc.stderr.read()
    finally:
        proc.kill()
    np.testing.assert_array_equal(got, local_rollout(load_policy(run), obs))
    err = proc.stderr.read()
    assert "answered 3 of 4 datagrams" in err and "Traceback" not in err, err
    assert "rejected " + ", ".join(f"{r} {int(r == 'size')}" for r in REJECT_REASONS) in err, err


@pytest.mark.parametrize("args,message", [(["--port", "99999"], "not a UDP port"),
                                          (["--lpf-tau", "-1"], "is not a number > 0"),
                                          (["--max-requests", "1.5"], "is not an integer > 0"),
                                          (["--idle-timeout", "nan"], "is not a number > 0"),
                                          (["--period", "0.1"], "it needs --lpf-tau"),
                                          (["--bogus"], "unrecognized arguments"),
                                          ([], "give --key-file"),
                                          (["--key-file", "/no/such/key"], "cannot read key file"),
                                          (["--insecure", "--host", "0.0.0.0"], "loopback"),
                                          (["--insecure", "--host", "no-such-host.invalid"], "loopback"),
                                          (["--key-file", "KEY", "--host", "no-such-host.invalid"], "cannot bind"),
                                          (["--key-file", "KEY", "--host", "192.0.2.1"], "cannot bind")])
def test_cli_rejects_bad_arguments_in_one_line_with_exit_code_2(run, key_file, args, message, capsys):
    from ssm_imitation.serve import main

    with pytest.raises(SystemExit) as e:
        main([str(run), *[str(key_file) if a == "KEY" else a for a in args]])
    err = capsys.readouterr().err
    assert e.value.code == 2 and message in err and err.count("\n") == 1 and err.startswith("error: "), err


def test_cli_missing_run_folder_is_one_line_with_exit_code_2(tmp_path, capsys):
    from ssm_imitation.serve import main

    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "missing"), "--insecure"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err == f"error: run folder {tmp_path / 'missing'} does not exist (see --help)\n"


@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM"])
def test_cli_stops_cleanly_on_ctrl_c_and_on_kill(run, stop):
    """Ctrl-C (SIGINT), also where the server was started with SIGINT ignored (as `cmd &` in a
    script starts it), and `kill PID` (SIGTERM) stop it cleanly: exit code 0 and its summary."""
    import signal

    proc = subprocess.Popen([sys.executable, "-m", "ssm_imitation.serve", str(run), "--insecure"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert proc.stdout.readline().startswith(f"serving {run} on 127.0.0.1:")
        proc.send_signal(getattr(signal, stop))
        _, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0 and "Traceback" not in err and "answered 0 of 0 datagrams" in err, err
