"""The learning server: a trained policy answering the control PC over UDP, one datagram per period.

    python -m ssm_imitation.serve --make-key KEY_FILE                 (a new key, mode 0600)
    python -m ssm_imitation.serve RUN_FOLDER (--key-file KEY_FILE | --insecure) [--host 127.0.0.1] [--port 0]
                                  [--lpf-tau S [--period S]] [--max-requests N] [--idle-timeout S]
                                  [--session-timeout S] [--threads 1]
    python -m ssm_imitation.serve RUN_FOLDER --export OUT.pt2 [--batch B]    (console script: ssm-imitation-serve)

In the paper the control PC (2 ms bilateral loop) and the learning server exchange data over UDP
every 100 ms. The server loads the encoder with `ssm_imitation.load_policy` (step mode, eval),
carries its recurrent state from one datagram to the next and resets it at an episode start.
It prints `serving <run> on HOST:PORT` (the bound port, useful with --port 0) and runs until
--max-requests datagrams, --idle-timeout seconds without one, or Ctrl-C; on exit it logs every
rejection reason's count.

The wire format, the signing and the session rules are `ssm_imitation.policy.udp_link` (docs/link.md): 116-byte datagrams each way, HMAC-SHA256 with the key of --key-file, a
session id per episode (its start time) and strictly increasing sequence numbers, one session at a
time, an observation outside the robot's physical envelope rejected without stepping, and every
reply held to the robot's joint ranges and torque limits. The newest session start of the key is
kept in KEY_FILE.sessions, so a recorded session is refused after a restart too. --insecure
(unsigned datagrams) binds only a loopback address.

With --export the server is not started: the encoder's step is written as a `torch.export`
program (`ssm_imitation.policy.export`), for a control PC that runs the policy itself with torch
only, plus OUT.json (state shapes, control period).

With --lpf-tau the action passes the first-order low-pass filter of `ssm_imitation.policy.lpf` (time constant
S s, discretised at --period s; default the run's `evaluate.control_period` or task period).
`PolicyClient(host, port, key).step(obs, episode_start)` is the matching client.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
from pathlib import Path

import torch

from ssm_imitation.policy.checkpoint import load_policy
from ssm_imitation.keys import POS, TORQUE
from ssm_imitation.policy import execution_period, make_policy
from ssm_imitation.policy.udp_link import (
    DATAGRAM_SIZE,
    EPISODE_START,
    SESSION_TIMEOUT_S,
    LinkError,
    PolicyClient,
    PolicyServer,
    make_key_file,
    observation_envelope,
    pack,
    read_key_file,
    session_mark_file,
)

log = logging.getLogger(__name__)

__all__ = ["DATAGRAM_SIZE", "EPISODE_START", "PolicyClient", "PolicyServer", "make_server", "pack", "main"]


def run_config(run: str | Path) -> dict:
    """The resolved config a run folder or checkpoint records (one checkpoint read)."""
    from ssm_imitation.policy.checkpoint import read_checkpoint

    return read_checkpoint(run)[1]


def run_period(config: dict) -> float | None:
    """The execution period (s) a run's config records (`policy.execution_period` of its task
    period and evaluate.control_period); None if it records no task period."""
    task_period = (config.get("task") or {}).get("control_period")
    if task_period is None:
        return None
    return execution_period(task_period, (config.get("evaluate") or {}).get("control_period"))


def run_obs_signals(config: dict) -> list[str]:
    """The follower signals of a run's observation (`collect.obs_signals`; default pos, torque)."""
    return list((config.get("collect") or {}).get("obs_signals") or (POS, TORQUE))


def make_server(run: str | Path, key: bytes | None, host: str = "127.0.0.1", port: int = 0,
                lpf_tau: float | None = None, period_s: float | None = None, *, envelope: bool = True,
                session_timeout_s: float = SESSION_TIMEOUT_S, mark_file: str | Path | None = None) -> PolicyServer:
    """A server for the policy of a run folder or checkpoint, low-pass filtered if `lpf_tau` (s).

    `key` (32 bytes, `read_key_file`) signs the link; None = insecure, loopback only. `envelope`
    rejects observations outside the robot's physical envelope (`policy.link.observation_envelope`).
    `mark_file` keeps the key's newest session start across restarts (`session_mark_file`)."""
    encoder = load_policy(run)
    if int(encoder.obs_dim) != 16 or int(encoder.act_dim) != 16:
        raise LinkError(f"{run}: the link carries 16 observation and 16 action values; this model has "
                        f"{encoder.obs_dim} and {encoder.act_dim}")
    config = run_config(run)
    if lpf_tau is not None:
        period_s = run_period(config) if period_s is None else period_s
        if period_s is None:
            raise LinkError(f"--lpf-tau needs --period: {run} records no control period")
    bounds = observation_envelope(run_obs_signals(config)) if envelope else None
    return PolicyServer(make_policy(encoder, lpf_tau, period_s), key, host, port, envelope=bounds,
                        session_timeout_s=session_timeout_s, mark_file=mark_file)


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
    from ssm_imitation.files import atomic_path, atomic_write_json
    from ssm_imitation.policy.export import export_step, program_info

    encoder = load_policy(run)
    program = export_step(encoder, batch)
    out = Path(out)
    with atomic_path(out) as tmp:
        torch.export.save(program, tmp)
    atomic_write_json(out.with_suffix(".json"), program_info(encoder, batch, run_period(run_config(run))))
    return out


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: `error: <what>` on stderr and exit code 2 (no usage block)."""

    def error(self, message: str):
        print(f"error: {message} (see --help)", file=sys.stderr)
        raise SystemExit(2)


def main(argv: list[str] | None = None) -> None:
    """The command line. Bad arguments (also a missing run folder, an address that cannot be bound, an
    unusable key file): one line and exit code 2; a run folder that cannot be served: one line and
    exit code 1; Ctrl-C while loading: exit code 130, while serving (SIGINT or SIGTERM): a clean stop
    with the summary (exit code 0)."""
    p = _Parser(prog="python -m ssm_imitation.serve", description=__doc__.split("\n")[0])
    p.add_argument("run", nargs="?", help="run folder (or its model.safetensors)")
    p.add_argument("--make-key", metavar="KEY_FILE", default=None,
                   help="create a new key file (mode 0600, never overwritten) and exit")
    p.add_argument("--key-file", default=None, help="the link's shared key (made with --make-key)")
    p.add_argument("--insecure", action="store_true",
                   help="unsigned datagrams, for loopback experiments only (refuses any other address)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind")
    p.add_argument("--port", type=_port, default=0, help="UDP port; 0 = any free port (printed)")
    p.add_argument("--lpf-tau", type=lambda t: _number(float, 0, t), default=None,
                   help="low-pass time constant on the action (s); off if unset")
    p.add_argument("--period", type=lambda t: _number(float, 0, t), default=None,
                   help="control period for the filter (s); default the run's")
    p.add_argument("--max-requests", type=lambda t: _number(int, 0, t), default=None, help="stop after N datagrams")
    p.add_argument("--idle-timeout", type=lambda t: _number(float, 0, t), default=None,
                   help="stop after S s without a datagram")
    p.add_argument("--session-timeout", type=lambda t: _number(float, 0, t), default=SESSION_TIMEOUT_S,
                   help="another sender may take over a session without a new step this long (s)")
    p.add_argument("--threads", type=lambda t: _number(int, 0, t), default=1,
                   help="torch intra-op threads of the policy (default 1: a batch-1 step gains nothing from more)")
    p.add_argument("--export", metavar="OUT.pt2", default=None,
                   help="do not serve: write the policy's step as a torch.export program (and OUT.json)")
    p.add_argument("--batch", type=lambda t: _number(int, 0, t), default=1,
                   help="with --export: the program's batch size")
    args = p.parse_args(argv)
    if args.make_key:
        if args.run is not None:
            p.error("--make-key takes no run folder")
        try:
            print(make_key_file(args.make_key))
        except (LinkError, OSError) as e:
            p.error(str(e))
        return
    if args.run is None:
        p.error("the run folder is missing")
    if not Path(args.run).exists():
        p.error(f"run folder {args.run} does not exist")
    if args.period is not None and args.lpf_tau is None:
        p.error("--period is the low-pass filter's period: it needs --lpf-tau")
    if args.export:
        try:
            print(export(args.run, args.export, args.batch))
        except ValueError as e:  # CheckpointError is a ValueError
            raise SystemExit(f"error: {e}") from None
        return
    if args.insecure == (args.key_file is not None):
        p.error("give --key-file KEY_FILE (make one with --make-key KEY_FILE) or, for loopback only, --insecure"
                if not args.insecure else "--insecure and --key-file exclude each other")
    try:
        key = None if args.insecure else read_key_file(args.key_file)
    except LinkError as e:
        p.error(str(e))
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    torch.set_num_threads(args.threads)
    try:
        server = make_server(args.run, key, args.host, args.port, args.lpf_tau, args.period,
                             session_timeout_s=args.session_timeout,
                             mark_file=None if key is None else session_mark_file(args.key_file))
    except KeyboardInterrupt:
        print("interrupted before serving", file=sys.stderr)
        raise SystemExit(130) from None
    except LinkError as e:  # the address, the insecure flag, the model's size
        p.error(str(e))
    except ValueError as e:  # CheckpointError is a ValueError
        raise SystemExit(f"error: {e}") from None
    signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C, also where the parent ignored it (a background job)
    signal.signal(signal.SIGTERM, lambda signum, frame: server.stop())  # kill PID: the same clean stop
    try:
        print(f"serving {args.run} on {server.address[0]}:{server.address[1]}"
              f"{' (insecure: unsigned)' if key is None else ''}", flush=True)
        server.serve(args.max_requests, args.idle_timeout)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        timed = server.actor
        log.info("%s; policy %.3f ms per step", server.summary(), 1e3 * timed.seconds / max(timed.calls, 1))


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:  # before main (imports)
        raise SystemExit(130) from None
