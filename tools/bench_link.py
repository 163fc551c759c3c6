"""Measure the control-PC link against a served run: round trip, a flood, the 1e20 probe, and
closed-loop success through the link against in process.

    python tools/bench_link.py RUN_FOLDER [RUN_FOLDER ...] [--trials 20] [--requests 1000] [--period 0.025]
                               [--control-period S] [--only checks|trials]

For each run folder (its `config.yaml` gives task, bilateral and evaluate settings):

0. the round trip of a bare Python UDP echo process paced the same (the machine's scheduling floor);
1. starts `python -m ssm_imitation.serve RUN --key-file KEY` (a separate process, as a control PC
   would meet it) and sends `--requests` signed requests paced at `--period` s: round trip p50 /
   p99 / max (ms);
2. the same again while a second process floods the port from another loopback socket at 10x the
   request rate with junk and with requests signed by a wrong key: the good client's round trip,
   and how many forged datagrams the server answered (its exit summary);
3. the 1e20 probe: one request of 1e20 in every channel inside an episode, then the rest of the
   episode: whether the later replies are finite and equal to those of a clean run;
4. `--trials` closed-loop trials in process and through the link (`evaluate.link=udp`, the
   same server process, the run's execution period): the outcomes side by side, and the link's
   round trip and deadline misses per trial.

Writes benchmarks/link.json (`_records.py`): the round trips (target p99 < 5 ms at a 25 ms
period, quiet and under the flood), forged datagrams answered (target 0), the probe (later replies
finite and equal to a clean run's), and the trials' outcomes in process and through the link
(target: the same outcome in every trial).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import re
import secrets
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _records import row, write_record  # noqa: E402

from ssm_imitation.policy.udp_link import (  # noqa: E402
    EPISODE_START,
    KIND_REQUEST,
    PolicyClient,
    latency_stats,
    make_key_file,
    pack,
    read_key_file,
)


def observations(n: int, seed: int = 0) -> np.ndarray:
    """[n, 16] float32 follower observations inside the robot's envelope (rad, N*m)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] * 0.1
    obs = np.sin(t + rng.uniform(0, 6, 16)) * rng.uniform(0.1, 0.5, 16)
    obs[:, 3], obs[:, 7] = -np.abs(obs[:, 3]), np.abs(obs[:, 7])
    return obs.astype(np.float32)


class Server:
    """`python -m ssm_imitation.serve RUN --key-file KEY` in a subprocess; `stop()` returns its summary line."""

    def __init__(self, run: Path, key_file: Path):
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        self.err = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: the server never blocks on its log
        self.proc = subprocess.Popen([sys.executable, "-m", "ssm_imitation.serve", str(run), "--key-file", str(key_file)],
                                     stdout=subprocess.PIPE, stderr=self.err, text=True, env=env)
        line = self.proc.stdout.readline()
        if not line.startswith("serving "):
            raise RuntimeError(f"the server did not start: {line}{self._log()}")
        self.port = int(line.rsplit(":", 1)[1])

    def _log(self) -> str:
        self.err.seek(0)
        return self.err.read()

    def stop(self) -> str:
        """SIGTERM (a clean stop and the summary); killed if it has not exited 60 s later."""
        self.proc.terminate()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            print("  (the server had not exited 60 s after SIGTERM: killed)")
        err = self._log()
        return next((ln for ln in err.splitlines()[::-1] if "answered" in ln), err[-500:])


def paced(client: PolicyClient, obs: np.ndarray, period: float) -> dict:
    client.rtt_s.clear()
    t_next = time.monotonic()
    for k, o in enumerate(obs):
        client.step(o, episode_start=k == 0)
        t_next += period
        time.sleep(max(0.0, t_next - time.monotonic()))
    return latency_stats(client.rtt_s)


def flooder(port: int, n: int, interval: float, done) -> None:
    """Send n datagrams (alternately junk of random length and requests signed by a wrong key)."""
    import socket

    rng = np.random.default_rng(1)
    wrong = secrets.token_bytes(32)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    obs = observations(1)[0].tolist()
    t_next = time.monotonic()
    for i in range(n):
        if i % 2:
            data = rng.bytes(int(rng.integers(1, 200)))
        else:
            data = pack(wrong, KIND_REQUEST, EPISODE_START * (i % 4 == 0), int(rng.integers(2**63)), i, obs)
        sock.sendto(data, ("127.0.0.1", port))
        t_next += interval
        time.sleep(max(0.0, t_next - time.monotonic()))
    done.set()


def fmt(stats: dict) -> str:
    return f"p50 {stats['rtt_p50_ms']:.2f} ms, p99 {stats['rtt_p99_ms']:.2f} ms, max {stats['rtt_max_ms']:.2f} ms"


ECHO = ("import socket\ns = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\ns.bind(('127.0.0.1', 0))\n"
        "print(s.getsockname()[1], flush=True)\nwhile True:\n    d, a = s.recvfrom(256)\n    s.sendto(d, a)\n")


def echo_floor(requests: int, period: float) -> dict:
    """Round trip of a bare Python UDP echo process (no policy, no checks), paced the same: the
    machine's floor, what scheduling alone costs."""
    import socket

    proc = subprocess.Popen([sys.executable, "-c", ECHO], stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline())
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(1.0)
        rtt, t_next = [], time.monotonic()
        for _ in range(requests):
            t0 = time.monotonic()
            sock.sendto(bytes(116), ("127.0.0.1", port))
            sock.recv(256)
            rtt.append(time.monotonic() - t0)
            t_next += period
            time.sleep(max(0.0, t_next - time.monotonic()))
        sock.close()
    finally:
        proc.kill()
        proc.wait()
    return latency_stats(rtt)


def _rtt_rows(what: str, stats: dict, target: str | None = None) -> list[dict]:
    return [row(f"{what}: round trip {q}", stats[f"rtt_{q}_ms"], "ms", "-", target if q == "p99" else None)
            for q in ("p50", "p99", "max")]


def link_checks(run: Path, key_file: Path, requests: int, period: float) -> list[dict]:
    """Steps 0-3 (printed); returns their records."""
    key = read_key_file(key_file)
    obs = observations(requests)
    floor = echo_floor(requests, period)
    print(f"  bare UDP echo process (the machine's floor), {requests} at {period * 1e3:g} ms: {fmt(floor)}")
    server = Server(run, key_file)
    client = PolicyClient("127.0.0.1", server.port, key, timeout_s=1.0)
    try:
        quiet = paced(client, obs, period)
        print(f"  round trip, {requests} requests at {period * 1e3:g} ms: {fmt(quiet)}")
        n_flood = 10 * requests
        done = mp.Event()
        proc = mp.Process(target=flooder, args=(server.port, n_flood, period / 10, done))
        proc.start()
        flooded = paced(client, obs, period)
        proc.join()
        print(f"  under a flood of {n_flood} datagrams at 10x the rate (junk and wrong-key requests) "
              f"from another process: {fmt(flooded)}")
        # the 1e20 probe inside an episode, then the rest of it; against a clean run
        episode = observations(60, seed=3)
        clean = [client.step(o, episode_start=k == 0) for k, o in enumerate(episode)]
        got = [client.step(o, episode_start=k == 0) for k, o in enumerate(episode[:30])]
        client.seq += 1
        client.sock.sendto(pack(key, KIND_REQUEST, 0, client.session, client.seq, [1e20] * 16), client.address)
        time.sleep(0.2)
        got += [client.step(o) for o in episode[30:]]
        later = np.stack(got[30:])
        finite, equal = bool(np.isfinite(later).all()), bool(np.array_equal(later, np.stack(clean[30:])))
        print(f"  after the 1e20 probe: later replies finite {finite}, equal to a clean run {equal}")
    finally:
        client.close()
        summary = server.stop()
    good = 2 * requests + 60 + 60
    answered = int(re.search(r"answered (\d+) of", summary).group(1))
    print(f"  server: {summary.split(' INFO ')[-1]}")
    print(f"  forged datagrams answered: {answered - good} (answered {answered}, good requests {good})")
    at = f"{requests} requests at {period * 1e3:g} ms"
    return [*_rtt_rows(f"bare UDP echo process (the machine's floor), {at}", floor),
            *_rtt_rows(f"{run.name} served, quiet, {at}", quiet, "< 5"),
            *_rtt_rows(f"{run.name} served, under a flood of {n_flood} datagrams, {at}", flooded, "< 5"),
            row("forged datagrams answered", answered - good, "datagrams", f"{n_flood} forged or junk datagrams",
                "<= 0", f"answered {answered}, good requests {good}"),
            row("after the 1e20 probe: later replies finite and equal to a clean run's", float(finite and equal),
                "1 = yes", "a clean run of the same episode", ">= 1", f"finite {finite}, equal {equal}")]


def trials(run: Path, key_file: Path, n: int, control_period: float | None = None) -> list[dict]:
    """Step 4 (printed); returns its records."""
    from ssm_imitation import load_policy
    from ssm_imitation.evaluate.online import evaluate_online

    from ssm_imitation.config import compose

    cfg = OmegaConf.load(run / "config.yaml")
    cfg.evaluate = OmegaConf.merge(compose(["+model=lstm"]).evaluate, cfg.evaluate)  # keys newer than the run
    cfg.evaluate.trials = n
    if control_period is not None:
        cfg.evaluate.control_period = control_period
    encoder = load_policy(run)
    obs_signals = list(cfg.collect.obs_signals)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        here = evaluate_online(cfg.evaluate, cfg.task, cfg.bilateral, encoder, None, Path(tmp) / "here",
                               seed=int(cfg.seed), obs_signals=obs_signals, label="in process")
        t1 = time.perf_counter()
        server = Server(run, key_file)
        try:
            ev = OmegaConf.merge(cfg.evaluate, {"link": "udp", "link_address": f"127.0.0.1:{server.port}",
                                                "link_key_file": str(key_file)})
            linked = evaluate_online(ev, cfg.task, cfg.bilateral, encoder, None, Path(tmp) / "udp",
                                     seed=int(cfg.seed), obs_signals=obs_signals, label="through the link")
        finally:
            summary = server.stop()
        t2 = time.perf_counter()
        import json

        a = json.loads((Path(tmp) / "here/online/trials.json").read_text())
        b = json.loads((Path(tmp) / "udp/online/trials.json").read_text())
    same = [(r["success"], r["failure_kind"]) == (s["success"], s["failure_kind"]) for r, s in zip(a, b)]
    period = ev.control_period or cfg.task.control_period
    print(f"  {n} trials ({cfg.task.name}, period {period * 1e3:g} ms, deadline {linked['link']['deadline_ms']:g} ms): "
          f"in process {here['successes']}/{n} ({t1 - t0:.0f} s), through the link {linked['successes']}/{n} "
          f"({t2 - t1:.0f} s); same outcome in {sum(same)}/{n} trials")
    print(f"  failures in process {_kinds(here)}; through the link {_kinds(linked)}")
    ln = linked["link"]
    print(f"  link over all trials: {fmt(ln)}; {ln['replies']} replies, deadline misses {ln['misses']} "
          f"(trials with misses {ln['trials_with_misses']}, stopped {ln['stopped']})")
    per = [(s["link_rtt_p99_ms"], s["link_rtt_max_ms"], s["link_misses"]) for s in b]
    print("  per trial p99 / max ms, misses: " + "; ".join(f"{p:.2f}/{m:.2f}, {k}" for p, m, k in per))
    print(f"  server: {summary.split(' INFO ')[-1]}")
    what = f"{run.name}, {n} trials at {period * 1e3:g} ms"
    return [*(row(f"{what}: successes {where}", s["successes"], "trials", "-", None, _kinds(s))
              for where, s in (("in process", here), ("through the link", linked)) if s["successes"] is not None),
            row(f"{what}: trials with the same outcome through the link", sum(same) / n, "share of trials",
                "the same trials in process", ">= 1"),
            *_rtt_rows(f"{what}: link", ln),
            row(f"{what}: replies later than the deadline ({ln['deadline_ms']:g} ms)", ln["misses"], "replies", "-",
                None, f"in {ln['trials_with_misses']} trials; trials stopped {ln['stopped']}")]


def _kinds(summary: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in summary["failures"].items() if v) or "none"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--requests", type=int, default=1000)
    p.add_argument("--period", type=float, default=0.025)
    p.add_argument("--control-period", type=float, default=None, help="evaluate.control_period of the trials (s)")
    p.add_argument("--only", choices=("checks", "trials"), default=None, help="run only steps 1-3, or only step 4")
    args = p.parse_args()
    records = []
    with tempfile.TemporaryDirectory() as tmp:
        key_file = make_key_file(Path(tmp) / "link.key")
        for i, run in enumerate(args.runs):
            print(f"{run}:")
            if i == 0 and args.only != "trials":
                records += link_checks(run, key_file, args.requests, args.period)
            if args.only != "checks":
                records += trials(run, key_file, args.trials, args.control_period)
    shown = {str(r): r.name for r in args.runs}  # a record names run folders by their names only
    write_record("link", records, [shown.get(a, a) for a in sys.argv[1:]])


if __name__ == "__main__":
    main()
