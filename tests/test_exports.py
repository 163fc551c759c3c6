"""Datasets for the ecosystem, on a really collected set: the store's `action` and `sim_state`,
the robomimic export (next_obs, states, model_file, env_args that rebuild the env; robomimic's own
loader where it is installed), the LeRobot v3.0 export (LeRobot's loader where installed), and a
set of the old schema refused with a clear error."""

from __future__ import annotations

import importlib.util
import json
import sys
import types

import h5py
import numpy as np
import pytest
import robosuite
import torch

import ssm_imitation.envs  # noqa: F401  (registers the task envs)
from ssm_imitation.config import compose
from ssm_imitation.data import DatasetError, action_from, demo_folder, load_demos
from ssm_imitation.data.batching import make_batch
from ssm_imitation.data.lerobot import export_lerobot
from ssm_imitation.data.robomimic import export_robomimic
from ssm_imitation.keys import ACTION, FOLLOWER, LEADER, OBJECTS, POS, SIM_STATE, TORQUE

LOW_DIM = ["robot0_follower_pos", "robot0_follower_torque", "object"]


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    from ssm_imitation.teleop.collection import collect

    cfg = compose(["task=cup_placing", "collect.n_demos=2", "collect.n_train=1", "collect.pictures=false",
                   f"data.root={tmp_path_factory.mktemp('demos')}"])
    folder = demo_folder(cfg.data.root, cfg.task, cfg.collect, cfg.bilateral, seed=0)
    return load_demos(collect(cfg.task, cfg.collect, cfg.bilateral, folder, seed=0))


def test_store_holds_the_training_target_and_mujoco_states(demos):
    ep = demos.episodes()[0]
    assert torch.equal(ep[ACTION], torch.cat([ep[LEADER, POS], ep[LEADER, TORQUE]], -1))
    assert torch.equal(ep[ACTION], action_from(ep))
    batch = make_batch([ep], horizon=1)  # the trainer's target is the stored action one step ahead
    assert torch.equal(batch.target[0, : ep.shape[0] - 1], ep[ACTION][1:])
    state = ep[SIM_STATE]
    assert state.dtype == torch.float64 and state.shape == (ep.shape[0], 32)  # time, qpos [16], qvel [15]
    np.testing.assert_allclose(state[:, 0].numpy(), np.arange(ep.shape[0]) * 0.1, atol=1e-9)  # MuJoCo time (s)
    cup_qpos = state[:, 1 + 9: 1 + 16]  # the cup's free joint after arm (7) and fingers (2)
    np.testing.assert_allclose(cup_qpos.numpy(), ep[OBJECTS, "cup"].double().numpy(), atol=1e-6)


def test_old_schema_is_refused_with_the_way_out(demos, tmp_path):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(demos.folder, old)
    meta = json.loads((old / "meta.json").read_text())
    (old / "meta.json").write_text(json.dumps({**meta, "schema_version": 1}))
    with pytest.raises(DatasetError, match="schema version 1, this code reads 2 .version 2 added 'action' and "
                                           "'sim_state'.; collect the set again"):
        load_demos(old)


def test_robomimic_layout(demos, tmp_path):
    path = export_robomimic(demos, tmp_path / "cup.hdf5")
    with h5py.File(path, "r") as f:
        data = f["data"]
        args = json.loads(data.attrs["env_args"])
        assert args["env_name"] == "CupPlacing" and args["type"] == 1 and args["env_version"] == robosuite.__version__
        assert data.attrs["total"] == sum(e["length"] - 1 for e in demos.meta["episodes"])
        for i, ep in enumerate(demos.episodes()):
            g = data[f"demo_{i}"]
            n = ep.shape[0] - 1
            assert g.attrs["num_samples"] == n and "<mujoco" in g.attrs["model_file"]
            assert sorted(g["obs"]) == sorted(g["next_obs"]) == sorted([*LOW_DIM, "robot0_follower_vel"])
            np.testing.assert_array_equal(g["obs/robot0_follower_pos"][:], ep[FOLLOWER, POS][:n].numpy())
            np.testing.assert_array_equal(g["next_obs/robot0_follower_pos"][:], ep[FOLLOWER, POS][1:].numpy())
            np.testing.assert_array_equal(g["actions"][:], ep[ACTION][1:].numpy())  # horizon 1: the leader 100 ms on
            np.testing.assert_array_equal(g["states"][:], ep[SIM_STATE][:n].numpy())
            assert g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0
            assert g["rewards"][-1] == 1.0 and g["rewards"][:-1].sum() == 0  # collected demos succeed
        assert [s.decode() for s in f["mask/train"][:]] == [f"demo_{i}" for i in demos.indices("train")]
        # env_args rebuild the env; model_file is the episode's scene (the per-trial target position
        # and frictions, as a reset with the episode's seed draws them; not the item's mass scale, see
        # data/robomimic.py); states replay it
        env = robosuite.make(args["env_name"], **args["env_kwargs"])
        seeded = robosuite.make(args["env_name"], **args["env_kwargs"])
        for i in demos.indices():
            g = data[f"demo_{i}"]
            seeded.reset(seed=demos.meta["episodes"][i]["seed"])
            env.reset_from_xml_string(g.attrs["model_file"])  # what robomimic's reset_to({"model": ...}) does
            for field in ("body_pos", "geom_friction"):
                np.testing.assert_allclose(getattr(env.sim.model, field), getattr(seeded.sim.model, field), atol=1e-5)
            env.sim.set_state_from_flattened(g["states"][-1])
            env.sim.forward()
            assert env._check_success()
            obs = env._get_observations(force_update=True)
            np.testing.assert_allclose(obs["object-state"], g["obs/object"][-1], atol=1e-6)


def test_robomimic_loads_it(demos, tmp_path):
    if importlib.util.find_spec("robomimic") is None:
        pytest.skip("robomimic is not installed (it pins another torch; `pip install --no-deps robomimic`)")
    sys.modules.setdefault("mujoco_py", types.SimpleNamespace(  # robomimic 0.3.0 (PyPI) imports it for one
        builder=types.SimpleNamespace(MujocoException=Exception)))  # exception type; robomimic 0.5 does not
    import robomimic.utils.env_utils as EnvUtils
    import robomimic.utils.obs_utils as ObsUtils
    from robomimic.utils.dataset import SequenceDataset

    path = export_robomimic(demos, tmp_path / "cup.hdf5")
    ObsUtils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": LOW_DIM}})
    ds = SequenceDataset(hdf5_path=str(path), obs_keys=LOW_DIM, dataset_keys=("actions", "rewards", "dones"),
                         load_next_obs=True, seq_length=10, pad_seq_length=True, hdf5_cache_mode="low_dim",
                         filter_by_attribute="train")
    item = ds[0]
    assert item["actions"].shape == (10, 16) and item["next_obs"]["object"].shape == (10, 7)
    with h5py.File(path, "r") as f:
        env = EnvUtils.create_env_from_metadata(env_meta=json.loads(f["data"].attrs["env_args"]), render=False,
                                                render_offscreen=False, use_image_obs=False)
        g = f["data/demo_0"]
        obs = env.reset_to({"states": g["states"][0], "model": g.attrs["model_file"]})
        assert set(LOW_DIM) <= set(obs)  # the dataset's keys are the env wrapper's
        np.testing.assert_allclose(obs["object"], g["obs/object"][0], atol=1e-6)
        env.reset_to({"states": g["states"][-1]})
        assert env.is_success()["task"]


def test_lerobot_layout(demos, tmp_path):
    pq = pytest.importorskip("pyarrow.parquet", reason="the LeRobot export needs pyarrow (extra 'lerobot')")
    root = export_lerobot(demos, tmp_path / "lerobot")
    info = json.loads((root / "meta/info.json").read_text())
    n = [e["length"] - 1 for e in demos.meta["episodes"]]
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10 and info["robot_type"] == "crane_x7"
    assert info["total_episodes"] == 2 and info["total_frames"] == sum(n) and info["splits"] == {"train": "0:1",
                                                                                                    "test": "1:2"}
    for key in ("observation.state", "action", "episode_index", "frame_index", "timestamp", "next.done", "index",
                "task_index"):
        assert key in info["features"]
    assert info["features"]["action"]["shape"] == [16] and info["features"]["action"]["names"][8] == "leader.joint1.torque"
    table = pq.read_table(root / info["data_path"].format(chunk_index=0, file_index=0)).to_pydict()
    assert sorted(table) == sorted(info["features"])
    train_ep = demos.episodes()[demos.indices("train")[0]]
    rows = [i for i, e in enumerate(table["episode_index"]) if e == 0]
    np.testing.assert_array_equal(np.array([table["action"][i] for i in rows]), train_ep[ACTION][1:].numpy())
    np.testing.assert_allclose([table["timestamp"][i] for i in rows], np.arange(len(rows)) * 0.1, atol=1e-6)
    assert [table["next.done"][i] for i in rows] == [False] * (len(rows) - 1) + [True]
    assert table["index"] == list(range(sum(n)))
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    assert episodes["dataset_to_index"] == list(np.cumsum([n[i] for i in demos.indices("train") + demos.indices("test")]))
    assert episodes["source_episode"] == demos.indices("train") + demos.indices("test")
    stats = json.loads((root / "meta/stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["mean"], np.array(table["action"]).mean(0), rtol=1e-5)
    tasks = pq.read_table(root / "meta/tasks.parquet").to_pydict()
    assert tasks["task_index"] == [0] and tasks["task"][0].startswith("Grasp the empty cup")


def test_lerobot_loads_it(demos, tmp_path):
    if importlib.util.find_spec("lerobot") is None:
        pytest.skip("lerobot is not installed (it pins another torch)")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = export_lerobot(demos, tmp_path / "lerobot")
    ds = LeRobotDataset("local/cup_placing", root=root, delta_timestamps={"action": [0.0, 0.1, 0.2]})
    assert ds.num_episodes == 2 and ds.fps == 10
    item = ds[0]
    assert item["observation.state"].shape == (16,) and item["action"].shape == (3, 16)
    train_ep = demos.episodes()[demos.indices("train")[0]]
    torch.testing.assert_close(item["action"], train_ep[ACTION][1:4])
    assert item["task"].startswith("Grasp the empty cup")
