"""Demonstration store: schema checks, atomic episodes, resume after a kill, replay slices, export."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from tensordict import TensorDict

from ssm_imitation.config import compose
from ssm_imitation.data import (
    DatasetError,
    EpisodeWriter,
    collection_meta,
    demo_folder,
    finalize,
    is_finalized,
    load_demos,
    make_replay_buffer,
    action_from,
    observation_from,
)
from ssm_imitation.files import atomic_write_json, remove_stale_tmp, tmp_sibling
from ssm_imitation.data.robomimic import export_robomimic
from ssm_imitation.data.robomimic import main as export_main
from ssm_imitation.keys import (
    ACTION,
    DONE,
    EPISODE,
    FOLLOWER,
    IS_INIT,
    LEADER,
    NEXT,
    OBJECTS,
    OBSERVATION,
    POS,
    SIM_STATE,
    TIME,
    TORQUE,
    TRUNCATED,
    VEL,
)
from ssm_imitation.robot.limits import axis_limits
from ssm_imitation.seeding import derive_seed, numpy_rng

N_DEMOS, N_TRAIN = 6, 4
OBJECT = "cup"
STATE_DIM = 32  # MuJoCo state width of the cup task: time, qpos [16], qvel [15]


@pytest.fixture(scope="module")
def cfg():
    return compose(["task=cup_placing", f"collect.n_demos={N_DEMOS}", f"collect.n_train={N_TRAIN}"])


def meta_of(cfg, seed=0):
    return collection_meta(cfg.task, cfg.collect, cfg.bilateral, seed=seed, sim_dt=0.002)


def make_episode(index: int, length: int, seed: int, period: float = 0.1, obs_signals=("pos", "torque"),
                 objects=(OBJECT,)) -> TensorDict:
    """A synthetic episode with the schema's keys and shapes (random signals the robot can produce:
    angles uniform in the joint ranges, torques within the servo limits)."""
    g = torch.Generator().manual_seed(seed)
    lim = axis_limits()
    low, high = torch.tensor(lim.angle_low).float(), torch.tensor(lim.angle_high).float()
    td = TensorDict({}, batch_size=[length])
    for side in (FOLLOWER, LEADER):
        td.set((side, POS), low + (high - low) * torch.rand(length, 8, generator=g))
        td.set((side, VEL), torch.randn(length, 8, generator=g))
        td.set((side, TORQUE), torch.tensor(lim.torque).float() * (2 * torch.rand(length, 8, generator=g) - 1))
    td.set(OBSERVATION, observation_from(td, obs_signals))
    td.set(ACTION, action_from(td))
    td.set(SIM_STATE, torch.randn(length, STATE_DIM, generator=g, dtype=torch.float64))
    td.set(EPISODE, torch.full((length,), index, dtype=torch.int64))
    td.set(TIME, (torch.arange(length, dtype=torch.float64) * period).float().unsqueeze(-1))
    flag = torch.zeros(length, 1, dtype=torch.bool)
    td.set(IS_INIT, flag.clone().index_fill_(0, torch.tensor([0]), True))
    td.set((NEXT, DONE), flag.clone().index_fill_(0, torch.tensor([length - 1]), True))
    td.set((NEXT, TRUNCATED), flag.clone())
    for name in objects:
        td.set((OBJECTS, name), torch.randn(length, 7, generator=g))
    return td


def length_of(i: int) -> int:
    return 30 + 7 * i


def info_of(i: int) -> dict:
    return {"seed": derive_seed(0, "collect", i), "success": True, "failure_kind": None, "attempts": 1 + i % 2}


def collect(folder, cfg_or_meta, seed=0, indices=range(N_DEMOS)) -> EpisodeWriter:
    """Write the synthetic episodes `indices`; returns the (closed) writer."""
    meta = cfg_or_meta if isinstance(cfg_or_meta, dict) else meta_of(cfg_or_meta, seed)
    with EpisodeWriter(folder, meta) as writer:
        for i in indices:
            writer.write(i, make_episode(i, length_of(i), seed=i), info_of(i))
    return writer


@pytest.fixture
def finished(tmp_path, cfg):
    folder = tmp_path / "set"
    collect(folder, cfg)
    return finalize(folder)


def test_round_trip_keeps_episodes_meta_and_seeded_split(tmp_path, cfg, finished):
    demos = load_demos(finished, expect={"task": {"name": "cup_placing", "control_period": 0.1},
                                         "collect": {"obs_signals": ["pos", "torque"]}})
    assert demos.td.batch_size[0] == sum(length_of(i) for i in range(N_DEMOS)) == demos.meta["n_steps"]
    for i, ep in enumerate(demos.episodes()):
        assert (ep == make_episode(i, length_of(i), seed=i)).all()
    m = demos.meta
    assert m["rates"] == {"sim_dt": 0.002, "control_period": 0.1}
    import mujoco

    assert m["software"]["mujoco"] == mujoco.__version__ and set(m["software"]) >= {"robosuite", "numpy", "torch"}
    assert [e["attempts"] for e in m["episodes"]] == [info_of(i)["attempts"] for i in range(N_DEMOS)]
    assert all(e["success"] for e in m["episodes"]) and m["objects"] == [OBJECT]
    train, test = demos.indices("train"), demos.indices("test")
    assert len(train) == N_TRAIN == m["n_train"] and sorted(train + test) == list(range(N_DEMOS))
    flat = demos.split("train")
    assert flat.batch_size[0] == sum(length_of(i) for i in train)
    assert set(flat.get(EPISODE).unique().tolist()) == set(train)
    assert finalize(finished) == finished  # finalizing again is a no-op

    # The split is fixed by the seed: same seed, same split; the seed does change it.
    again = finalize(collect(tmp_path / "again", cfg).folder)
    assert load_demos(again).meta["split"] == m["split"]
    splits = set()
    for seed in range(1, 4):
        folder = tmp_path / f"seed{seed}"
        collect(folder, cfg, seed=seed)
        splits.add(tuple(load_demos(finalize(folder)).indices("test")))
    assert len(splits) > 1


def test_demo_folder_depends_on_task_collection_and_seed(tmp_path, cfg):
    base = demo_folder(tmp_path, cfg.task, cfg.collect, cfg.bilateral, seed=0)
    assert base == demo_folder(str(tmp_path), cfg.task, cfg.collect, cfg.bilateral, seed=0)
    assert base.parent == tmp_path and base.name.startswith("cup_placing-")
    other = compose(["task=cup_placing", "collect.n_demos=7", f"collect.n_train={N_TRAIN}"])
    gains = compose(["task=cup_placing", f"collect.n_demos={N_DEMOS}", f"collect.n_train={N_TRAIN}",
                     "bilateral.kp=300"])
    names = {base,
             demo_folder(tmp_path, other.task, other.collect, other.bilateral, seed=0),
             demo_folder(tmp_path, gains.task, gains.collect, gains.bilateral, seed=0),
             demo_folder(tmp_path, cfg.task, cfg.collect, cfg.bilateral, seed=1)}
    assert len(names) == 4


def _set(key, value):
    def edit(td):
        td.set(key, value(td))
        return td
    return edit


BAD_EPISODES = {
    "dtype": (_set((FOLLOWER, POS), lambda td: td.get((FOLLOWER, POS)).double()), "follower/pos is"),
    "shape": (_set((LEADER, TORQUE), lambda td: torch.zeros(td.shape[0], 7)), "leader/torque is"),
    "missing key": (lambda td: td.exclude((NEXT, TRUNCATED)), r"missing \['next/truncated'\]"),
    "extra key": (_set("reward", lambda td: torch.zeros(td.shape[0], 1)), r"unexpected \['reward'\]"),
    "episode index": (_set(EPISODE, lambda td: torch.full_like(td.get(EPISODE), 5)), "holds \\[5\\]"),
    "is_init": (_set(IS_INIT, lambda td: torch.ones_like(td.get(IS_INIT))), "first step only"),
    "done": (_set((NEXT, DONE), lambda td: torch.zeros_like(td.get((NEXT, DONE)))), "last step only"),
    "truncated": (_set((NEXT, TRUNCATED), lambda td: td.get(IS_INIT).clone()), "truncated"),
    "time base": (_set(TIME, lambda td: td.get(TIME) * 0.5), "control_period"),
    "nan": (_set((LEADER, POS), lambda td: td.get((LEADER, POS)).index_fill(0, torch.tensor([3]), float("nan"))),
            "non-finite"),
    "observation": (_set(OBSERVATION, lambda td: torch.cat([td.get((FOLLOWER, POS)), td.get((LEADER, TORQUE))], -1)),
                    "follower signals"),
    "2-d batch": (lambda td: td.reshape(2, -1), "batch size"),
    "absurd torque": (_set((LEADER, TORQUE), lambda td: td.get((LEADER, TORQUE)).index_put(
        (torch.tensor([5]), torch.tensor([1])), torch.tensor(50_000.0))),
        r"leader/torque of axis 2 is 50000 N\*m at step 5 of episode 0, outside \[-15.9, 15.9\] N\*m "
        r"\(1.5 x its servo limit\)"),
    "angle past the joint range": (_set((FOLLOWER, POS), lambda td: td.get((FOLLOWER, POS)).index_put(
        (torch.tensor([7]), torch.tensor([3])), torch.tensor(0.2))),  # joint 4's range is [-2.7751, 0] rad
        r"follower/pos of axis 4 is 0.2 rad at step 7 of episode 0, outside \[-2.875, 0.1\] rad "
        r"\(its joint range widened by 0.1 rad\)"),
    "objects tensor": (lambda td: td.exclude(OBJECTS).set(OBJECTS, torch.zeros(td.shape[0], 7)), "one \\[7\\] pose"),
}


@pytest.mark.parametrize("name", list(BAD_EPISODES))
def test_writer_rejects_a_bad_episode_with_a_clear_message(tmp_path, cfg, name):
    edit, message = BAD_EPISODES[name]
    writer = EpisodeWriter(tmp_path / "set", meta_of(cfg))
    with pytest.raises(DatasetError, match=message):
        writer.write(0, edit(make_episode(0, 20, seed=0)), info_of(0))
    assert writer.done_indices() == []
    assert list(writer.episodes_dir.iterdir()) == []  # nothing half-written is left


def test_values_within_the_margins_pass(tmp_path, cfg):
    lim = axis_limits()
    td = make_episode(0, 20, seed=0)
    pos, tau = td.get((FOLLOWER, POS)).clone(), td.get((LEADER, TORQUE)).clone()
    pos[3] = torch.tensor(lim.angle_high + 0.099).float()  # just past each range, inside the margin
    tau[4] = torch.tensor(-1.49 * lim.torque).float()
    td.set((FOLLOWER, POS), pos)
    td.set((LEADER, TORQUE), tau)
    td.set(OBSERVATION, observation_from(td, ("pos", "torque")))
    td.set(ACTION, action_from(td))
    EpisodeWriter(tmp_path / "set", meta_of(cfg)).write(0, td, info_of(0))


def _poke(file: Path, index: int, value: float) -> None:
    """Overwrite float32 number `index` of a memmapped tensor file in place."""
    data = np.fromfile(file, dtype=np.float32)
    data[index] = value
    data.tofile(file)


def test_an_absurd_value_on_disk_is_refused_when_the_set_is_rebuilt_and_when_it_is_loaded(finished):
    # rebuilding the set from an edited episode (finalize re-checks every episode)
    _poke(finished / "episodes" / "000002" / "leader" / "torque.memmap", 8 * 4 + 1, 50_000.0)
    (finished / "meta.json").unlink()
    with pytest.raises(DatasetError, match=r"episode 2: leader/torque of axis 2 is 50000 N\*m at step 4"):
        finalize(finished)
    assert not (finished / "meta.json").exists()
    # an edited flat set whose checksums were recomputed to match
    _poke(finished / "episodes" / "000002" / "leader" / "torque.memmap", 8 * 4 + 1, 0.5)
    _poke(finished / "episodes" / "000002" / "action.memmap", 16 * 4 + 8 + 1, 0.5)  # action = leader pos, torque
    finalize(finished)
    data = finished / "data" / "follower" / "pos.memmap"
    _poke(data, 8 * (length_of(0) + 3) + 3, 3.5)  # episode 1, step 3, joint 4
    meta = json.loads((finished / "meta.json").read_text())
    meta["files"]["follower/pos.memmap"] = {"bytes": data.stat().st_size,
                                            "sha256": hashlib.sha256(data.read_bytes()).hexdigest()}
    (finished / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetError, match=r"follower/pos of axis 4 is 3.5 rad at step 3 of episode 1, outside"):
        load_demos(finished)


def test_writer_rejects_bad_index_info_duplicates_and_other_objects(tmp_path, cfg):
    collect(tmp_path / "set", cfg, indices=[0])
    writer = EpisodeWriter(tmp_path / "set", meta_of(cfg))
    with pytest.raises(DatasetError, match="already written"):
        writer.write(0, make_episode(0, 20, seed=0), info_of(0))
    with pytest.raises(DatasetError, match="outside"):
        writer.write(N_DEMOS, make_episode(N_DEMOS, 20, seed=0), info_of(0))
    with pytest.raises(DatasetError, match="'success'"):
        writer.write(1, make_episode(1, 20, seed=1), {**info_of(1), "success": "yes"})
    with pytest.raises(DatasetError, match="episode 1 info is not plain JSON"):
        writer.write(1, make_episode(1, 20, seed=1), {**info_of(1), "grip": np.float32(0.5)})
    with pytest.raises(DatasetError, match="'attempts'"):
        writer.write(1, make_episode(1, 20, seed=1), {k: v for k, v in info_of(1).items() if k != "attempts"})
    with pytest.raises(DatasetError, match="objects/box"):
        writer.write(1, make_episode(1, 20, seed=1, objects=(OBJECT, "box")), info_of(1))
    assert writer.done_indices() == [0]


def test_resume_with_other_metadata_and_early_finalize_are_rejected(tmp_path, cfg):
    folder = tmp_path / "set"
    collect(folder, cfg, indices=[0, 2])
    with pytest.raises(DatasetError, match=r"differs at \['seed'\]"):
        EpisodeWriter(folder, meta_of(cfg, seed=1))
    other_mujoco = {**meta_of(cfg), "software": {**meta_of(cfg)["software"], "mujoco": "0.0.1"}}
    with pytest.raises(DatasetError, match=r"differs at \['software.mujoco'\]"):  # another physics
        EpisodeWriter(folder, other_mujoco)
    with EpisodeWriter(folder, meta_of(cfg)) as writer:  # the refused writer released the folder
        assert writer.done_indices() == [0, 2]
    with pytest.raises(DatasetError, match="closed"):
        writer.write(1, make_episode(1, 20, seed=1), info_of(1))
    with pytest.raises(DatasetError, match=r"2 of 6 episodes finished, missing \[1, 3, 4, 5\]"):
        finalize(folder)
    with pytest.raises(DatasetError, match="not finalized"):
        load_demos(folder)
    with pytest.raises(DatasetError, match="no demonstration set"):
        load_demos(tmp_path / "nothing")
    with pytest.raises(DatasetError, match="n_train"):
        EpisodeWriter(tmp_path / "bad", {**meta_of(cfg), "collect": {**meta_of(cfg)["collect"], "n_train": 9}})


def _tensor_file(folder: Path, rel="follower/pos.memmap") -> Path:
    path = folder / "data" / rel
    assert path.is_file()
    return path


def test_load_rejects_truncated_corrupt_and_missing_files(finished):
    path = _tensor_file(finished)
    original = path.read_bytes()
    path.write_bytes(original[: len(original) // 2])
    with pytest.raises(DatasetError, match=f"file {path} has .* bytes.*truncated"):
        load_demos(finished)
    flipped = bytearray(original)
    flipped[100] ^= 0xFF
    path.write_bytes(bytes(flipped))
    with pytest.raises(DatasetError, match=f"file {path} is corrupt"):
        load_demos(finished)
    path.unlink()
    with pytest.raises(DatasetError, match=r"files do not match the schema \(missing \['follower/pos'\], unexpected \[\]\)"):
        load_demos(finished)


def _edit_meta(folder: Path, edit) -> None:
    meta = json.loads((folder / "meta.json").read_text())
    edit(meta)
    (folder / "meta.json").write_text(json.dumps(meta))


def _rewrite_checksums(folder: Path) -> None:
    """Recompute meta.json's file records as someone who edits the set would."""
    data = folder / "data"
    _edit_meta(folder, lambda m: m.update(files={
        str(p.relative_to(data)): {"bytes": p.stat().st_size, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
        for p in sorted(data.rglob("*")) if p.is_file()}))


class RunsCode:
    """A value whose unpickling runs a shell command (what a hostile set would carry)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def _add_pickled_leaf(folder: Path, marker: Path, n: int) -> None:
    """A NonTensorData leaf `evil` in the memmapped TensorDict at `folder`, as tensordict writes it."""
    from tensordict import NonTensorData

    tmp = folder.parent / f".{folder.name}.evil"
    TensorDict({"evil": NonTensorData(RunsCode(marker), batch_size=[n])}, [n]).memmap(prefix=tmp)
    os.replace(tmp / "evil", folder / "evil")
    layout = json.loads((folder / "meta.json").read_text())
    layout["evil"] = {"type": "NonTensorData"}
    (folder / "meta.json").write_text(json.dumps(layout))


def test_a_set_carrying_a_pickle_is_refused_and_nothing_of_it_runs(finished, tmp_path):
    """A NonTensorData leaf whose unpickling runs a command, in the flat set (checksums rewritten)
    and in a finished episode (rebuilt by finalize): refused naming the file, the command never runs."""
    marker = tmp_path / "ran"
    _add_pickled_leaf(finished / "data", marker, json.loads((finished / "meta.json").read_text())["n_steps"])
    _rewrite_checksums(finished)
    with pytest.raises(DatasetError, match=r"data: files do not match the schema \(missing \[\], unexpected "
                                           r"\['evil', 'evil/meta.json', 'evil/other.pickle'\]\)"):
        load_demos(finished)
    assert not marker.exists()
    (finished / "meta.json").unlink()
    _add_pickled_leaf(finished / "episodes" / "000003", marker, length_of(3))
    with pytest.raises(DatasetError, match=r"000003: files do not match the schema .*'evil/other.pickle'"):
        finalize(finished)
    assert not marker.exists() and not (finished / "meta.json").exists()


def test_observation_and_action_are_checked_on_load(finished):
    """1e6 N*m in one action value, or an observation angle off the robot, checksums rewritten."""
    action = finished / "data" / "action.memmap"
    original = action.read_bytes()
    _poke(action, 16 * (length_of(0) + 2) + 8 + 3, 1e6)  # episode 1, step 2, torque of axis 4
    _rewrite_checksums(finished)
    with pytest.raises(DatasetError, match=r"action \(torque part\) of axis 4 is 1e\+06 N\*m at step 2 of episode 1"):
        load_demos(finished)
    action.write_bytes(original)
    _poke(finished / "data" / "observation.memmap", 16 * 5 + 1, 9.0)  # episode 0, step 5, angle of axis 2
    _rewrite_checksums(finished)
    with pytest.raises(DatasetError, match=r"observation \(pos part\) of axis 2 is 9 rad at step 5 of episode 0"):
        load_demos(finished)


def test_a_file_of_the_wrong_length_is_refused_and_never_changed(finished):
    path = finished / "data" / "observation.memmap"
    path.write_bytes(path.read_bytes()[:-64])  # one step short
    _rewrite_checksums(finished)
    before = path.read_bytes()
    with pytest.raises(DatasetError, match=f"file {path} has {len(before)} bytes, the schema needs {len(before) + 64}"):
        load_demos(finished)
    assert path.read_bytes() == before  # not extended


def test_the_loaded_set_is_read_only(finished):
    demos = load_demos(finished)
    with pytest.raises(RuntimeError, match="locked"):
        demos.td.set(OBSERVATION, torch.zeros_like(demos.td.get(OBSERVATION)))
    with pytest.raises(RuntimeError, match="locked"):
        demos.td.set("reward", torch.zeros(demos.td.shape[0]))
    files = {p: p.read_bytes() for p in (finished / "data").rglob("*.memmap")}
    demos.td.get((FOLLOWER, POS)).fill_(0.0)  # an in-place write changes this process's copy only
    demos.episodes()[1].get(ACTION)[0] += 1.0
    assert all(p.read_bytes() == b for p, b in files.items())
    assert (load_demos(finished).td.get((FOLLOWER, POS)) != 0).any()


def test_load_rejects_mismatched_metadata(finished, cfg):
    load_demos(finished, expect={"task": cfg.task, "collect": cfg.collect, "bilateral": cfg.bilateral})
    other = compose(["task=cup_placing", "task.max_duration=30"])
    with pytest.raises(DatasetError, match="'task.max_duration' is 22.0, expected 30"):
        load_demos(finished, expect={"task": other.task})
    with pytest.raises(DatasetError, match="'task.name' is 'cup_placing', expected 'case_loading'"):
        load_demos(finished, expect={"task": {"name": "case_loading"}})
    with pytest.raises(DatasetError, match="'task.control_period' is 0.1, expected 0.025"):
        load_demos(finished, expect={"task": {"control_period": 0.025}})
    with pytest.raises(DatasetError, match="collect.obs_signals"):
        load_demos(finished, expect={"collect": {"obs_signals": ["pos", "vel"]}})
    _edit_meta(finished, lambda m: m["episodes"][2].update(length=m["episodes"][2]["length"] + 1))
    with pytest.raises(DatasetError, match="episode lengths sum to"):
        load_demos(finished)
    _edit_meta(finished, lambda m: m["episodes"][2].update(length=m["episodes"][2]["length"] - 1))
    load_demos(finished)
    _edit_meta(finished, lambda m: m.update(objects=["box"]))
    with pytest.raises(DatasetError, match=r"missing \['objects/box'\], unexpected \['objects/cup.memmap'\]"):
        load_demos(finished)
    _edit_meta(finished, lambda m: m.update(schema_version=99))
    with pytest.raises(DatasetError, match="schema version 99"):
        load_demos(finished)
    (finished / "meta.json").write_text("{not json")
    with pytest.raises(DatasetError, match="meta.json"):
        load_demos(finished)


def test_replay_buffer_slices_never_cross_episodes(finished, tmp_path):
    demos = load_demos(finished)
    torch.manual_seed(0)
    slice_len, batch = 12, 8
    rb = make_replay_buffer(demos.td, slice_len, batch, scratch_dir=tmp_path / "rb")
    starts = {e["index"]: e["start"] for e in demos.meta["episodes"]}
    seen = set()
    for _ in range(30):
        sample = rb.sample().reshape(batch, slice_len)
        for row in sample:
            ep = row.get(EPISODE)
            assert (ep == ep[0]).all(), "a slice crossed an episode boundary"
            k0 = int(torch.round(row.get(TIME)[0, 0] / 0.1))
            source = demos.td[starts[int(ep[0])] + k0: starts[int(ep[0])] + k0 + slice_len]
            assert torch.equal(row.get(OBSERVATION), source.get(OBSERVATION))  # consecutive steps, as stored
            assert row.get(IS_INIT)[0] and not row.get(IS_INIT)[1:].any()  # a slice starts a trajectory
            seen.add(int(ep[0]))
    assert seen == set(range(N_DEMOS))


def test_robomimic_export_layout_read_by_h5py(finished, tmp_path):
    """On synthetic episodes (their MuJoCo states are random: no model_file); the real-set checks,
    robomimic's own loader included, are in test_exports.py."""
    demos = load_demos(finished)
    path = export_robomimic(demos, tmp_path / "demos.hdf5", model_files=False)
    assert not list(tmp_path.glob(".demos.hdf5.*"))
    with h5py.File(path, "r") as f:
        data = f["data"]
        env_args = json.loads(data.attrs["env_args"])
        assert env_args["env_name"] == "CupPlacing" and env_args["ssm_imitation"]["task"]["name"] == "cup_placing"
        assert env_args["env_kwargs"]["task_cfg"] == demos.meta["task"] and env_args["env_kwargs"]["control_freq"] == 10
        assert data.attrs["total"] == demos.meta["n_steps"] - N_DEMOS  # horizon 1: one sample less per episode
        for i, ep in enumerate(demos.episodes()):
            g = data[f"demo_{i}"]
            n = ep.shape[0] - 1
            assert g.attrs["num_samples"] == n == g["actions"].shape[0] and "model_file" not in g.attrs
            assert sorted(g["obs"].keys()) == ["object", "robot0_follower_pos", "robot0_follower_torque",
                                               "robot0_follower_vel"]
            np.testing.assert_array_equal(g["obs/robot0_follower_torque"][:], ep.get((FOLLOWER, TORQUE))[:n].numpy())
            np.testing.assert_array_equal(g["next_obs/robot0_follower_torque"][:], ep.get((FOLLOWER, TORQUE))[1:].numpy())
            np.testing.assert_array_equal(g["obs/object"][:], ep.get((OBJECTS, OBJECT))[:n].numpy())
            np.testing.assert_array_equal(g["actions"][:, :8], ep.get((LEADER, POS))[1:].numpy())
            np.testing.assert_array_equal(g["actions"][:, 8:], ep.get((LEADER, TORQUE))[1:].numpy())
            np.testing.assert_array_equal(g["states"][:], ep.get(SIM_STATE)[:n].numpy())
            assert g["dones"][-1] == 1 and g["dones"][:-1].sum() == 0 and g["rewards"][-1] == 1.0
        assert sorted(f["mask/train"][:].astype(str)) == sorted(f"demo_{i}" for i in demos.indices("train"))
        assert sorted(f["mask/valid"][:].astype(str)) == sorted(f"demo_{i}" for i in demos.indices("test"))
    same_step = export_main([str(finished), str(tmp_path / "h0.hdf5"), "--horizon", "0", "--no-model-files"])
    with h5py.File(same_step, "r") as f:
        ep = demos.episodes()[0]
        g = f["data/demo_0"]
        assert g.attrs["num_samples"] == ep.shape[0]
        np.testing.assert_array_equal(g["actions"][:, :8], ep.get((LEADER, POS)).numpy())
        next_pos = g["next_obs/robot0_follower_pos"][:]  # the last sample repeats its observation
        np.testing.assert_array_equal(next_pos, ep.get((FOLLOWER, POS))[[*range(1, ep.shape[0]), ep.shape[0] - 1]].numpy())


def test_action_must_be_the_leader_signals(cfg, tmp_path):
    with EpisodeWriter(tmp_path / "set", meta_of(cfg)) as writer:
        bad = make_episode(0, 20, seed=0)
        bad.set(ACTION, bad.get(ACTION) + 0.01)  # inside the envelope, not the leader signals
        with pytest.raises(DatasetError, match="'action' is not the leader signals \\['pos', 'torque'\\] concatenated"):
            writer.write(0, bad, info_of(0))
        writer.write(0, make_episode(0, 20, seed=0), info_of(0))
        wide = make_episode(1, 20, seed=1)
        wide.set(SIM_STATE, torch.zeros(20, STATE_DIM + 1, dtype=torch.float64))
        with pytest.raises(DatasetError, match="sim_state is \\[20, 33\\] torch.float64, expected \\[20, 32\\]"):
            writer.write(1, wide, info_of(1))


CHILD = """
import json, os, sys, time
sys.path.insert(0, {tests!r})
from test_dataset import collect
meta = json.loads({meta!r})
real_replace = os.replace
def replace(src, dst):
    if os.path.isdir(src) and os.path.basename(dst) == "{block:06d}":  # episode folder about to appear
        open({marker!r}, "w").close()
        time.sleep(600)
    real_replace(src, dst)
os.replace = replace
collect({folder!r}, meta)
"""


def test_kill_mid_write_keeps_finished_episodes_and_resumes(tmp_path, cfg):
    folder, marker, block = tmp_path / "set", tmp_path / "blocked", 3
    script = CHILD.format(tests=str(Path(__file__).parent), block=block, marker=str(marker), folder=str(folder),
                          meta=json.dumps(meta_of(cfg)))
    child = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert child.poll() is None, child.stderr.read().decode()
            assert time.monotonic() < deadline, "the writer never reached episode 3"
            time.sleep(0.05)
        # Episode 3 is fully written in its temporary, not yet renamed: nothing half is visible.
        names = [p.name for p in (folder / "episodes").iterdir()]
        assert sorted(n for n in names if not n.startswith(".")) == ["000000", "000001", "000002"]
        assert any(n.startswith(".000003.") for n in names)
        # A second writer waits while the child holds the folder, and gets it when the child is killed.
        killer = threading.Timer(0.5, os.kill, (child.pid, signal.SIGKILL))
        killer.start()
        with EpisodeWriter(folder, meta_of(cfg)) as writer:  # resume: removes the dead writer's temporary
            assert child.wait(10) == -signal.SIGKILL  # the lock came free because the writer died
            done = writer.done_indices()
            assert done == [0, 1, 2]
            assert sorted(p.name for p in writer.episodes_dir.iterdir()) == ["000000", "000001", "000002"]
            for i in done:
                assert (TensorDict.load_memmap(writer.episodes_dir / f"{i:06d}") == make_episode(i, length_of(i), i)).all()
            with pytest.raises(DatasetError, match="already held by this process"):
                EpisodeWriter(folder, meta_of(cfg))
    finally:
        child.kill()
        child.wait()
    collect(folder, cfg, indices=[i for i in range(N_DEMOS) if i not in done])
    resumed = load_demos(finalize(folder))

    reference = load_demos(finalize(collect(tmp_path / "straight", cfg).folder))
    assert (resumed.td == reference.td).all()
    assert resumed.meta == reference.meta  # the same bytes on disk (file checksums included)


def test_interrupted_write_leaves_nothing_behind(tmp_path, cfg, monkeypatch):
    writer = EpisodeWriter(tmp_path / "set", meta_of(cfg))

    def interrupt(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupt)
    with pytest.raises(KeyboardInterrupt):
        writer.write(0, make_episode(0, 20, seed=0), info_of(0))
    monkeypatch.undo()
    assert list(writer.episodes_dir.iterdir()) == [] and writer.done_indices() == []
    assert not is_finalized(writer.folder)


def test_finalize_replaces_what_a_killed_finalize_left(tmp_path, cfg):
    folder = tmp_path / "set"
    collect(folder, cfg)
    (folder / "data").mkdir()
    (folder / "data" / "episode.memmap").write_bytes(b"left by a finalize killed before meta.json")
    demos = load_demos(finalize(folder))
    assert demos.td.batch_size[0] == sum(length_of(i) for i in range(N_DEMOS))


def test_atomic_json_and_stale_temporaries(tmp_path):
    path = atomic_write_json(tmp_path / "x.json", {"b": 1, "a": [1.5]})
    assert json.loads(path.read_text()) == {"a": [1.5], "b": 1}
    with pytest.raises(ValueError):
        atomic_write_json(path, {"a": float("nan")})
    assert json.loads(path.read_text()) == {"a": [1.5], "b": 1}  # a failed write keeps the old file
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    stale = tmp_path / f".x.json.{int(dead.stdout)}.abcd.tmp"
    stale.write_text("half")
    live = tmp_sibling(tmp_path / "y.json")
    live.write_text("in progress")
    assert remove_stale_tmp(tmp_path) == [stale]
    assert live.exists() and path.exists()
    assert remove_stale_tmp(tmp_path, any_owner=True) == [live] and path.exists()


def test_seeds_are_stable_across_processes_and_distinct_per_path():
    here = [derive_seed(7, "collect", 3, 0), derive_seed(7, "split")]
    code = ("from ssm_imitation.seeding import derive_seed; "
            "print(derive_seed(7, 'collect', 3, 0), derive_seed(7, 'split'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONHASHSEED": "123"}).stdout.split()
    assert [int(x) for x in out] == here
    seeds = {derive_seed(7, "collect", i, a) for i in range(20) for a in range(3)}
    seeds |= {derive_seed(s, "collect", 0, 0) for s in range(8, 20)} | {derive_seed(7, "train")}
    assert len(seeds) == 60 + 12 + 1 and all(0 <= s < 2**63 for s in seeds)
    assert np.array_equal(numpy_rng(7, "split").permutation(24), numpy_rng(7, "split").permutation(24))
    with pytest.raises(TypeError):
        derive_seed(7, 1.5)
