"""The learning server: a trained policy answering the control PC over UDP, one datagram per period.

    python -m ssm_imitation.serve RUN_FOLDER [--host 127.0.0.1] [--port 0] [--lpf-tau S [--period S]]
                                  [--max-requests N] [--idle-timeout S]
    python -m ssm_imitation.serve RUN_FOLDER --export OUT.pt2 [--batch B]    (console script: ssm-imitation-serve)

In the paper the control PC (2 ms bilateral loop) and the learning server exchange data over UDP
every 100 ms. The server loads the encoder with `ssm_imitation.load_policy` (step mode, eval),
carries its recurrent state from one datagram to the next and resets it at an episode start.
It prints `serving <run> on HOST:PORT` (the bound port, useful with --port 0) and runs until
--max-requests datagrams, --idle-timeout seconds without one, or Ctrl-C.

Protocol (all little-endian, one datagram each way per control period):

    request  69 bytes  uint32 seq | uint8 flags | float32 observation[16]
    reply    68 bytes  uint32 seq | float32 action[16]

- observation: follower angles of the 8 axes (rad), then their torques (N*m), the model's input;
  action: leader angles (rad) then torques (N*m), the reference the controller tracks.
- flags bit 0 = episode start: the state (and the low-pass filter) restarts at this step. Other
  bits must be 0. The first request the server sees starts an episode whatever its flags.
- seq must increase within an episode. A repeat of the last seq is answered again with the same
  reply without stepping the policy (the client's retry after a lost reply); an older seq is stale.
- A malformed request (wrong size, unknown flag bits, NaN/inf, stale seq) gets no reply: it is
  counted in `PolicyServer.rejected` (by reason) and logged with the reason and the sender; the
  state is untouched and the server keeps answering.
- One control PC at a time: the state is the server's, whoever sends.

With --export the server is not started: the encoder's step is written as a `torch.export`
program (`ssm_imitation.policy.export`), for a control PC that runs the policy itself with torch
only, plus OUT.json (state shapes, control period).

With --lpf-tau the action passes the first-order low-pass filter of `ssm_imitation.policy.lpf` (time constant
S s, discretised at --period s; default the run's `evaluate.control_period` or task period).
`PolicyClient(host, port).step(obs, episode_start)` is the matching client.
"""

from __future__ import annotations

import argparse
import logging
import math
import socket
import struct
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from ssm_imitation import load_policy
from ssm_imitation.keys import ACTION, IS_INIT, NEXT, OBSERVATION
from ssm_imitation.policy import execution_period, make_policy

log = logging.getLogger(__name__)

OBS_DIM = ACT_DIM = 16
REQUEST = struct.Struct(f"<IB{OBS_DIM}f")  # seq, flags, observation
REPLY = struct.Struct(f"<I{ACT_DIM}f")  # seq, action
EPISODE_START = 0x01  # flags bit 0
POLL_S = 0.1  # socket timeout of the serve loop (s): how often it checks stop conditions


class PolicyServer:
    """A step-mode policy behind a UDP socket (bound at construction; `port` 0 = any free port).

    `actor` is the executed policy (`ssm_imitation.policy.make_policy`): it reads OBSERVATION [16],
    IS_INIT [1] and its state keys and writes ACTION [16] and (NEXT, state).
    """

    def __init__(self, actor, host: str = "127.0.0.1", port: int = 0):
        self.actor = actor
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.settimeout(POLL_S)
        self.address = self.sock.getsockname()
        self.state: TensorDict | None = None  # the (NEXT, ...) keys of the last step; None = no episode yet
        self.last: tuple[int, bytes] | None = None  # (seq, reply) of the last step
        self.requests, self.answered, self.rejected = 0, 0, Counter()
        self.stopped = False

    def handle(self, data: bytes, sender: str = "?") -> bytes | None:
        """The reply to one request, or None for a malformed one (counted in `rejected`, logged)."""
        def reject(reason: str, message: str) -> None:
            self.rejected[reason] += 1
            log.warning("rejected request from %s (%s): %s", sender, reason, message)

        if len(data) != REQUEST.size:
            return reject("size", f"{len(data)} bytes, a request has {REQUEST.size}")
        seq, flags, *obs = REQUEST.unpack(data)
        if flags & ~EPISODE_START:
            return reject("flags", f"unknown flag bits 0x{flags:02x} (only bit 0, episode start, is defined)")
        obs = torch.tensor(obs, dtype=torch.float32)
        if not torch.isfinite(obs).all():
            bad = (~torch.isfinite(obs)).nonzero().flatten().tolist()
            return reject("non_finite", f"seq {seq}: observation values {bad} are NaN or inf")
        start = bool(flags & EPISODE_START) or self.state is None
        if not start and self.last is not None and seq <= self.last[0]:
            if seq == self.last[0]:
                return self.last[1]  # a retry: same reply, the policy is not stepped twice
            return reject("stale", f"seq {seq} is older than the last answered {self.last[0]}")
        td = TensorDict({OBSERVATION: obs, IS_INIT: torch.tensor([start])}, [])
        if not start:
            td.update(self.state)
        with torch.no_grad():
            out = self.actor(td)
        self.state = out.get(NEXT).clone()
        reply = REPLY.pack(seq, *out.get(ACTION).tolist())
        self.last = (seq, reply)
        self.answered += 1
        return reply

    def serve(self, max_requests: int | None = None, idle_timeout_s: float | None = None) -> None:
        """Answer requests until `max_requests` datagrams, `idle_timeout_s` (s) without one, or `stop()`."""
        last_seen = time.monotonic()
        while not self.stopped and (max_requests is None or self.requests < max_requests):
            try:
                data, sender = self.sock.recvfrom(REQUEST.size + 1)  # one byte more: a long datagram shows
            except TimeoutError:
                if idle_timeout_s is not None and time.monotonic() - last_seen > idle_timeout_s:
                    log.info("no request for %g s; stopping", idle_timeout_s)
                    break
                continue
            last_seen = time.monotonic()
            self.requests += 1
            reply = self.handle(data, f"{sender[0]}:{sender[1]}")
            if reply is not None:
                self.sock.sendto(reply, sender)

    def stop(self) -> None:
        """Make `serve` return within POLL_S seconds (from another thread)."""
        self.stopped = True

    def close(self) -> None:
        self.sock.close()


class PolicyClient:
    """The control PC's side: `step(obs [16], episode_start) -> action [16]` (float32 numpy)."""

    def __init__(self, host: str, port: int, timeout_s: float = 1.0, retries: int = 2):
        self.address = (host, int(port))
        self.timeout_s, self.retries = float(timeout_s), int(retries)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(self.timeout_s)
        self.seq = 0

    def step(self, obs, episode_start: bool = False) -> np.ndarray:
        """Send one observation (rad, N*m) and wait for its action; resend on a lost datagram."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        if obs.shape != (OBS_DIM,):
            raise ValueError(f"observation must have {OBS_DIM} values, got {obs.shape[0]}")
        self.seq += 1
        request = REQUEST.pack(self.seq, EPISODE_START if episode_start else 0, *obs.tolist())
        for _ in range(self.retries + 1):
            self.sock.sendto(request, self.address)
            deadline = time.monotonic() + self.timeout_s
            while (left := deadline - time.monotonic()) > 0:
                self.sock.settimeout(left)
                try:
                    data = self.sock.recv(REPLY.size + 1)
                except TimeoutError:
                    break
                if len(data) == REPLY.size and REPLY.unpack_from(data)[0] == self.seq:
                    return np.array(REPLY.unpack(data)[1:], dtype=np.float32)
                # else: a late reply to an earlier request; keep waiting for this one
        raise TimeoutError(f"no reply from {self.address[0]}:{self.address[1]} to seq {self.seq} after "
                           f"{self.retries + 1} tries of {self.timeout_s:g} s "
                           "(server down, or the request rejected: see its log)")

    def close(self) -> None:
        self.sock.close()


def run_period(run: str | Path) -> float | None:
    """The execution period (s) recorded in a run's config (`policy.execution_period` of its task
    period and evaluate.control_period); None if the run records no task period."""
    from ssm_imitation.train.checkpoint import read_checkpoint

    _, config, _ = read_checkpoint(run)
    task_period = (config.get("task") or {}).get("control_period")
    if task_period is None:
        return None
    return execution_period(task_period, (config.get("evaluate") or {}).get("control_period"))


def make_server(run: str | Path, host: str = "127.0.0.1", port: int = 0, lpf_tau: float | None = None,
                period_s: float | None = None) -> PolicyServer:
    """A server for the policy of a run folder or checkpoint, low-pass filtered if `lpf_tau` (s)."""
    encoder = load_policy(run)
    if lpf_tau is not None:
        period_s = run_period(run) if period_s is None else period_s
        if period_s is None:
            raise ValueError(f"--lpf-tau needs --period: {run} records no control period")
    return PolicyServer(make_policy(encoder, lpf_tau, period_s), host, port)


def _number(kind, low, text: str, *, strict: bool = True):
    """argparse type: a finite `kind` > low (>= low if not `strict`)."""
    try:
        v = kind(text)
    except ValueError:
        v = None
    if v is None or not math.isfinite(v) or not (v > low if strict else v >= low):
        raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'} "
                                         f"{'>' if strict else '>='} {low}")
    return v


def _port(text: str) -> int:
    v = _number(int, 0, text, strict=False)
    if v > 65535:
        raise argparse.ArgumentTypeError(f"{text!r} is not a UDP port (0-65535)")
    return v


def export(run: str | Path, out: str | Path, batch: int = 1) -> Path:
    """Write the run's step program to `out` (.pt2) and its `program_info` to `out` with .json."""
    from ssm_imitation.data.atomic import atomic_path, atomic_write_json
    from ssm_imitation.policy.export import export_step, program_info

    encoder = load_policy(run)
    program = export_step(encoder, batch)
    out = Path(out)
    with atomic_path(out) as tmp:
        torch.export.save(program, tmp)
    atomic_write_json(out.with_suffix(".json"), program_info(encoder, batch, run_period(run)))
    return out


def main(argv: list[str] | None = None) -> None:
    """The command line. Bad arguments: usage and exit code 2 (argparse); a run folder that cannot be
    served: one line and exit code 1; Ctrl-C while loading: exit code 130, while serving: a clean stop."""
    p = argparse.ArgumentParser(prog="python -m ssm_imitation.serve", description=__doc__.split("\n")[0])
    p.add_argument("run", help="run folder (or its model.safetensors)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind")
    p.add_argument("--port", type=_port, default=0, help="UDP port; 0 = any free port (printed)")
    p.add_argument("--lpf-tau", type=lambda t: _number(float, 0, t), default=None,
                   help="low-pass time constant on the action (s); off if unset")
    p.add_argument("--period", type=lambda t: _number(float, 0, t), default=None,
                   help="control period for the filter (s); default the run's")
    p.add_argument("--max-requests", type=lambda t: _number(int, 0, t), default=None, help="stop after N datagrams")
    p.add_argument("--idle-timeout", type=lambda t: _number(float, 0, t), default=None,
                   help="stop after S s without a datagram")
    p.add_argument("--export", metavar="OUT.pt2", default=None,
                   help="do not serve: write the policy's step as a torch.export program (and OUT.json)")
    p.add_argument("--batch", type=lambda t: _number(int, 0, t), default=1,
                   help="with --export: the program's batch size")
    args = p.parse_args(argv)
    if args.period is not None and args.lpf_tau is None:
        p.error("--period is the low-pass filter's period: it needs --lpf-tau")
    if args.export:
        try:
            print(export(args.run, args.export, args.batch))
        except ValueError as e:  # CheckpointError is a ValueError
            raise SystemExit(f"error: {e}") from None
        return
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    try:
        server = make_server(args.run, args.host, args.port, args.lpf_tau, args.period)
    except KeyboardInterrupt:
        print("interrupted before serving", file=sys.stderr)
        raise SystemExit(130) from None
    except (ValueError, OSError) as e:  # CheckpointError is a ValueError; OSError: the address cannot be bound
        raise SystemExit(f"error: {e}") from None
    try:
        print(f"serving {args.run} on {server.address[0]}:{server.address[1]}", flush=True)
        server.serve(args.max_requests, args.idle_timeout)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        timed = server.actor
        log.info("answered %d of %d requests, rejected %s; policy %.3f ms per step", server.answered,
                 server.requests, dict(server.rejected) or "none", 1e3 * timed.seconds / max(timed.calls, 1))


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:  # before main (imports)
        raise SystemExit(130) from None
