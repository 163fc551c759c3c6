"""Export a demonstration set to robomimic's HDF5 layout (robomimic's "Dataset Structure").

    data                attrs: total (samples), env_args (JSON: env_name, type 1 = robosuite,
                        env_version, env_kwargs that rebuild the task env with
                        `robosuite.make(env_name, **env_kwargs)` after `import ssm_imitation.envs`,
                        and "ssm_imitation": the set's configs, rates and seed)
    data/demo_<i>       attrs: num_samples, model_file (the episode's MJCF, robosuite datasets'
                        attribute; with model_files=True); one group per episode, i = its index
        obs/robot0_follower_pos, .../robot0_follower_vel, .../robot0_follower_torque   [n, 8]
                        rad, rad/s, N*m: the env's observables of the same names
        obs/object      [n, 7 * objects]  the env's "object-state": object pose, pos (m) + quaternion
                        (w, x, y, z) (object tasks only)
        next_obs/...    the same keys one step later (the last sample repeats its obs when horizon=0)
        actions         [n, 16]  the store's `action` `horizon` steps ahead: leader pos (rad) and
                        torque (N*m), what a policy commands (horizon 1 = the paper's 100 ms target)
        states          [n, S]   MuJoCo states (time, qpos, qvel), robosuite's sim.get_state().flatten()
        rewards         [n]      the env's sparse reward: 1 at the last sample of a successful episode of
                        an object task, else 0 (the motion-only tasks have no success criterion)
        dones           [n]      1 at the last sample
    mask/train, mask/valid         demo names of the train and test split

model_file is MuJoCo's `mj_saveLastXML` of the episode's scene after a reset with its seed: the
per-trial target position and frictions are in it; the item's mass scale is not (the env sets
`body_mass` at reset and the XML keeps the geom's nominal mass), which replaying states does not
need, but re-simulating the actions in a reloaded model would see the nominal mass.

n = T - horizon samples (obs at t, action = leader at t + horizon). The observation keys are the
names robomimic's robosuite wrapper returns (`robot0_*` and "object"), so a policy trained on them
runs in the rebuilt env. The states replay the scene (`env.reset_to({"states": s, "model": xml})`);
the controller signals (angles, velocities, RFOB torques) are recorded, not recomputed from states.

    python -m ssm_imitation.data.robomimic DEMO_FOLDER OUT.hdf5 [--horizon H] [--no-model-files]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np

from ssm_imitation.files import atomic_path
from ssm_imitation.data.schema import DatasetError
from ssm_imitation.data.store import Demos, load_demos
from ssm_imitation.envs.task_env import signal_obs_name
from ssm_imitation.keys import ACTION, FOLLOWER, OBJECTS, SIGNALS, SIM_STATE

ROBOSUITE_ENV_TYPE = 1  # robomimic's EnvType.ROBOSUITE_TYPE
OBJECT_KEY = "object"  # robomimic's name of robosuite's "object-state"
STATE_TOL = 1e-9  # largest |rebuilt - recorded| initial MuJoCo state entry accepted for model_file


def _name(i: int) -> str:
    return f"demo_{i}"


def env_args(meta: dict) -> dict:
    """robomimic's env metadata of a set: `robosuite.make(env_name, **env_kwargs)` rebuilds its env."""
    import robosuite

    from ssm_imitation.control import controller_config

    return {
        "env_name": meta["task"]["env_name"],
        "type": ROBOSUITE_ENV_TYPE,
        "env_version": robosuite.__version__,
        "env_kwargs": {
            "robots": "CraneX7",
            "task_cfg": meta["task"],
            "controller_configs": controller_config(meta["bilateral"]),
            "control_freq": 1.0 / meta["rates"]["control_period"],
            "use_object_obs": True,
            "use_camera_obs": False,
            "reward_shaping": False,
        },
        "ssm_imitation": {k: meta[k] for k in ("schema_version", "task", "collect", "bilateral", "rates", "seed")},
    }


def _model_files(demos: Demos, args: dict):
    """Per episode, the MJCF of the scene it was collected in: the env rebuilt from `args` and reset
    with the episode's seed, checked against the recorded initial state (DatasetError if it differs)."""
    import robosuite

    env = robosuite.make(args["env_name"], **args["env_kwargs"])
    try:
        for i, ep in zip(demos.indices(), demos.episodes()):
            env.reset(seed=demos.meta["episodes"][i]["seed"])
            err = float(np.abs(env.sim.get_state().flatten() - ep.get(SIM_STATE)[0].numpy()).max())
            if err > STATE_TOL:
                raise DatasetError(f"episode {i}: the env rebuilt with its seed starts {err:.3g} away from the recorded "
                                   "MuJoCo state (collected with other code?); export with model_files=False")
            yield env.sim.model.get_xml()
    finally:
        env.close()


def export_robomimic(demos: Demos, path, *, horizon: int = 1, model_files: bool = True) -> Path:
    """Write `demos` as a robomimic HDF5 file at `path` (atomically); returns `path`.

    `horizon`: actions are the store's `action` this many model steps ahead (>= 0). `model_files`:
    store each episode's MJCF (`model_file`, needs the simulator; what robomimic's playback reads).
    """
    meta = demos.meta
    lengths = [e["length"] for e in meta["episodes"]]
    if horizon < 0 or horizon >= min(lengths):
        raise ValueError(f"horizon={horizon} must be in [0, shortest episode length {min(lengths)})")
    args = env_args(meta)
    xmls = _model_files(demos, args) if model_files else None
    rewarded = bool(meta["objects"])  # tasks with a success criterion
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        total = 0
        for i, ep in zip(demos.indices(), demos.episodes()):
            n = ep.batch_size[0] - horizon
            g = data.create_group(_name(i))
            g.attrs["num_samples"] = n
            if xmls is not None:
                g.attrs["model_file"] = next(xmls)
            obs = {signal_obs_name(FOLLOWER, sig): ep.get((FOLLOWER, sig)).numpy() for sig in SIGNALS}
            if meta["objects"]:
                obs[OBJECT_KEY] = np.concatenate([ep.get((OBJECTS, name)).numpy() for name in meta["objects"]], -1)
            nxt = np.minimum(np.arange(1, n + 1), ep.batch_size[0] - 1)  # t + 1, the last repeated at horizon 0
            for group, rows in (("obs", np.arange(n)), ("next_obs", nxt)):
                grp = g.create_group(group)
                for key, value in obs.items():
                    grp.create_dataset(key, data=value[rows])
            g.create_dataset("actions", data=ep.get(ACTION)[horizon:].numpy())
            g.create_dataset("states", data=ep.get(SIM_STATE)[:n].numpy())
            dones = np.zeros(n, dtype=np.int64)
            dones[-1] = 1
            success = rewarded and bool(meta["episodes"][i]["success"])
            g.create_dataset("rewards", data=dones.astype(np.float64) * float(success))
            g.create_dataset("dones", data=dones)
            total += n
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(args)
        mask = f.create_group("mask")
        for split, key in (("train", "train"), ("test", "valid")):
            mask.create_dataset(key, data=np.array([_name(i) for i in demos.indices(split)], dtype="S"))
    return path


def main(argv: list[str] | None = None) -> Path:
    """Command line: export the finalized set in a demonstration folder."""
    parser = argparse.ArgumentParser(prog="python -m ssm_imitation.data.robomimic",
                                     description="Export a demonstration set to robomimic's HDF5 layout.")
    parser.add_argument("folder", help="demonstration folder (data.root/<task>-<hash>)")
    parser.add_argument("out", help="HDF5 file to write")
    parser.add_argument("--horizon", type=int, default=1, help="actions = the leader this many model steps ahead")
    parser.add_argument("--no-model-files", action="store_true",
                        help="do not rebuild the env for each episode's MJCF (model_file)")
    args = parser.parse_args(argv)
    path = export_robomimic(load_demos(args.folder), args.out, horizon=args.horizon,
                            model_files=not args.no_model_files)
    print(path)
    return path


if __name__ == "__main__":
    main()
