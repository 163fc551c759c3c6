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
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import step_mdp

from ssm_imitation import load_policy
from ssm_imitation.config import compose, resolved
from ssm_imitation.keys import ACTION, IS_INIT, NEXT, OBSERVATION
from ssm_imitation.policy.udp_link import (
    DATAGRAM_SIZE,
    EPISODE_START,
    HELD,
    KIND_REPLY,
    KIND_REQUEST,
    MAX_SEQ,
    REJECT_REASONS,
    LinkError,
    PolicyClient,
    PolicyServer,
    latency_stats,
    make_key_file,
    observation_envelope,
    pack,
    read_key_file,
    session_mark_file,
    session_start,
    unpack,
)
from ssm_imitation.robot.limits import reference_envelope
from ssm_imitation.serve import make_server
from ssm_imitation.policy.checkpoint import MODEL_FILE, build_model, save_checkpoint

STEPS = 30
KEY = bytes(range(32))
ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A run folder as the trainer writes it: an untrained Mamba with non-trivial normalisation,
    its commands about the middle of the robot's envelope (none of them held)."""
    torch.manual_seed(0)
    config = resolved(compose(["+model=mamba", "objective=absolute"]))  # one-step commands
    model = build_model(config["model"])
    g = torch.Generator().manual_seed(1)
    low, high = (torch.as_tensor(b, dtype=torch.float32) for b in reference_envelope())
    model.set_normalization(torch.randn(16, generator=g), 0.5 + torch.rand(16, generator=g),
                            (low + high) / 2, (0.02 + 0.03 * torch.rand(16, generator=g)) * (high - low))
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
        obs, session = episode(0), session_start()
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
        server.handle(requests(episode(1), session_start(session))[0], sender)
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
        session, got = session_start(), []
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
        session, got = session_start(), []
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


# ---------------------------------------------------------------- replays, sessions, the output bound


class Echo(TensorDictModuleBase):
    """A stateless executed policy for the session rules: the command is the observation."""

    in_keys, out_keys = [OBSERVATION, IS_INIT], [ACTION]

    def forward(self, td):
        td.set(ACTION, td.get(OBSERVATION).clone())
        td.set(NEXT, TensorDict({}, td.batch_size))
        return td


A, B, C = ("10.0.0.1", 5000), ("10.0.0.2", 5000), ("10.0.0.3", 5000)


def test_a_recorded_session_is_refused_after_a_restart_and_the_control_pc_keeps_the_link(run, tmp_path, want):
    """A session recorded off the wire, replayed (from another address) to the server restarted with
    the same key: no reply at all, and the real control PC's new episode, interleaved with the
    replay, is answered step for step."""
    key_file = make_key_file(tmp_path / "link.key")
    key, mark = read_key_file(key_file), session_mark_file(key_file)
    first = make_server(run, key, mark_file=mark)
    try:
        recorded = requests(episode(0), session_start(), key)
        assert all(first.handle(d, A) is not None for d in recorded)
    finally:
        first.close()
    assert int(mark.read_text()) == unpack(key, recorded[0], KIND_REQUEST)[1][1]
    restarted = make_server(run, key, mark_file=mark)
    try:
        real = requests(episode(1), session_start(), key)
        got = []
        for replayed, ours in zip(recorded, real):
            assert restarted.handle(replayed, B) is None
            reason, fields = unpack(key, restarted.handle(ours, A) or b"", KIND_REPLY)
            got.append(np.array(fields[3], dtype=np.float32))
        np.testing.assert_array_equal(np.stack(got), want[1])
        assert restarted.rejected["replay"] == 1 and restarted.rejected["session"] + restarted.rejected["busy"] == STEPS - 1
        assert restarted.answered == STEPS
    finally:
        restarted.close()


def test_a_session_replayed_after_4097_newer_ones_is_refused():
    server = PolicyServer(Echo(), KEY)
    try:
        obs = episode(0)[0].tolist()
        old = pack(KEY, KIND_REQUEST, EPISODE_START, session := session_start(), 1, obs)
        assert server.handle(old, A) is not None
        for _ in range(4097):
            session = session_start(session)
            assert server.handle(pack(KEY, KIND_REQUEST, EPISODE_START, session, 1, obs), A) is not None
        assert server.handle(old, A) is None and server.rejected["replay"] == 1
    finally:
        server.close()


def test_a_session_start_off_the_servers_clock_is_refused():
    server = PolicyServer(Echo(), KEY, clock_bound_s=30.0)
    try:
        obs = episode(0)[0].tolist()
        for skew_s in (-60.0, 60.0):  # a recording older than the bound (the mark lost), a clock far ahead
            start = session_start() + int(skew_s * 1e6)
            assert server.handle(pack(KEY, KIND_REQUEST, EPISODE_START, start, 1, obs), A) is None
        assert server.rejected["clock"] == 2 and server.mark == 0  # a refused start moves no mark
        assert server.handle(pack(KEY, KIND_REQUEST, EPISODE_START, session_start(), 1, obs), A) is not None
    finally:
        server.close()


def test_resending_the_last_datagram_does_not_hold_the_session():
    """Retries are answered from the cache but hold nothing: a replayer resending the owner's last
    datagram (from the owner's address) cannot keep another control PC out past the timeout."""
    server = PolicyServer(Echo(), KEY, session_timeout_s=0.3)
    try:
        obs = episode(0)
        ours = requests(obs[:3], session_start())
        assert all(server.handle(d, A) is not None for d in ours)
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            assert server.handle(ours[-1], A) is not None  # the cached reply
            time.sleep(0.02)
        assert server.retries > 10 and server.answered == 3
        assert server.handle(requests(obs[:1], session_start())[0], C) is not None  # the other PC takes over
        assert server.owner == C and server.rejected["busy"] == 0
    finally:
        server.close()


def test_the_clients_sequence_running_out_starts_a_new_session(run):
    server = make_server(run, KEY)
    client = PolicyClient(*server.address, KEY)
    try:
        obs = episode(0)
        assert server.handle(client.request(obs[0], episode_start=True), A) is not None
        old = client.session
        client.seq = MAX_SEQ - 1
        assert server.handle(client.request(obs[1]), A) is not None  # seq 2**32 - 1: the last one
        data = client.request(obs[2])
        flags, session, seq, _ = unpack(KEY, data, KIND_REQUEST)[1]
        assert flags == EPISODE_START and session > old and seq == 1
        assert server.handle(data, A) is not None and server.session == session
    finally:
        client.close()
        server.close()


def _adversarial(n: int) -> np.ndarray:
    """[n, 16] observations inside the envelope, each channel alternating between its two ends
    (a different phase per channel), the worst a policy can be fed without being rejected."""
    low, high = observation_envelope()
    flip = (np.arange(n)[:, None] // (1 + np.arange(16)[None] % 3)) % 2
    return np.where(flip == 1, high, low).astype(np.float32)


ENCODER_MODELS = {"mamba": ["+model=mamba", "model.d_model=16", "objective=absolute"], "lstm": ["+model=lstm", "model.hidden=16"],
                  "transformer": ["+model=transformer", "model.d_model=8", "model.n_heads=2", "model.n_layers=1",
                                  "model.d_ff=16", "window.length=10"],
                  "replay": ["+model=replay"]}


@pytest.mark.parametrize("name", list(ENCODER_MODELS))
def test_every_served_reference_of_every_encoder_stays_inside_the_robots_envelope(name, tmp_path):
    """1,000 adversarial in-envelope observations to each encoder, its commands scaled far beyond
    the robot (normalisation std 100, no output bound of its own): every reply inside the joint
    ranges and torque limits, each held one counted and flagged."""
    torch.manual_seed(0)
    config = resolved(compose(ENCODER_MODELS[name]))
    model = build_model(config["model"])
    model.set_normalization(torch.zeros(16), torch.full((16,), 3.0), torch.zeros(16), torch.full((16,), 100.0))
    if name == "replay":
        model.fit([torch.linspace(-20, 20, 200)[:, None].expand(200, 16).contiguous()])
    save_checkpoint(tmp_path / MODEL_FILE, model.state_dict(), config, {"complete": True})
    server = make_server(tmp_path, KEY)
    try:
        low, high = reference_envelope()
        replies = [server.handle(d, A) for d in requests(_adversarial(1000), session_start())]
        assert server.answered == 1000
        fields = [unpack(KEY, r, KIND_REPLY)[1] for r in replies]
        got = np.array([f[3] for f in fields], dtype=np.float64)
        assert ((got >= low) & (got <= high)).all()
        held = np.array([bool(f[0] & HELD) for f in fields])
        assert 0 < server.held == held.sum() and held.mean() > 0.5  # the policy left the envelope: held
        at_bound = np.isin(got[held].astype(np.float32), np.concatenate(server.bounds)).any(axis=1)
        assert at_bound.all()  # a held reply sits at a bound (the float32 bound next inside the robot's)
    finally:
        server.close()
