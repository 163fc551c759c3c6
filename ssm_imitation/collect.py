"""Demonstration collection by bilateral teleoperation with the simulated operator.

    python -m ssm_imitation.collect task=cup_placing [collect.n_demos=4] [seed=1]

`collect(cfg) -> Path` (the app's collect stage) returns the finished demonstration set of
`cfg.task` and `cfg.collect` (`ssm_imitation.data.demo_folder`): reused as it is when it exists,
resumed when a run was interrupted (finished episodes are kept, each written atomically), else
collected. Per demonstration index i, attempt a uses the seed `derive_seed(cfg.seed, "collect", i, a)`
for both the scene (object placement) and the operator's variation, so the same seeds give the
same demos whatever the order or interruptions. A failed attempt (env.success() False; for the
motion-only tasks, which have no success criterion, a failure kind such as saturation) is not
kept: the index is retried with the next attempt's seed, up to `collect.max_attempts`. Attempts
and failure kinds are stored in each episode's info (so in meta.json) and summarised in
`collect_report.json` with the success rate over all attempts.

Recording: leader, bilateral controller and follower run in lockstep at 2 ms; after every
control period (task.control_period) the controller's signals (angle, velocity, RFOB torque of
the 8 axes of both arms), the object poses and the time are kept.
"""

from __future__ import annotations

import logging
import os
import sys
from dataclasses import dataclass
from pathlib import Path

if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless offscreen rendering (stills); read when mujoco is first imported
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from omegaconf import DictConfig  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from ssm_imitation.keys import (  # noqa: E402
    DONE,
    EPISODE,
    FOLLOWER,
    IS_INIT,
    LEADER,
    N_AXES,
    NEXT,
    OBJECTS,
    OBSERVATION,
    SIGNALS,
    TIME,
    TRUNCATED,
)
from ssm_imitation.seeding import derive_seed, numpy_rng  # noqa: E402

log = logging.getLogger("ssm_imitation.collect")
REPORT_JSON = "collect_report.json"
REQUIRED_SUCCESS = 0.95  # the scripted operator's success over all attempts (warned about below it)
SIM_DT = 0.002  # s, MuJoCo step = controller period (checked against the env's model)
BASE_BODY = "robot0_base"  # the arm's root body, in the env and in the bare leader model
SITE = "gripper0_right_grip_site"  # the gripper site the plans place (between the pads)


@dataclass
class Attempt:
    """One teleoperated trial: the recorded episode and what happened."""

    td: TensorDict  # batch [T]
    success: bool
    failure_kind: str | None
    truncated: bool
    info: dict  # operator variation and corrections, JSON data


class Teleoperation:
    """A task env (follower + scene) and a leader arm, reused for every trial of one collection."""

    def __init__(self, cfg: DictConfig):
        import ssm_imitation.envs  # noqa: F401  (registers robot, controller, task envs)
        from ssm_imitation.control.reference import LeaderReference
        from ssm_imitation.envs.factory import make_env
        from ssm_imitation.robot.leader import AXIS_JOINTS, LeaderArm
        from ssm_imitation.teleop.operator import OperatorSettings
        from ssm_imitation.teleop.plan import load_plan

        self.cfg = cfg
        self.env = make_env(cfg.task, cfg.bilateral, seed=int(cfg.seed))
        if abs(self.env.sim.model.opt.timestep - SIM_DT) > 1e-12:
            raise ValueError(f"the env steps {self.env.sim.model.opt.timestep} s, the collector records at {SIM_DT} s")
        self.leader = LeaderArm(like=self.env.sim.model._model)
        self._axis_qpos = np.array([self.env.sim.model.get_joint_qpos_addr(j) for j in AXIS_JOINTS])
        self._leader_axis_qpos = np.array([self.leader.model.joint(j).qposadr[0] for j in AXIS_JOINTS])
        self._leader_base = self.leader.model.body(BASE_BODY).id
        self._reference_cls = LeaderReference
        self.plan = load_plan(cfg.task.name)
        self.settings = OperatorSettings.from_cfg(cfg.collect.operator)
        self.obs_signals = list(cfg.collect.obs_signals)
        self.period = float(cfg.task.control_period)
        self.max_steps = int(cfg.task.max_steps)
        self.settle_steps = int(round(float(cfg.collect.settle_s) / self.period))
        self.zero_action = np.zeros(2 * N_AXES)

    # leader frame (the bare arm's world) <- env world: both arms' bases coincide
    def _to_leader(self, p_world: np.ndarray) -> np.ndarray:
        return self._r_lw @ np.asarray(p_world, float) + self._t_lw

    def _frames(self) -> None:
        env, ld = self.env, self.leader.data
        fb = env.sim.model.body_name2id(BASE_BODY)
        r_fb, x_fb = env.sim.data.body_xmat[fb].reshape(3, 3), env.sim.data.body_xpos[fb]
        mujoco.mj_kinematics(self.leader.model, ld)
        r_lb, x_lb = ld.xmat[self._leader_base].reshape(3, 3), ld.xpos[self._leader_base]
        self._r_lw = r_lb @ r_fb.T
        self._t_lw = x_lb - self._r_lw @ x_fb

    def run(self, seed: int, on_period=None) -> Attempt:
        """One trial with `seed` (scene and operator variation); `on_period(k, operator)` after each period."""
        from ssm_imitation.data import observation_from
        from ssm_imitation.teleop.operator import Operator

        env = self.env
        env.reset(seed=seed)
        q0 = env.sim.data.qpos[self._axis_qpos].copy()  # the controller starts the leader here
        self.leader.reset(q0)
        self._frames()
        operator = Operator(
            self.plan, self.leader.model, numpy_rng(seed, "operator"), settings=self.settings,
            site=SITE, axis_qpos=self._leader_axis_qpos, q0=q0,
            anchors={k: self._to_leader(v) for k, v in env.anchors().items()}, dt=SIM_DT,
            force_gain=float(self.cfg.bilateral.kf),
        )
        ctrl = env.robots[0].composite_controller
        ctrl.set_reference(self._reference_cls(self.leader, operator))
        ctrl.sync()  # the new law starts at the reset state: signals valid at t = 0
        n = self.max_steps + 1
        rec = {(side, s): np.zeros((n, N_AXES), np.float32) for side in (FOLLOWER, LEADER) for s in SIGNALS}
        poses0 = env.object_poses()
        objs = {name: np.zeros((n, 7), np.float32) for name in poses0}

        def record(k: int) -> None:
            sig = env.robots[0].composite_controller.signals()
            for key, arr in rec.items():
                arr[k] = sig[key]
            poses = env.object_poses()
            for name, arr in objs.items():
                arr[k] = poses[name]
            operator.see({name: self._to_leader(p[:3]) for name, p in poses.items()})

        record(0)
        k, settle = 0, self.settle_steps
        while k < self.max_steps:
            env.step(self.zero_action)
            k += 1
            record(k)
            if on_period is not None:
                on_period(k, operator)
            if operator.finished:
                if settle <= 0:
                    break
                settle -= 1
        truncated = not (operator.finished and settle <= 0)
        t = k + 1
        td = TensorDict(
            {
                EPISODE: torch.full((t,), -1, dtype=torch.int64),
                TIME: (torch.arange(t, dtype=torch.float64) * self.period).float().unsqueeze(-1),
                IS_INIT: (torch.arange(t) == 0).unsqueeze(-1),
                NEXT: {DONE: (torch.arange(t) == t - 1).unsqueeze(-1),
                       TRUNCATED: ((torch.arange(t) == t - 1) & truncated).unsqueeze(-1)},
                **{key: torch.from_numpy(arr[:t].copy()) for key, arr in rec.items()},
                OBJECTS: {name: torch.from_numpy(arr[:t].copy()) for name, arr in objs.items()},
            },
            batch_size=[t],
        )
        td.set(OBSERVATION, observation_from(td, self.obs_signals))
        info = {
            "time_scale": operator.time_scale,
            "grip_moment": operator.grip_moment,
            "duration_s": k * self.period,
            "corrections": [e.__dict__ for e in operator.events],
        }
        kind = env.failure_kind()
        # motion-only tasks have no success criterion: a trial without failure (saturation) counts
        ok = bool(env.success()) if env.object_poses() else kind is None
        return Attempt(td, ok, kind, truncated, info)

    def demo(self, index: int) -> tuple[TensorDict, dict]:
        """Demonstration `index`: attempts with seeds ("collect", index, a) until one succeeds."""
        max_attempts = int(self.cfg.collect.max_attempts)
        failed = []
        for a in range(max_attempts):
            seed = derive_seed(int(self.cfg.seed), "collect", index, a)
            at = self.run(seed)
            if at.success:
                at.td.set(EPISODE, torch.full((at.td.batch_size[0],), index, dtype=torch.int64))
                info = {"seed": seed, "success": True, "failure_kind": None, "attempts": a + 1,
                        "failed_attempts": failed, "truncated": at.truncated, **at.info}
                return at.td, info
            failed.append({"seed": seed, "failure_kind": at.failure_kind, "corrections": len(at.info["corrections"])})
            log.info("demo %d attempt %d failed (%s)", index, a + 1, at.failure_kind)
        raise RuntimeError(
            f"{self.cfg.task.name}: demonstration {index} failed {max_attempts} times "
            f"(failure kinds {[f['failure_kind'] for f in failed]}); the operator plan or settings do not work"
        )


def collection_report(meta: dict) -> dict:
    """Success over all attempts, failure kinds and corrections of a finished set (from meta.json)."""
    eps = meta["episodes"]
    attempts = sum(e["attempts"] for e in eps)
    kinds: dict[str, int] = {}
    for e in eps:
        for f in e.get("failed_attempts", []):
            kinds[str(f["failure_kind"])] = kinds.get(str(f["failure_kind"]), 0) + 1
    return {
        "task": meta["task"]["name"],
        "demos": len(eps),
        "attempts": attempts,
        "success_rate": len(eps) / attempts,
        "failure_kinds": kinds,
        "demos_with_corrections": sum(1 for e in eps if e.get("corrections")),
        "corrections": sum(len(e.get("corrections", [])) for e in eps),
        "mean_duration_s": float(np.mean([e["duration_s"] for e in eps])),
    }


def collect(cfg: DictConfig) -> Path:
    """The demonstration set of cfg.task / cfg.collect: reused, resumed or collected; its folder."""
    from tqdm import tqdm

    from ssm_imitation.data import EpisodeWriter, collection_meta, demo_folder, finalize, is_finalized, load_demos
    from ssm_imitation.data.atomic import atomic_write_json
    from ssm_imitation.teleop.pictures import SIGNALS_PNG, save_pictures

    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed))
    if not is_finalized(folder):
        session = None
        meta = collection_meta(cfg.task, cfg.collect, cfg.bilateral, seed=int(cfg.seed), sim_dt=SIM_DT)
        with EpisodeWriter(folder, meta) as writer:  # holds the folder's lock until the last episode
            done = set(writer.done_indices())
            todo = [i for i in range(int(cfg.collect.n_demos)) if i not in done]
            bar = tqdm(todo, desc=f"collect {cfg.task.name}", unit="demo", disable=not todo)
            attempts = 0
            for n_done, i in enumerate(bar, 1):
                session = session or Teleoperation(cfg)
                td, info = session.demo(i)
                writer.write(i, td, info)
                attempts += info["attempts"]
                bar.set_postfix(attempts=attempts, success=f"{n_done / attempts:.0%}")
        finalize(folder)
    demos = load_demos(folder)
    meta = demos.meta
    report = collection_report(meta)
    if not (folder / REPORT_JSON).is_file():
        atomic_write_json(folder / REPORT_JSON, report)
    if cfg.collect.pictures and not (folder / SIGNALS_PNG).is_file():
        save_pictures(cfg, demos)
    log.info("%s: %d demos, %d attempts (success %.0f%%), %d corrections -> %s", report["task"], report["demos"],
             report["attempts"], 100 * report["success_rate"], report["corrections"], folder)
    if report["success_rate"] < REQUIRED_SUCCESS:
        log.warning("%s: the operator succeeded on %.0f%% of attempts, below the required %.0f%% (failures %s)",
                    report["task"], 100 * report["success_rate"], 100 * REQUIRED_SUCCESS, report["failure_kinds"])
    return folder


def _main() -> None:
    import hydra

    from ssm_imitation.config import conf_dir, register_resolvers

    register_resolvers()

    @hydra.main(config_path=str(conf_dir()), config_name="config", version_base="1.3")
    def main(cfg: DictConfig) -> None:
        print(collect(cfg))

    if not any(a.startswith("hydra.run.dir=") for a in sys.argv[1:]):  # the app's run dir names a model
        sys.argv.append("hydra.run.dir=outputs/collect/${task.name}/${now:%Y-%m-%d_%H-%M-%S}")
    main()


if __name__ == "__main__":
    _main()
