"""The control-PC link: signed UDP datagrams between a control PC and a served policy.

One request per control period carries the follower's observation; the reply carries the leader
reference the controller tracks. All little-endian, 116 bytes each way:

    offset  size  field
    0       4     magic  b"SSMI"
    4       1     version  3
    5       1     kind  1 = request, 2 = reply
    6       1     flags  request: bit 0 = episode start; reply: bit 1 = the server reset its state
                         here, bit 2 = the reference was held to the robot's envelope
    7       1     reserved  0
    8       8     session  uint64: the episode's start time, microseconds since the Unix epoch (UTC),
                           chosen by the control PC at each episode start, increasing from one to the next
    16      4     seq  uint32, strictly increasing within a session
    20      64    float32[16]  request: observation (follower angles rad, torques N*m);
                               reply: action (leader angles rad, torques N*m)
    84      32    tag  HMAC-SHA256(key, bytes 0-83); all zeros on an insecure (loopback-only) link

`PolicyServer` answers one session at a time and never steps its policy on a datagram it rejects
(each rejection is counted by reason, `REJECT_REASONS`); `PolicyClient` is the control PC's side
with a per-request deadline. The key is 32 random bytes stored as 64 hex digits in a file only its
owner may read (`make_key_file`, `read_key_file`).

Replay protection that survives a restart: a new session must start after every session the key
has opened (the high-water mark, kept in `session_mark_file(key_file)` beside the key and written
atomically at each new session) and within CLOCK_BOUND_S of the server's clock, so a recorded
session is refused after any number of newer sessions and after a restart, and one older than the
bound even where the mark was lost. A session is held against other senders for
`session_timeout_s` after its last *new* step: resending an old datagram (a retry, or a replay
from the owner's address) answers from the cache but holds nothing, so a replayer cannot keep the
real control PC out. Every reply is held to the robot's joint ranges and servo torque limits
(`robot.limits.reference_envelope`, whatever the policy's own bounds): each held reply is
counted (`held`), logged and flagged (reply bit 2).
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
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from ssm_imitation.files import atomic_write_text, tmp_sibling
from ssm_imitation.keys import ACTION, IS_INIT, NEXT, OBSERVATION, POS, SIGNALS, TORQUE, VEL

log = logging.getLogger(__name__)

OBS_DIM = ACT_DIM = 16
MAGIC, VERSION = b"SSMI", 3
KIND_REQUEST, KIND_REPLY = 1, 2
EPISODE_START = 0x01  # request flags bit 0
STATE_RESET = 0x02  # reply flags bit 1: the state would have become non-finite and restarted at this step
HELD = 0x04  # reply flags bit 2: the policy's reference left the robot's envelope and was held to it
MAX_SEQ = 2**32 - 1  # the last sequence number of a session (uint32)
HEADER = struct.Struct("<4sBBBBQI")  # magic, version, kind, flags, reserved, session, seq
BODY = struct.Struct(f"<{OBS_DIM}f")
TAG_SIZE = hashlib.sha256().digest_size  # 32
DATAGRAM_SIZE = HEADER.size + BODY.size + TAG_SIZE  # 116 bytes, requests and replies
SIGNED_SIZE = HEADER.size + BODY.size
NO_TAG = bytes(TAG_SIZE)
KEY_BYTES = 32
POLL_S = 0.1  # socket timeout of the serve loop (s): how often it checks stop conditions
SESSION_TIMEOUT_S = 2.0  # a session without a new step this long (s) may be taken over by another sender
CLOCK_BOUND_S = 30.0  # s, |a new session's start time - the server's clock| accepted
MARK_SUFFIX = ".sessions"  # beside the key file: the newest session start its key opened (us)
VELOCITY_LIMIT = 20.0  # rad/s, |follower velocity| accepted when the observation carries velocities
LOG_BURST, LOG_EVERY_S = 10, 1.0  # per reason: log the first LOG_BURST rejections, then one line per LOG_EVERY_S

# Why a datagram got no reply, cheapest check first (the server's `rejected` counts every one).
REJECT_REASONS = ("size", "format", "signature", "flags", "busy", "session", "replay", "clock", "stale",
                  "repeat_mismatch", "non_finite", "envelope", "non_finite_output")


class LinkError(ValueError):
    """A key file, address or server setting that the link cannot run with (one line)."""


# ---------------------------------------------------------------- keys


def make_key_file(path: str | os.PathLike) -> Path:
    """Create a new key file (64 hex digits, mode 0600) at `path`; an existing file is never replaced.

    Written to a temporary sibling created with owner-only permissions, flushed, then linked into
    place (`os.link` fails if `path` exists), so no reader sees a partial or other-readable key."""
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


def session_mark_file(key_file: str | os.PathLike) -> Path:
    """Where a server keeps the high-water mark of the sessions of `key_file`'s key: beside it."""
    return Path(f"{key_file}{MARK_SUFFIX}")


def read_session_mark(path: str | os.PathLike | None) -> int:
    """The newest session start (us since the epoch) recorded at `path`; 0 without a file."""
    if path is None or not Path(path).exists():
        return 0
    try:
        text = Path(path).read_text().strip()
    except OSError as e:
        raise LinkError(f"cannot read session mark file {path}: {e.strerror or e}") from None
    if not text.isdigit() or int(text) > 2**64 - 1:
        raise LinkError(f"session mark file {path} does not hold one integer (the newest session start, us); "
                        "remove it only if no recording of this key's sessions can exist")
    return int(text)


def session_start(after: int = 0) -> int:
    """A new session id: now in microseconds since the Unix epoch, and more than `after`."""
    return max(time.time_ns() // 1000, int(after) + 1)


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
    """(low, high) [8 * len(obs_signals)] of a physically possible follower observation: angles and
    torques within the envelope of a recorded demonstration (`data.schema.signal_envelope`: each
    joint range widened by 0.1 rad, 1.5 x each servo limit), velocities within VELOCITY_LIMIT (rad/s)."""
    from ssm_imitation.data.schema import signal_envelope

    unknown = [s for s in obs_signals if s not in SIGNALS]
    if unknown:
        raise LinkError(f"unknown observation signals {unknown}; known {SIGNALS}")
    bounds = [signal_envelope(s)[:2] if s != VEL else (np.full(8, -VELOCITY_LIMIT), np.full(8, VELOCITY_LIMIT))
              for s in obs_signals]
    return (np.concatenate([np.asarray(b[0]) for b in bounds]).astype(np.float32),
            np.concatenate([np.asarray(b[1]) for b in bounds]).astype(np.float32))


def reply_envelope() -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 [16] a served reference is held to: the robot's envelope
    (`robot.limits.reference_envelope`: joint ranges rad, servo torque limits N*m), each bound
    rounded inwards to float32, so a held reply is inside the robot's own (float64) limits."""
    from ssm_imitation.robot.limits import reference_envelope

    low, high = reference_envelope()
    low32, high32 = low.astype(np.float32), high.astype(np.float32)
    low32 = np.where(low32 < low, np.nextafter(low32, np.float32(np.inf)), low32)
    high32 = np.where(high32 > high, np.nextafter(high32, np.float32(-np.inf)), high32)
    return low32, high32


# ---------------------------------------------------------------- the server


class PolicyServer:
    """A step-mode policy behind a UDP socket (bound at construction; `port` 0 = any free port).

    `actor` is the executed policy (`ssm_imitation.policy.make_policy`): it reads OBSERVATION [16],
    IS_INIT [1] and its state keys and writes ACTION [16] and (NEXT, state). `key` (32 bytes) signs
    and verifies every datagram; `key=None` is an insecure link, bound only to a loopback address.
    `envelope` (low, high) [16] bounds an accepted observation (None: finite values only); every
    reply is held to `reply_envelope()`. `mark_file` (`session_mark_file` of the key file) keeps
    the newest session start across restarts (None: in this process only, for a key that lives
    no longer than the server); `clock_bound_s` (s) bounds a new session's start time against
    this machine's clock (keep the control PC's clock synchronised, e.g. NTP).

    Counters: `requests` (datagrams received), `answered` (policy steps replied), `retries`
    (a repeated request answered from the cache), `state_resets`, `held` (replies held to the
    envelope), `rejected` (reason -> count, every reason of REJECT_REASONS present).
    """

    def __init__(self, actor, key: bytes | None, host: str = "127.0.0.1", port: int = 0,
                 envelope: tuple[np.ndarray, np.ndarray] | None = None, session_timeout_s: float = SESSION_TIMEOUT_S,
                 mark_file: str | os.PathLike | None = None, clock_bound_s: float = CLOCK_BOUND_S):
        if key is None and not is_loopback(host):
            raise LinkError(f"an insecure (unsigned) server binds only a loopback address, not {host!r}")
        if key is not None and len(key) != KEY_BYTES:
            raise LinkError(f"the key must be {KEY_BYTES} bytes, got {len(key)}")
        self.actor, self.key = actor, key
        self.envelope = None if envelope is None else tuple(np.asarray(b, dtype=np.float32) for b in envelope)
        self.bounds = reply_envelope()
        self.session_timeout_s, self.clock_bound_s = float(session_timeout_s), float(clock_bound_s)
        self.mark_file = None if mark_file is None else Path(mark_file)
        self.mark = read_session_mark(self.mark_file)  # the newest session start opened with this key (us)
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
        self.last_seen = 0.0  # monotonic time (s) of the session's last new step: what holds it
        self.last: tuple[int, bytes, bytes] | None = None  # (seq, request, reply) of the last step
        self.requests, self.answered, self.retries, self.state_resets, self.held = 0, 0, 0, 0, 0
        self.rejected = Counter(dict.fromkeys(REJECT_REASONS, 0))
        self._log_state: dict[str, list] = {}  # reason -> [logged, suppressed, last log time]
        self.stopped = False

    def _log(self, what: str, line: str) -> None:
        """Log `line` under `what` (a reason): the first LOG_BURST, then once per LOG_EVERY_S."""
        state = self._log_state.setdefault(what, [0, 0, 0.0])
        now = time.monotonic()
        if state[0] < LOG_BURST or now - state[2] >= LOG_EVERY_S:
            more = f" (+{state[1]} more since the last line)" if state[1] else ""
            log.warning("%s%s", line, more)
            state[0], state[1], state[2] = state[0] + 1, 0, now
        else:
            state[1] += 1

    def _reject(self, reason: str, sender, message: str) -> None:
        """Count a rejection and log it (rate-limited per reason)."""
        self.rejected[reason] += 1
        self._log(reason, f"rejected datagram from {_addr(sender)} ({reason}): {message}")

    def _fresh(self, session: int) -> tuple[str, str] | None:
        """(reason, message) why an episode start of `session` is not a new session: it does not
        start after the newest session of this key (a replay), or not within `clock_bound_s` of
        this server's clock; None if it is one."""
        if session <= self.mark:
            return "replay", (f"session {session} does not start after the newest one this key opened "
                              f"({self.mark}); a session is never reused")
        skew = session / 1e6 - time.time()
        if abs(skew) > self.clock_bound_s:
            return "clock", (f"session {session} starts {skew:+.1f} s from this server's clock (bound "
                             f"{self.clock_bound_s:g} s); synchronise the control PC's clock (NTP)")
        return None

    def _record(self, session: int) -> str | None:
        """Make `session` the newest of this key's sessions, in `mark_file` too (atomically, before
        its first reply); a message if that cannot be written (the session is then not opened)."""
        if self.mark_file is not None:
            try:
                atomic_write_text(self.mark_file, f"{max(session, read_session_mark(self.mark_file))}\n")
            except (OSError, LinkError) as e:
                return f"session {session} not opened: cannot record it in {self.mark_file} ({e})"
        self.mark = session
        return None

    def handle(self, data: bytes, sender=("?", 0)) -> bytes | None:
        """The reply to one datagram, or None (a rejection: counted in `rejected`, the state untouched)."""
        reason, fields = unpack(self.key, data, KIND_REQUEST)
        if fields is None:
            return self._reject(reason, sender, {"size": f"{len(data)} bytes, a datagram has {DATAGRAM_SIZE}",
                                                 "format": f"not a version-{VERSION} request (magic, version, kind, reserved)",
                                                 "signature": "the HMAC tag does not verify"}[reason])
        flags, session, seq, values = fields
        if flags & ~EPISODE_START:
            return self._reject("flags", sender, f"unknown flag bits 0x{flags:02x} (only bit 0, episode start)")
        start = bool(flags & EPISODE_START)
        now = time.monotonic()
        if self.owner is not None and sender != self.owner and now - self.last_seen < self.session_timeout_s:
            return self._reject("busy", sender, f"session {self.session} of {_addr(self.owner)} is active (taken "
                                                f"over after {self.session_timeout_s:g} s without a new step)")
        new = session != self.session
        if new:
            if not start:
                return self._reject("session", sender, f"session {session} is not open (no episode start)")
            if (why := self._fresh(session)) is not None:
                return self._reject(why[0], sender, why[1])
        elif seq <= self.last[0]:
            if seq == self.last[0]:
                if data == self.last[1]:
                    self.retries += 1  # holds nothing: a replayer resending it cannot keep the session
                    return self.last[2]  # the client's retry: the same reply, the policy is not stepped twice
                return self._reject("repeat_mismatch", sender, f"seq {seq} repeated with another payload")
            return self._reject("stale", sender, f"seq {seq} is not after the last {self.last[0]}")
        elif start:
            return self._reject("session", sender, f"episode start inside session {session}: "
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
        if new and (failed := self._record(session)) is not None:
            return self._reject("session", sender, failed)
        action, reset = self._step(torch.from_numpy(obs), start or new)
        if action is None:
            return self._reject("non_finite_output", sender, f"seq {seq}: the policy's output is not finite, "
                                                             "even from a fresh state; the next request starts afresh")
        if new:
            self.session, self.owner = session, sender
        action, held = self._hold(np.asarray(action, dtype=np.float32), seq)
        reply = pack(self.key, KIND_REPLY, (STATE_RESET if reset else 0) | (HELD if held else 0), session, seq, action)
        self.last, self.last_seen = (seq, bytes(data), reply), now
        self.answered += 1
        return reply

    def _hold(self, action: np.ndarray, seq: int) -> tuple[list[float], bool]:
        """(reference within `bounds`, whether it had to be held): counted in `held` and logged."""
        low, high = self.bounds
        held = np.clip(action, low, high)
        if np.array_equal(held, action):
            return action.tolist(), False
        self.held += 1
        i = int(np.flatnonzero(held != action)[0])
        self._log("held", f"seq {seq}: reference value {i} was {float(action[i]):.4g}, held to "
                          f"[{float(low[i]):.4g}, {float(high[i]):.4g}] (the robot's envelope)")
        return held.tolist(), True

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
                f"{self.state_resets} state resets, {self.held} held to the robot's envelope); rejected "
                + ", ".join(f"{k} {v}" for k, v in self.rejected.items()))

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

    Each episode start opens a new session (`session_start`: its start time in us, after the last
    one); sequence numbers count up from 1 within it, and a session that used all 2**32 - 1 of
    them continues as a new one (an episode start: the policy's state restarts there). `rtt_s`
    collects the round trip (s) of every valid reply, also one that arrives after its deadline
    (seen while waiting for a later one); `invalid` counts replies that fail the checks (size,
    format, tag, session); `held` the replies returned that the server held to the robot's envelope.
    """

    def __init__(self, host: str, port: int, key: bytes | None, timeout_s: float = 1.0, retries: int = 2):
        self.address = (host, int(port))
        self.key = key
        self.timeout_s, self.retries = float(timeout_s), int(retries)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.session, self.seq = 0, 0  # no session before the first episode start
        self.sent: dict[int, float] = {}  # seq -> monotonic send time (s), the requests not yet answered
        self.rtt_s: list[float] = []
        self.invalid = self.held = 0

    def request(self, obs, episode_start: bool = False) -> bytes:
        """The next request datagram (opens a new session at an episode start)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        if obs.shape != (OBS_DIM,):
            raise ValueError(f"observation must have {OBS_DIM} values, got {obs.shape[0]}")
        if self.seq >= MAX_SEQ and not episode_start:
            log.warning("session %d used all %d sequence numbers; continuing as a new session (the policy's "
                        "state restarts)", self.session, MAX_SEQ)
            episode_start = True
        if episode_start:
            self.session, self.seq = session_start(self.session), 0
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
                self.held += bool(fields[0] & HELD)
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

