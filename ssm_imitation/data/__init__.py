"""Demonstration sets: schema, atomic on-disk store, TorchRL replay buffer, robomimic and LeRobot exports.

    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=cfg.seed)
    writer = EpisodeWriter(folder, collection_meta(cfg.task, cfg.collect, cfg.bilateral,
                                                   seed=cfg.seed, sim_dt=0.002))
    for i in range(cfg.collect.n_demos):
        if i not in writer.done_indices(): writer.write(i, episode_td, info)
    demos = load_demos(finalize(folder))
    rb = make_replay_buffer(demos.split("train"), slice_len=20, batch_size=6)

Exports for the ecosystem: `ssm_imitation.data.robomimic.export_robomimic` (robomimic's HDF5,
h5py) and `ssm_imitation.data.lerobot.export_lerobot` (LeRobot v3.0, pyarrow).
"""

from ssm_imitation.data.replay import make_replay_buffer
from ssm_imitation.data.schema import SCHEMA_VERSION, DatasetError, action_from, observation_from, step_schema
from ssm_imitation.data.store import (
    Demos,
    EpisodeWriter,
    collection_meta,
    demo_folder,
    finalize,
    finished_episodes,
    is_finalized,
    load_demos,
)

__all__ = [
    "SCHEMA_VERSION",
    "action_from",
    "DatasetError",
    "Demos",
    "EpisodeWriter",
    "collection_meta",
    "demo_folder",
    "finalize",
    "finished_episodes",
    "is_finalized",
    "load_demos",
    "make_replay_buffer",
    "observation_from",
    "step_schema",
]
