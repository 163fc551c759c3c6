"""Export a demonstration set to robomimic's HDF5 layout.

    data                attrs: total (steps), env_args (JSON: env_name, type 1 = robosuite,
                        env_kwargs, and the ssm_imitation metadata: configs, rates, seed)
    data/demo_<i>       attrs: num_samples; one per episode, i = episode index
        obs/follower_pos, obs/follower_vel, obs/follower_torque   [n, 8]  rad, rad/s, N*m
        obs/observation  [n, 16]   the model input
        obs/<object>_pose [n, 7]   pos (m) + quaternion (w, x, y, z)
        actions          [n, 16]   leader pos (rad) and torque (N*m), `horizon` steps ahead
        rewards          [n]       1 at the last sample of a successful episode, else 0
        dones            [n]       1 at the last sample
    mask/train, mask/valid         demo names of the train and test split

With `horizon=0` n = T (the leader at the same step); with horizon h, n = T - h (obs at t,
action = leader at t + h, the paper's target). No MuJoCo states are stored (no playback).

    python -m ssm_imitation.data.robomimic DEMO_FOLDER OUT.hdf5 [--horizon H]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import h5py
import numpy as np
import torch

from ssm_imitation.data.atomic import atomic_path
from ssm_imitation.data.store import Demos, load_demos
from ssm_imitation.keys import ACTION_SIGNALS, FOLLOWER, LEADER, OBJECTS, OBSERVATION, SIGNALS

ROBOSUITE_ENV_TYPE = 1  # robomimic's EnvType.ROBOSUITE_TYPE


def _name(i: int) -> str:
    return f"demo_{i}"


def export_robomimic(demos: Demos, path, *, horizon: int = 0) -> Path:
    """Write `demos` as a robomimic HDF5 file at `path` (atomically); returns `path`."""
    meta = demos.meta
    lengths = [e["length"] for e in meta["episodes"]]
    if horizon < 0 or horizon >= min(lengths):
        raise ValueError(f"horizon={horizon} must be in [0, shortest episode length {min(lengths)})")
    env_args = {
        "env_name": meta["task"]["env_name"],
        "type": ROBOSUITE_ENV_TYPE,
        "env_kwargs": {"robots": "CraneX7", "control_freq": 1.0 / meta["rates"]["control_period"]},
        "ssm_imitation": {k: meta[k] for k in ("schema_version", "task", "collect", "bilateral", "rates", "seed")},
    }
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        total = 0
        for i, ep in zip(demos.indices(), demos.episodes()):
            n = ep.batch_size[0] - horizon
            g = data.create_group(_name(i))
            g.attrs["num_samples"] = n
            obs = g.create_group("obs")
            for sig in SIGNALS:
                obs.create_dataset(f"follower_{sig}", data=ep.get((FOLLOWER, sig))[:n].numpy())
            obs.create_dataset("observation", data=ep.get(OBSERVATION)[:n].numpy())
            for name in meta["objects"]:
                obs.create_dataset(f"{name}_pose", data=ep.get((OBJECTS, name))[:n].numpy())
            actions = torch.cat([ep.get((LEADER, s)) for s in ACTION_SIGNALS], -1)[horizon:]
            g.create_dataset("actions", data=actions.numpy())
            dones = np.zeros(n, dtype=np.int64)
            dones[-1] = 1
            g.create_dataset("dones", data=dones)
            g.create_dataset("rewards", data=dones.astype(np.float64) * float(meta["episodes"][i]["success"]))
            total += n
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(env_args)
        mask = f.create_group("mask")
        for split, key in (("train", "train"), ("test", "valid")):
            mask.create_dataset(key, data=np.array([_name(i) for i in demos.indices(split)], dtype="S"))
    return path


def main(argv: list[str] | None = None) -> Path:
    """Command line: export the finalized set in a demonstration folder."""
    parser = argparse.ArgumentParser(description="Export a demonstration set to robomimic's HDF5 layout.")
    parser.add_argument("folder", help="demonstration folder (data.root/<task>-<hash>)")
    parser.add_argument("out", help="HDF5 file to write")
    parser.add_argument("--horizon", type=int, default=0, help="actions = leader this many model steps ahead")
    args = parser.parse_args(argv)
    path = export_robomimic(load_demos(args.folder), args.out, horizon=args.horizon)
    print(path)
    return path


if __name__ == "__main__":
    main()
