"""The control-PC link: signed UDP datagrams between a control PC and a served policy.

One request per control period carries the follower's observation; the reply carries the leader
reference the controller tracks. All little-endian, 116 bytes each way:

    offset  size  field
    0       4     magic  b"SSMI"
    4       1     version  2
    5       1     kind  1 = request, 2 = reply
    6       1     flags  request: bit 0 = episode start; reply: bit 1 = the server reset its state here
    7       1     reserved  0
    8       8     session  uint64, chosen by the control PC at each episode start (random, never reused)
    16      4     seq  uint32, strictly increasing within a session
    20      64    float32[16]  request: observation (follower angles rad, torques N*m);
                               reply: action (leader angles rad, torques N*m)
    84      32    tag  HMAC-SHA256(key, bytes 0-83); all zeros on an insecure (loopback-only) link

`PolicyServer` answers one session at a time and never steps its policy on a datagram it rejects
(each rejection is counted by reason, `REJECT_REASONS`); `PolicyClient` is the control PC's side
with a per-request deadline. The key is 32 random bytes stored as 64 hex digits in a file only its
owner may read (`make_key_file`, `read_key_file`).
"""

from __future__ import annotations

import hashlib
import hmac
import ipaddress
import logging
import math
import os
import secrets
import socket
import struct
import time
from collections import Counter, deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from ssm_imitation.keys import ACTION, IS_INIT, NEXT, OBSERVATION, POS, SIGNALS, TORQUE, VEL

log = logging.getLogger(__name__)

OBS_DIM = ACT_DIM = 16
MAGIC, VERSION = b"SSMI", 2
KIND_REQUEST, KIND_REPLY = 1, 2
EPISODE_START = 0x01  # request flags bit 0
STATE_RESET = 0x02  # reply flags bit 1: the state would have become non-finite and restarted at this step
HEADER = struct.Struct("<4sBBBBQI")  # magic, version, kind, flags, reserved, session, seq
BODY = struct.Struct(f"<{OBS_DIM}f")
TAG_SIZE = hashlib.sha256().digest_size  # 32
DATAGRAM_SIZE = HEADER.size + BODY.size + TAG_SIZE  # 116 bytes, requests and replies
SIGNED_SIZE = HEADER.size + BODY.size
NO_TAG = bytes(TAG_SIZE)
KEY_BYTES = 32
POLL_S = 0.1  # socket timeout of the serve loop (s): how often it checks stop conditions
SESSION_TIMEOUT_S = 2.0  # a session silent this long (s) may be taken over by another sender
SEEN_SESSIONS = 4096  # ended session ids remembered (an old session's episode start is a replay)
VELOCITY_LIMIT = 20.0  # rad/s, |follower velocity| accepted when the observation carries velocities
LOG_BURST, LOG_EVERY_S = 10, 1.0  # per reason: log the first LOG_BURST rejections, then one line per LOG_EVERY_S

# Why a datagram got no reply, cheapest check first (the server's `rejected` counts every one).
REJECT_REASONS = ("size", "format", "signature", "flags", "busy", "session", "replay", "stale",
                  "repeat_mismatch", "non_finite", "envelope", "non_finite_output")


class LinkError(ValueError):
    """A key file, address or server setting that the link cannot run with (one line)."""


# ---------------------------------------------------------------- keys


def make_key_file(path: str | os.PathLike) -> Path:
    """Create a new key file (64 hex digits, mode 0600) at `path`; an existing file is never replaced.

    Written to a temporary sibling created with owner-only permissions, flushed, then linked into
    place (`os.link` fails if `path` exists), so no reader sees a partial or other-readable key."""
    from ssm_imitation.data.atomic import tmp_sibling

    path = Path(path)
    if path.exists():
        raise LinkError(f"{path} exists; a key file is never overwritten (remove it first, or pick another name)")
    if not path.parent.is_dir():
        raise LinkError(f"{path.parent} is not a folder")
    tmp = tmp_sibling(path)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        os.write(fd, (secrets.token_hex(KEY_BYTES) + "\n").encode())
        os.fsync(fd)
    finally:
        os.close(fd)
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise LinkError(f"{path} exists; a key file is never overwritten") from None
    finally:
        os.unlink(tmp)
    return path


def read_key_file(path: str | os.PathLike) -> bytes:
    """The 32-byte key of a key file; refused if others may read it or it is not 64 hex digits."""
    path = Path(path)
    try:
        st = path.stat()
        text = path.read_text().strip()
    except OSError as e:
        raise LinkError(f"cannot read key file {path}: {e.strerror or e}") from None
    if st.st_mode & 0o077:
        raise LinkError(f"key file {path} may be read by others (mode {st.st_mode & 0o777:04o}); chmod 600 it")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise LinkError(f"key file {path} does not hold {2 * KEY_BYTES} hex digits (make one with --make-key)")
    return key


def is_loopback(host: str) -> bool:
    """Whether `host` (a name or an address) resolves only to loopback addresses."""
    try:
        infos = socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)
    except OSError:
        return False
    return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


# ---------------------------------------------------------------- datagrams


def tag(key: bytes | None, signed: bytes) -> bytes:
    """HMAC-SHA256 of the header and payload; zeros without a key (insecure link)."""
    return NO_TAG if key is None else hmac.new(key, signed, hashlib.sha256).digest()


def pack(key: bytes | None, kind: int, flags: int, session: int, seq: int, values: Sequence[float]) -> bytes:
    """One datagram (DATAGRAM_SIZE bytes): header, 16 float32 values, tag."""
    signed = HEADER.pack(MAGIC, VERSION, kind, flags, 0, session, seq) + BODY.pack(*values)
    return signed + tag(key, signed)


def unpack(key: bytes | None, data: bytes, kind: int) -> tuple[str, tuple | None]:
    """("", (flags, session, seq, values)) for a well-formed datagram of `kind` whose tag verifies
    (not checked without a key), else (reason, None) with reason "size", "format" or "signature"."""
    if len(data) != DATAGRAM_SIZE:
        return "size", None
    magic, version, k, flags, reserved, session, seq = HEADER.unpack_from(data)
    if magic != MAGIC or version != VERSION or k != kind or reserved:
        return "format", None
    if key is not None and not hmac.compare_digest(tag(key, data[:SIGNED_SIZE]), data[SIGNED_SIZE:]):
        return "signature", None
    return "", (flags, session, seq, BODY.unpack_from(data, HEADER.size))


# ---------------------------------------------------------------- the physical envelope


def observation_envelope(obs_signals: Sequence[str] = (POS, TORQUE)) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) [8 * len(obs_signals)] of a physically possible follower observation: each joint
    range widened by `data.schema.ANGLE_MARGIN_RAD` (rad), torques within (1 + TORQUE_MARGIN) x the
    servo limit (N*m), velocities within VELOCITY_LIMIT (rad/s); the same margins as demonstrations."""
    from ssm_imitation.data.schema import ANGLE_MARGIN_RAD, TORQUE_MARGIN
    from ssm_imitation.robot.limits import axis_limits

    lim = axis_limits()
    bounds = {POS: (lim.angle_low - ANGLE_MARGIN_RAD, lim.angle_high + ANGLE_MARGIN_RAD),
              TORQUE: (-(1 + TORQUE_MARGIN) * lim.torque, (1 + TORQUE_MARGIN) * lim.torque),
              VEL: (np.full(8, -VELOCITY_LIMIT), np.full(8, VELOCITY_LIMIT))}
    unknown = [s for s in obs_signals if s not in SIGNALS]
    if unknown:
        raise LinkError(f"unknown observation signals {unknown}; known {SIGNALS}")
    return (np.concatenate([bounds[s][0] for s in obs_signals]).astype(np.float32),
            np.concatenate([bounds[s][1] for s in obs_signals]).astype(np.float32))


# ---------------------------------------------------------------- the server


class PolicyServer:
    """A step-mode policy behind a UDP socket (bound at construction; `port` 0 = any free port).

    `actor` is the executed policy (`ssm_imitation.policy.make_policy`): it reads OBSERVATION [16],
    IS_INIT [1] and its state keys and writes ACTION [16] and (NEXT, state). `key` (32 bytes) signs
    and verifies every datagram; `key=None` is an insecure link, bound only to a loopback address.
    `envelope` (low, high) [16] bounds an accepted observation (None: finite values only).

    Counters: `requests` (datagrams received), `answered` (policy steps replied), `retries`
    (a repeated request answered from the cache), `state_resets`, `rejected` (reason -> count, every
    reason of REJECT_REASONS present).
    """

    def __init__(self, actor, key: bytes | None, host: str = "127.0.0.1", port: int = 0,
                 envelope: tuple[np.ndarray, np.ndarray] | None = None, session_timeout_s: float = SESSION_TIMEOUT_S):
        if key is None and not is_loopback(host):
            raise LinkError(f"an insecure (unsigned) server binds only a loopback address, not {host!r}")
        if key is not None and len(key) != KEY_BYTES:
            raise LinkError(f"the key must be {KEY_BYTES} bytes, got {len(key)}")
        self.actor, self.key = actor, key
        self.envelope = None if envelope is None else tuple(np.asarray(b, dtype=np.float32) for b in envelope)
        self.session_timeout_s = float(session_timeout_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except (OSError, OverflowError) as e:
            self.sock.close()
            raise LinkError(f"cannot bind {host}:{port}: {getattr(e, 'strerror', None) or e}") from None
        self.sock.settimeout(POLL_S)
        self.address = self.sock.getsockname()
        self.state: TensorDict | None = None  # the (NEXT, ...) keys of the last step; None = no episode yet
        self.session: int | None = None
        self.owner: tuple | None = None  # sender address of the session
        self.last_seen = 0.0  # monotonic time (s) of the session's last accepted datagram
        self.last: tuple[int, bytes, bytes] | None = None  # (seq, request, reply) of the last step
        self.seen: deque[int] = deque(maxlen=SEEN_SESSIONS)
        self.requests, self.answered, self.retries, self.state_resets = 0, 0, 0, 0
        self.rejected = Counter(dict.fromkeys(REJECT_REASONS, 0))
        self._log_state: dict[str, list] = {}  # reason -> [logged, suppressed, last log time]
        self.stopped = False

    def _reject(self, reason: str, sender, message: str) -> None:
        """Count a rejection; log it (the first LOG_BURST per reason, then once per LOG_EVERY_S)."""
        self.rejected[reason] += 1
        state = self._log_state.setdefault(reason, [0, 0, 0.0])
        now = time.monotonic()
        if state[0] < LOG_BURST or now - state[2] >= LOG_EVERY_S:
            more = f" (+{state[1]} more since the last line)" if state[1] else ""
            log.warning("rejected datagram from %s (%s): %s%s", _addr(sender), reason, message, more)
            state[0], state[1], state[2] = state[0] + 1, 0, now
        else:
            state[1] += 1

    def handle(self, data: bytes, sender=("?", 0)) -> bytes | None:
        """The reply to one datagram, or None (a rejection: counted in `rejected`, the state untouched)."""
        reason, fields = unpack(self.key, data, KIND_REQUEST)
        if fields is None:
            return self._reject(reason, sender, {"size": f"{len(data)} bytes, a datagram has {DATAGRAM_SIZE}",
                                                 "format": "not a version-2 request (magic, version, kind, reserved)",
                                                 "signature": "the HMAC tag does not verify"}[reason])
        flags, session, seq, values = fields
        if flags & ~EPISODE_START:
            return self._reject("flags", sender, f"unknown flag bits 0x{flags:02x} (only bit 0, episode start)")
        start = bool(flags & EPISODE_START)
        now = time.monotonic()
        if self.owner is not None and sender != self.owner and now - self.last_seen < self.session_timeout_s:
            return self._reject("busy", sender, f"session {self.session:016x} of {_addr(self.owner)} is active "
                                                f"(taken over after {self.session_timeout_s:g} s of silence)")
        new = session != self.session
        if new:
            if not start:
                return self._reject("session", sender, f"session {session:016x} is not open (no episode start)")
            if session in self.seen:
                return self._reject("replay", sender, f"session {session:016x} has ended; a session is never reused")
        elif seq <= self.last[0]:
            if seq == self.last[0]:
                if data == self.last[1]:
                    self.retries += 1
                    self.last_seen = now
                    return self.last[2]  # the client's retry: the same reply, the policy is not stepped twice
                return self._reject("repeat_mismatch", sender, f"seq {seq} repeated with another payload")
            return self._reject("stale", sender, f"seq {seq} is not after the last {self.last[0]}")
        elif start:
            return self._reject("session", sender, f"episode start inside session {session:016x}: "
                                                   "a new episode needs a new session id")
        obs = np.array(values, dtype=np.float32)
        if not np.isfinite(obs).all():
            bad = np.flatnonzero(~np.isfinite(obs)).tolist()
            return self._reject("non_finite", sender, f"seq {seq}: observation values {bad} are NaN or inf")
        if self.envelope is not None:
            low, high = self.envelope
            out = (obs < low) | (obs > high)
            if out.any():
                i = int(np.flatnonzero(out)[0])
                return self._reject("envelope", sender, f"seq {seq}: observation value {i} is {float(obs[i]):.4g}, "
                                                        f"outside [{float(low[i]):.4g}, {float(high[i]):.4g}]")
        action, reset = self._step(torch.from_numpy(obs), start or new)
        if action is None:
            return self._reject("non_finite_output", sender, f"seq {seq}: the policy's output is not finite, "
                                                             "even from a fresh state; the next request starts afresh")
        if new:
            if self.session is not None:
                self.seen.append(self.session)
            self.session, self.owner = session, sender
        reply = pack(self.key, KIND_REPLY, STATE_RESET if reset else 0, session, seq, action)
        self.last, self.last_seen = (seq, bytes(data), reply), now
        self.answered += 1
        return reply

    def _step(self, obs: torch.Tensor, start: bool) -> tuple[list[float] | None, bool]:
        """(action, reset): step the policy; a non-finite action or next state restarts the state at
        this step (counted in `state_resets`, reset True). (None, True) if even that is not finite: the
        state is dropped and the session's next request starts from a fresh one."""
        out = self._forward(obs, start)
        if out is not None:
            return out, False
        self.state_resets += 1
        log.warning("the policy's state or action would be non-finite; restarting the state at this step")
        out = None if start else self._forward(obs, True)
        if out is None:
            self.state = None  # the session's next request starts from a fresh state
        return out, True

    def _forward(self, obs: torch.Tensor, start: bool) -> list[float] | None:
        start = start or self.state is None
        td = TensorDict({OBSERVATION: obs, IS_INIT: torch.tensor([start])}, [])
        if not start:
            td.update(self.state)
        with torch.no_grad():
            out = self.actor(td)
        state, action = out.get(NEXT), out.get(ACTION)
        # one sum per tensor: NaN or inf anywhere (or a sum that overflows) makes it non-finite
        if not all(math.isfinite(float(v.sum())) for v in (action, *state.values(include_nested=True, leaves_only=True))
                   if v.is_floating_point()):
            return None
        self.state = state.clone()
        return action.tolist()

    def serve(self, max_requests: int | None = None, idle_timeout_s: float | None = None) -> None:
        """Answer datagrams until `max_requests` of them, `idle_timeout_s` (s) without one, or `stop()`."""
        last_seen = time.monotonic()
        while not self.stopped and (max_requests is None or self.requests < max_requests):
            try:
                data, sender = self.sock.recvfrom(DATAGRAM_SIZE + 1)  # one byte more: a long datagram shows
            except TimeoutError:
                if idle_timeout_s is not None and time.monotonic() - last_seen > idle_timeout_s:
                    log.info("no datagram for %g s; stopping", idle_timeout_s)
                    break
                continue
            except OSError:  # closed from another thread
                break
            last_seen = time.monotonic()
            self.requests += 1
            reply = self.handle(data, sender)
            if reply is not None:
                self.sock.sendto(reply, sender)

    def summary(self) -> str:
        """One line: requests, answered, retries, state resets and every rejection reason's count."""
        return (f"answered {self.answered} of {self.requests} datagrams ({self.retries} retries from the cache, "
                f"{self.state_resets} state resets); rejected " + ", ".join(f"{k} {v}" for k, v in self.rejected.items()))

    def stop(self) -> None:
        """Make `serve` return within POLL_S seconds (from another thread)."""
        self.stopped = True

    def close(self) -> None:
        self.sock.close()


def _addr(sender) -> str:
    return f"{sender[0]}:{sender[1]}" if isinstance(sender, tuple) else str(sender)


# ---------------------------------------------------------------- the control PC's side


class PolicyClient:
    """The control PC's side: `step(obs [16], episode_start) -> action [16]` (float32 numpy).

    Each episode start opens a new session (a random 64-bit id); sequence numbers count up from 1
    within it. `rtt_s` collects the round trip (s) of every valid reply, also one that arrives after
    its deadline (seen while waiting for a later one); `invalid` counts replies that fail the checks
    (size, format, tag, session).
    """

    def __init__(self, host: str, port: int, key: bytes | None, timeout_s: float = 1.0, retries: int = 2):
        self.address = (host, int(port))
        self.key = key
        self.timeout_s, self.retries = float(timeout_s), int(retries)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.session, self.seq = secrets.randbits(64), 0
        self.sent: dict[int, float] = {}  # seq -> monotonic send time (s), the requests not yet answered
        self.rtt_s: list[float] = []
        self.invalid = 0

    def request(self, obs, episode_start: bool = False) -> bytes:
        """The next request datagram (opens a new session at an episode start)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        if obs.shape != (OBS_DIM,):
            raise ValueError(f"observation must have {OBS_DIM} values, got {obs.shape[0]}")
        if episode_start:
            self.session, self.seq = secrets.randbits(64), 0
            self.sent.clear()
        self.seq += 1
        return pack(self.key, KIND_REQUEST, EPISODE_START if episode_start else 0, self.session, self.seq, obs.tolist())

    def exchange(self, request: bytes, deadline_s: float) -> np.ndarray | None:
        """Send `request` and wait up to `deadline_s` (s) for its reply: the action, or None if late."""
        seq = self.seq
        self.sent[seq] = time.monotonic()
        self.sock.sendto(request, self.address)
        end = self.sent[seq] + deadline_s
        while (left := end - time.monotonic()) > 0:
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(DATAGRAM_SIZE + 1)
            except TimeoutError:
                break
            now = time.monotonic()
            reason, fields = unpack(self.key, data, KIND_REPLY)
            if fields is None or fields[1] != self.session or fields[2] not in self.sent:
                self.invalid += fields is None or fields[1] != self.session
                continue  # forged, another session's, or a duplicate
            self.rtt_s.append(now - self.sent.pop(fields[2]))
            if fields[2] == seq:
                return np.array(fields[3], dtype=np.float32)
            # else: the late reply to an earlier request, measured; keep waiting for this one
        if len(self.sent) > 64:  # forget requests whose replies never came
            for s in sorted(self.sent)[:-64]:
                del self.sent[s]
        return None

    def step(self, obs, episode_start: bool = False) -> np.ndarray:
        """Send one observation (rad, N*m) and wait for its action; resend on a lost datagram."""
        request = self.request(obs, episode_start)
        for _ in range(self.retries + 1):
            action = self.exchange(request, self.timeout_s)
            if action is not None:
                return action
        raise TimeoutError(f"no reply from {self.address[0]}:{self.address[1]} to seq {self.seq} after "
                           f"{self.retries + 1} tries of {self.timeout_s:g} s "
                           "(server down, or the request rejected: see its log)")

    def close(self) -> None:
        self.sock.close()


def latency_stats(rtt_s: Sequence[float]) -> dict:
    """Round trip p50 / p99 / max (ms) of `rtt_s` (s); None values without samples."""
    if not len(rtt_s):
        return {"rtt_p50_ms": None, "rtt_p99_ms": None, "rtt_max_ms": None}
    ms = 1e3 * np.asarray(rtt_s, dtype=np.float64)
    return {"rtt_p50_ms": float(np.percentile(ms, 50)), "rtt_p99_ms": float(np.percentile(ms, 99)),
            "rtt_max_ms": float(ms.max())}

