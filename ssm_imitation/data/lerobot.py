"""Export a demonstration set as a LeRobot dataset (format v3.0, `codebase_version` "v3.0", that of
lerobot 0.4), readable with `lerobot.datasets.lerobot_dataset.LeRobotDataset(repo_id, root=...)`.

    <root>/meta/info.json                           features, fps, totals, splits, paths
    <root>/meta/stats.json                          per feature: min, max, mean, std, count, q01 ... q99
    <root>/meta/tasks.parquet                       the task's instruction (index) and task_index 0
    <root>/meta/episodes/chunk-000/file-000.parquet per episode: episode_index, tasks, length, data
                                                    file, dataset_from_index / dataset_to_index
    <root>/data/chunk-000/file-000.parquet          one row per frame

Frame features (float32 unless said):

    observation.state              [16]  the model input `observation` (follower angles rad, torques N*m)
    observation.environment_state  [7 * objects]  object pose, pos (m) + quaternion (w, x, y, z) (object tasks)
    action                         [16]  the store's `action` `horizon` steps ahead (leader angles, torques)
    timestamp                      s since the episode start (frame_index / fps)
    frame_index, episode_index, index, task_index   int64
    next.done                      bool, True at the last frame of an episode
    next.reward                    the env's sparse reward: 1 at the last frame of a successful
                                   episode of an object task, else 0

Episodes are renumbered train first, then test, so that `info["splits"]` holds both as LeRobot's
"start:end" ranges; the episodes table keeps each episode's index in the set as `source_episode`.
Needs pyarrow (`pip install "ssm_imitation[lerobot]"`), not lerobot itself.

    python -m ssm_imitation.data.lerobot DEMO_FOLDER OUT_DIR [--horizon H] [--repo-id NAME]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ssm_imitation.files import atomic_path
from ssm_imitation.data.store import Demos, load_demos
from ssm_imitation.keys import ACTION, ACTION_SIGNALS, FOLLOWER, LEADER, N_AXES, OBJECTS, OBSERVATION

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "crane_x7"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"  # LeRobot's DEFAULT_DATA_PATH
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
CHUNKS_SIZE, DATA_FILE_MB, VIDEO_FILE_MB = 1000, 100, 200  # LeRobot's defaults (files per chunk, MB per file)
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)  # the q01 ... q99 of LeRobot's stats
AXES = [f"joint{j}" for j in range(1, N_AXES)] + ["finger_a"]


def _names(prefix_side: str, signals) -> list[str]:
    return [f"{prefix_side}{axis}.{sig}" for sig in signals for axis in AXES]


def task_instruction(env_name: str) -> str:
    """The task's one-line description (the first line of its env class docstring)."""
    from robosuite.environments.base import REGISTERED_ENVS

    import ssm_imitation.envs  # noqa: F401  (registers the task envs)

    return REGISTERED_ENVS[env_name].__doc__.strip().splitlines()[0]


def _stats(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=np.float64).reshape(len(x), -1)
    out = {"min": x.min(0), "max": x.max(0), "mean": x.mean(0), "std": x.std(0), "count": np.array([len(x)])}
    out.update({f"q{round(q * 100):02d}": np.quantile(x, q, axis=0) for q in QUANTILES})
    return {k: v.tolist() for k, v in out.items()}


def _feature(dtype: str, shape: tuple, names=None) -> dict:
    return {"dtype": dtype, "shape": list(shape), "names": names}


def export_lerobot(demos: Demos, root, *, horizon: int = 1, instruction: str | None = None) -> Path:
    """Write `demos` as a LeRobot v3.0 dataset in the folder `root` (atomically); returns `root`.

    `horizon`: `action` is the store's action this many model steps ahead (>= 0; n = T - horizon
    frames per episode). `instruction`: the task text (default `task_instruction`).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    meta = demos.meta
    lengths = [e["length"] for e in meta["episodes"]]
    if horizon < 0 or horizon >= min(lengths):
        raise ValueError(f"horizon={horizon} must be in [0, shortest episode length {min(lengths)})")
    fps = 1.0 / meta["rates"]["control_period"]
    if abs(fps - round(fps)) > 1e-6:
        raise ValueError(f"LeRobot needs an integer fps; the control period {meta['rates']['control_period']} s gives {fps}")
    fps = int(round(fps))
    instruction = instruction or task_instruction(meta["task"]["env_name"])
    order = demos.indices("train") + demos.indices("test")
    episodes = demos.episodes()
    obs_signals = meta["collect"]["obs_signals"]
    objects = meta["objects"]
    rewarded = bool(objects)  # tasks with a success criterion

    cols: dict[str, list] = {k: [] for k in ("observation.state", "observation.environment_state", "action",
                                             "timestamp", "frame_index", "episode_index", "next.done", "next.reward")}
    ep_rows = []
    start = 0
    for new, i in enumerate(order):
        ep = episodes[i]
        n = int(ep.batch_size[0]) - horizon
        cols["observation.state"].append(ep.get(OBSERVATION)[:n].numpy())
        if objects:
            cols["observation.environment_state"].append(
                np.concatenate([ep.get((OBJECTS, name))[:n].numpy() for name in objects], -1))
        cols["action"].append(ep.get(ACTION)[horizon:].numpy())
        frames = np.arange(n)
        cols["frame_index"].append(frames)
        cols["timestamp"].append((frames / fps).astype(np.float32))
        cols["episode_index"].append(np.full(n, new))
        done = frames == n - 1
        cols["next.done"].append(done)
        cols["next.reward"].append((done & (rewarded and bool(meta["episodes"][i]["success"]))).astype(np.float32))
        ep_rows.append({"episode_index": new, "tasks": [instruction], "length": n, "data/chunk_index": 0,
                        "data/file_index": 0, "dataset_from_index": start, "dataset_to_index": start + n,
                        "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0, "source_episode": i,
                        "split": "train" if new < len(demos.indices("train")) else "test"})
        start += n
    total = start
    data = {k: np.concatenate(v) for k, v in cols.items() if v}
    data["index"] = np.arange(total)
    data["task_index"] = np.zeros(total, dtype=np.int64)

    features = {
        "observation.state": _feature("float32", (data["observation.state"].shape[1],), _names("", obs_signals)),
        **({"observation.environment_state": _feature(
            "float32", (7 * len(objects),), [f"{o}.{c}" for o in objects for c in ("x", "y", "z", "qw", "qx", "qy", "qz")])}
           if objects else {}),
        "action": _feature("float32", (N_AXES * len(ACTION_SIGNALS),), _names(f"{LEADER}.", ACTION_SIGNALS)),
        "next.done": _feature("bool", (1,)),
        "next.reward": _feature("float32", (1,)),
        "timestamp": _feature("float32", (1,)),
        "frame_index": _feature("int64", (1,)),
        "episode_index": _feature("int64", (1,)),
        "index": _feature("int64", (1,)),
        "task_index": _feature("int64", (1,)),
    }
    features["observation.state"]["names"] = [f"{FOLLOWER}.{n}" for n in features["observation.state"]["names"]]

    def column(name):
        v = data[name]
        if v.ndim == 1:
            return pa.array(v.astype(features[name]["dtype"]))
        flat = pa.array(v.astype(np.float32).reshape(-1))
        return pa.FixedSizeListArray.from_arrays(flat, v.shape[1])

    n_train = len(demos.indices("train"))
    info = {
        "codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE, "total_episodes": len(order),
        "total_frames": total, "total_tasks": 1, "chunks_size": CHUNKS_SIZE, "data_files_size_in_mb": DATA_FILE_MB,
        "video_files_size_in_mb": VIDEO_FILE_MB, "fps": fps,
        "splits": {"train": f"0:{n_train}", **({"test": f"{n_train}:{len(order)}"} if n_train < len(order) else {})},
        "data_path": DATA_PATH, "video_path": None, "features": features,
    }
    stats = {name: _stats(data[name]) for name in features}
    root = Path(root)
    with atomic_path(root) as tmp:
        (tmp / "meta").mkdir(parents=True)
        (tmp / "meta" / "info.json").write_text(json.dumps(info, indent=4))
        (tmp / "meta" / "stats.json").write_text(json.dumps(stats, indent=4))
        path = tmp / DATA_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True)
        pq.write_table(pa.table({name: column(name) for name in features}), path)
        path = tmp / EPISODES_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True)
        pq.write_table(pa.Table.from_pylist(ep_rows), path)
        # pandas reads this as a frame indexed by the task text, with a task_index column (LeRobot's load_tasks)
        pandas_meta = {"index_columns": ["task"], "column_indexes": [], "columns": [
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": None},
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None}]}
        tasks = pa.table({"task_index": pa.array([0], pa.int64()), "task": pa.array([instruction], pa.string())})
        pq.write_table(tasks.replace_schema_metadata({"pandas": json.dumps(pandas_meta)}), tmp / "meta" / "tasks.parquet")
    return root


def main(argv: list[str] | None = None) -> Path:
    """Command line: export the finalized set in a demonstration folder."""
    parser = argparse.ArgumentParser(prog="python -m ssm_imitation.data.lerobot",
                                     description="Export a demonstration set as a LeRobot v3.0 dataset.")
    parser.add_argument("folder", help="demonstration folder (data.root/<task>-<hash>)")
    parser.add_argument("out", help="dataset folder to write (the LeRobotDataset root)")
    parser.add_argument("--horizon", type=int, default=1, help="action = the leader this many model steps ahead")
    args = parser.parse_args(argv)
    path = export_lerobot(load_demos(args.folder), args.out, horizon=args.horizon)
    print(path)
    return path


if __name__ == "__main__":
    main()
