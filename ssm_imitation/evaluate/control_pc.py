"""Closed-loop evaluation through the control-PC link (`evaluate.link=udp`): the evaluation plays
the control PC.

Every control period `LinkPolicy` sends the follower's observation to a served policy
(`ssm_imitation.policy.udp_link`) and uses the reply as the reference. A reply later than the deadline
(`evaluate.link_deadline` x the control period, wall time; the simulation waits meanwhile) leaves the
last reference held; `evaluate.link_max_misses` consecutive misses stop the trial safely: the
reference becomes the follower's measured angles with the last commanded torques (the arm holds
where it is and keeps its grip), and the trial ends with the failure kind "link_lost". The policy is
served by `local_server` (a thread of this process, on a free loopback port) or at
`evaluate.link_address`.
"""

from __future__ import annotations

import contextlib
import secrets
import threading
from collections.abc import Iterator

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import step_mdp

from ssm_imitation.keys import ACTION, DONE, IS_INIT, LINK_LOST, N_AXES, NEXT, OBSERVATION
from ssm_imitation.policy.udp_link import KEY_BYTES, PolicyClient, PolicyServer, latency_stats, read_key_file

__all__ = ["LINK_LOST", "LinkPolicy", "link_key", "local_server", "parse_address", "rollout"]


class LinkPolicy(TensorDictModuleBase):
    """The control PC's side as a policy module: reads OBSERVATION [16] and IS_INIT [1], writes ACTION [16].

    `deadline_s` (s, wall time) per reply; after `max_misses` consecutive misses `stopped` is True and
    the action is the hold command. Per trial (since the last episode start): `misses`, `rtt_s`
    (round trips, s, of the replies seen), `stopped`, and the client's `held` (replies the server
    held to the robot's envelope).
    """

    def __init__(self, client: PolicyClient, deadline_s: float, max_misses: int, pos_index: slice | None = slice(0, N_AXES)):
        super().__init__()
        self.client, self.deadline_s, self.max_misses = client, float(deadline_s), int(max_misses)
        self.pos_index = pos_index  # where the follower angles are in the observation (None: not observed)
        self.in_keys, self.out_keys = [OBSERVATION, IS_INIT], [ACTION]
        self.last: np.ndarray | None = None
        self.misses = self.run_of_misses = 0
        self.stopped = False

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        obs = td.get(OBSERVATION).detach().cpu().numpy().astype(np.float32).reshape(-1)
        start = bool(td.get(IS_INIT).reshape(-1)[0])
        if start:
            self.client.rtt_s.clear()
            self.client.held = 0
            self.misses = self.run_of_misses = 0
            self.stopped = False
            self.last = self.hold(obs, None)  # what a first missed reply holds: the arm where it is
        action = self.client.exchange(self.client.request(obs, start), self.deadline_s)
        if action is None:
            self.misses += 1
            self.run_of_misses += 1
            if self.run_of_misses >= self.max_misses:
                self.stopped = True
                action = self.hold(obs, self.last)
            else:
                action = self.last
        else:
            self.run_of_misses = 0
        self.last = action
        td.set(ACTION, torch.as_tensor(action, dtype=torch.float32).reshape(td.get(OBSERVATION).shape[:-1] + (-1,)))
        return td

    def hold(self, obs: np.ndarray, last: np.ndarray | None) -> np.ndarray:
        """The hold command: the follower's measured angles (the last reference's if the observation
        has none), the last commanded torques (zeros before any)."""
        cmd = np.zeros(2 * N_AXES, dtype=np.float32) if last is None else last.copy()
        if self.pos_index is not None:
            cmd[:N_AXES] = obs[self.pos_index]
        return cmd

    def trial_stats(self) -> dict:
        """The link's figures of the current trial: round trip p50 / p99 / max (ms), misses, stopped,
        replies held to the robot's envelope by the server."""
        return {**latency_stats(self.client.rtt_s), "replies": len(self.client.rtt_s), "misses": self.misses,
                "stopped": self.stopped, "held": self.client.held, "rtt_s": list(self.client.rtt_s)}


@contextlib.contextmanager
def local_server(actor, key: bytes, envelope: tuple[np.ndarray, np.ndarray] | None = None,
                 mark_file=None) -> Iterator[PolicyServer]:
    """Serve `actor` (an executed policy) on a free loopback port in a daemon thread, for the block;
    `envelope` (low, high) and `mark_file` as `PolicyServer`'s."""
    server = PolicyServer(actor, key, "127.0.0.1", 0, envelope=envelope, mark_file=mark_file)
    threads = torch.get_num_threads()  # intra-op threads are per thread: the served steps compute as this thread's

    def serve():
        torch.set_num_threads(threads)
        server.serve()

    thread = threading.Thread(target=serve, name="policy-server", daemon=True)
    thread.start()
    try:
        yield server
    finally:
        server.stop()
        thread.join(5)
        server.close()


def link_key(key_file: str | None) -> bytes:
    """The key of `key_file`, or a fresh random one (for a server this process starts)."""
    return secrets.token_bytes(KEY_BYTES) if key_file is None else read_key_file(key_file)


def parse_address(address: str) -> tuple[str, int]:
    host, _, port = str(address).rpartition(":")
    return host, int(port)


def rollout(env, policy: LinkPolicy, max_steps: int, callback=None) -> TensorDictBase:
    """`env.rollout(max_steps, policy, break_when_any_done=True)` for one env, that also ends at the
    step where the link stopped the trial (`policy.stopped`). Returns the stacked steps [T]."""
    td = env.reset()
    steps = []
    for _ in range(max_steps):
        td = env.step(policy(td))
        steps.append(td)
        if bool(td.get((NEXT, DONE)).any()) or policy.stopped:
            break
        if callback is not None:
            callback(env, td)
        td = step_mdp(td, keep_other=True, exclude_action=False)
    return torch.stack(steps).contiguous()
