"""Demonstration sets on disk: one folder per task and collection config.

    <data.root>/<task name>-<hash>/
        collection.json    collection metadata given to `EpisodeWriter` (written once)
        episodes/000007/   one finished episode: memmapped TensorDict + info.json (appears atomically)
        data/              all episodes as one flat TensorDict (memmap), written by `finalize`
        meta.json          written last by `finalize`; its presence means the set is complete

A collection killed at any point keeps every finished episode and shows no half one (each episode
folder is written as a hidden temporary and renamed); `EpisodeWriter.done_indices()` says what to
skip on resume. `load_demos` checks the metadata, the checksums and sizes of every tensor file,
the tensors' layout against the schema and their values (finite, within the robot's joint ranges
and servo limits, `observation` and `action` included, see `schema.check_values`), and raises
`DatasetError` naming what is wrong; `EpisodeWriter.write` and `finalize` check each episode the
same way.

A set is data only, whatever its checksums say (anyone who edits a set can rewrite them): it is
read without tensordict's `load_memmap`, which unpickles non-tensor leaves. The reader
(`_schema_files`, `_map_tensors`) knows the files from the schema and the metadata: every file in
a memmapped folder must be one of the schema's tensors (`<key path>.memmap`, raw bytes), tensordict's
own `meta.json` layout files (never read) or the episode's `info.json`; anything else is refused
naming it before any byte of the folder is mapped. A tensor file whose size is not the schema's
(steps x row bytes) is refused before it is mapped, never extended; the files are mapped
privately, so nothing the loader or a user of `Demos.td` does ever reaches the disk.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import re
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict, TensorDictBase

from ssm_imitation.files import atomic_path, atomic_write_json, remove_stale_tmp
from ssm_imitation.files import LockHeld, hold_lock
from ssm_imitation.data.schema import (
    SCHEMA_VERSION,
    DatasetError,
    check_derived,
    check_episode,
    check_expected,
    check_layout,
    check_values,
    key_name,
    object_names,
    state_dim,
    step_schema,
)
from ssm_imitation.keys import EPISODE, IS_INIT, OBJECTS, SIM_STATE
from ssm_imitation.seeding import numpy_rng
from ssm_imitation.task_files import task_digest

COLLECTION_JSON = "collection.json"
META_JSON = "meta.json"
EPISODES_DIR = "episodes"
DATA_DIR = "data"
INFO_JSON = "info.json"
WRITER_LOCK = ".writer.lock"  # held by the one EpisodeWriter of a folder
FINALIZE_LOCK = ".finalize.lock"  # held while finalize writes data/ and meta.json
SPLITS = ("train", "test")
_EPISODE_DIR = re.compile(r"^\d{6}$")
# Fields every episode's info must carry, with their types.
INFO_FIELDS = {"seed": (int,), "success": (bool,), "failure_kind": (str, type(None)), "attempts": (int,)}
# Collection metadata every set must carry (dotted paths).
REQUIRED_META = ("schema_version", "seed", "task.name", "task.control_period", "collect.n_demos",
                 "collect.n_train", "collect.obs_signals", "rates.sim_dt", "rates.control_period")


def _plain(cfg, what: str = "metadata") -> dict:
    """A config subtree as plain JSON data (DictConfig resolved, tuples as lists)."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    try:
        return json.loads(json.dumps(cfg, allow_nan=False))
    except (TypeError, ValueError) as e:
        raise DatasetError(f"{what} is not plain JSON data: {e}") from e


def _get(meta: Mapping, dotted: str):
    node = meta
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise DatasetError(f"metadata has no {dotted!r}")
        node = node[part]
    return node


COLLECT_HOW = ("workers",)  # collect keys that change how a set is collected, not what it holds


def collection_identity(collect_cfg) -> dict:
    """The `collect` subtree as plain data without `COLLECT_HOW`: what decides the demonstrations
    (the set's folder and metadata, the train key)."""
    return {k: v for k, v in _plain(collect_cfg).items() if k not in COLLECT_HOW}


def demo_folder(data_root, task_cfg, collect_cfg, bilateral_cfg, *, seed: int | None = None) -> Path:
    """The folder of the demonstration set for this task and collection config (and seed, if given).

    Name: `<task name>-<12 hex>`, the hex a SHA-256 of the resolved subtrees, the digest of the task's
    files (`tasks/<task>/`: assets and operator plan) and the schema version.
    """
    task = _plain(task_cfg)
    ident = {"schema_version": SCHEMA_VERSION, "task": task, "collect": collection_identity(collect_cfg),
             "bilateral": _plain(bilateral_cfg), "seed": seed, "task_files": task_digest(task["name"])}
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:12]
    return Path(str(data_root)).expanduser() / f"{task['name']}-{digest}"


SOFTWARE = ("mujoco", "robosuite", "numpy", "numba", "torch")  # what a set's physics and recording depend on


def software_versions() -> dict[str, str]:
    """The installed versions of `SOFTWARE` (another MuJoCo gives other demonstrations)."""
    from importlib.metadata import version

    return {name: version(name) for name in SOFTWARE}


def collection_meta(task_cfg, collect_cfg, bilateral_cfg, *, seed: int, sim_dt: float) -> dict:
    """The collection metadata for `EpisodeWriter`: configs, root seed, rates (sim_dt, control period
    in s) and the versions of the libraries it was collected with (a resume must have the same)."""
    task = _plain(task_cfg)
    return {"schema_version": SCHEMA_VERSION, "task": task, "collect": collection_identity(collect_cfg),
            "bilateral": _plain(bilateral_cfg), "seed": int(seed),
            "rates": {"sim_dt": float(sim_dt), "control_period": float(task["control_period"])},
            "software": software_versions()}


def _check_collection_meta(meta: Mapping) -> None:
    for dotted in REQUIRED_META:
        _get(meta, dotted)
    if meta["schema_version"] != SCHEMA_VERSION:
        raise DatasetError(f"schema version {meta['schema_version']}, this code reads {SCHEMA_VERSION}")
    n, n_train = meta["collect"]["n_demos"], meta["collect"]["n_train"]
    if not (isinstance(n, int) and isinstance(n_train, int) and 0 <= n_train <= n and n >= 1):
        raise DatasetError(f"collect.n_demos={n!r}, collect.n_train={n_train!r}: need ints, 0 <= n_train <= n_demos")
    if not meta["rates"]["sim_dt"] > 0 or meta["rates"]["control_period"] != meta["task"]["control_period"]:
        raise DatasetError(f"rates {meta['rates']} do not match task.control_period {meta['task']['control_period']}")
    step_schema(meta["collect"]["obs_signals"], [])


def _check_info(info: Mapping, index: int) -> dict:
    info = _plain(dict(info), f"episode {index} info")
    for field, types in INFO_FIELDS.items():
        if field not in info:
            raise DatasetError(f"episode {index}: info has no {field!r} (needs {sorted(INFO_FIELDS)})")
        v = info[field]
        if not isinstance(v, types) or (bool not in types and isinstance(v, bool)):
            raise DatasetError(f"episode {index}: info {field!r}={v!r} must be {' or '.join(t.__name__ for t in types)}")
    if info["attempts"] < 1:
        raise DatasetError(f"episode {index}: info attempts={info['attempts']} must be >= 1")
    return info


def _diff_paths(a, b, path="") -> list[str]:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff_paths(a.get(k), b.get(k), f"{path}.{k}" if path else k)
        return out
    return [] if a == b else [path]


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise DatasetError(f"cannot read {path}: {e}") from e


TD_LAYOUT = "meta.json"  # tensordict's layout file in each memmapped folder: written by `memmap`, never read here


def _tensor_file(folder: Path, key) -> Path:
    """Where tensordict's `memmap` puts the tensor of `key`: `<folder>/<key path>.memmap`."""
    parts = key if isinstance(key, tuple) else (key,)
    return folder.joinpath(*parts[:-1], f"{parts[-1]}.memmap")


def _schema_files(folder: Path, schema: Mapping, n: int, keep: tuple[str, ...] = ()) -> dict:
    """{key: file} of the schema's tensors ({key: (feature shape, dtype)}, `n` steps) in `folder`,
    after checking the folder holds nothing else and every file has the schema's size.

    Allowed besides the tensor files: tensordict's layout files (`TD_LAYOUT`, never read) in the
    folder and its key sub-folders (OBJECTS also when it is empty, in a motion task), and the
    top-level names `keep`. Raises DatasetError naming
    what is missing or not the schema's (a symlink, a pickle, any other file), and a file whose
    size is not n x the row's bytes; nothing is read or mapped before."""
    files = {key: _tensor_file(folder, key) for key in schema}
    dirs = {folder, folder / OBJECTS} | {d for f in files.values() for d in f.parents if folder in d.parents}
    allowed = set(files.values()) | {d / TD_LAYOUT for d in dirs} | {folder / name for name in keep}
    present = sorted(folder.rglob("*"))
    unexpected = [str(p.relative_to(folder)) for p in present
                  if p.is_symlink() or not (p in dirs if p.is_dir() else p in allowed and p.is_file())]
    missing = [key_name(k) for k, f in files.items() if not f.is_file() or f.is_symlink()]
    if unexpected or missing:
        raise DatasetError(f"{folder}: files do not match the schema (missing {missing}, unexpected {unexpected}); "
                           "a demonstration set holds only its schema's tensors, and nothing else in it is read")
    for key, f in files.items():
        shape, dtype = schema[key]
        need = n * math.prod(shape) * dtype.itemsize
        have = f.stat().st_size
        if have != need:
            raise DatasetError(f"file {f} has {have} bytes, the schema needs {need} ({n} steps of {list(shape)} "
                               f"{dtype}); truncated, or not this set's file")
    return files


def _map_tensors(folder: Path, files: Mapping, schema: Mapping, n: int) -> TensorDictBase:
    """The tensors of `files` (from `_schema_files`) as a locked TensorDict [n], each file mapped
    privately (`torch.from_file(shared=False)`: raw bytes, no unpickling; writes never reach the
    file); an empty OBJECTS group where `folder` has one (a motion task's episode, as written)."""
    td = TensorDict({}, batch_size=[n])
    for key, f in files.items():
        shape, dtype = schema[key]
        td.set(key, torch.from_file(str(f), shared=False, size=n * math.prod(shape), dtype=dtype).view(n, *shape))
    if OBJECTS not in td.keys() and (folder / OBJECTS).is_dir():
        td.set(OBJECTS, TensorDict({}, batch_size=[n]))
    return td.lock_()


def _read_episode(path: Path, obs_signals) -> tuple[TensorDictBase, dict]:
    """(tensors, info) of the finished episode folder `path`, its schema from its info.json."""
    info = _read_json(path / INFO_JSON)
    length, objects, width = info.get("length"), info.get("objects"), info.get("sim_state_dim")
    if not (type(length) is int and length >= 1 and type(width) is int and width >= 1 and isinstance(objects, list)
            and all(isinstance(o, str) for o in objects)):
        raise DatasetError(f"{path / INFO_JSON}: length={length!r}, objects={objects!r}, sim_state_dim={width!r}: "
                           "need an int >= 1, a list of names and an int >= 1")
    schema = step_schema(obs_signals, objects, width)
    return _map_tensors(path, _schema_files(path, schema, length, keep=(INFO_JSON,)), schema, length), info


def _locked(path: Path):
    """An open file holding an exclusive lock on `path` (`lock.hold_lock`); close it to release.

    Waits while another process holds it; raises DatasetError if this process does (a wait
    would never end).
    """
    try:
        return hold_lock(path, wait=True)
    except LockHeld:
        raise DatasetError(f"{path} is already held by this process: close the other writer first") from None


def _done_indices(episodes_dir: Path) -> list[int]:
    if not episodes_dir.is_dir():
        return []
    return sorted(int(p.name) for p in episodes_dir.iterdir() if _EPISODE_DIR.match(p.name))


class EpisodeWriter:
    """Writes finished episodes of one collection, each atomically, into `folder/episodes/`.

    `meta` is `collection_meta(...)`. Opening an existing folder resumes it: the metadata must be
    the same, leftovers of a killed writer are removed, and `done_indices()` lists what is kept.
    One writer per folder at a time: opening waits while another process holds it (e.g. two
    sweep jobs of one task), until that writer is closed (`close()`, the end of a `with` block,
    garbage collection or process exit); then `done_indices()` shows what it wrote.
    """

    def __init__(self, folder, meta: Mapping):
        self.folder = Path(folder)
        self.meta = _plain(dict(meta))
        _check_collection_meta(self.meta)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.episodes_dir = self.folder / EPISODES_DIR
        self._lock = _locked(self.folder / WRITER_LOCK)
        try:
            path = self.folder / COLLECTION_JSON
            if path.exists():
                old = _read_json(path)
                if old != self.meta:
                    raise DatasetError(f"{self.folder} was started with other collection metadata (differs at "
                                       f"{_diff_paths(old, self.meta)}); use demo_folder() for this config")
            else:
                atomic_write_json(path, self.meta)
            self.episodes_dir.mkdir(parents=True, exist_ok=True)
            remove_stale_tmp(self.episodes_dir, any_owner=True)  # the lock excludes other writers
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Release the folder to other writers."""
        self._lock.close()

    def __enter__(self) -> EpisodeWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def done_indices(self) -> list[int]:
        """Indices of the finished episodes, ascending."""
        return _done_indices(self.episodes_dir)

    def write(self, index: int, td: TensorDictBase, info: Mapping) -> Path:
        """Check episode `index` (batch [T], schema of `schema.py`) and store it with `info` atomically.

        `info` needs seed (int), success (bool), failure_kind (str | None), attempts (int >= 1) and
        may carry more JSON fields. Returns the episode folder.
        """
        if self._lock.closed:
            raise DatasetError(f"the writer of {self.folder} is closed")
        n = self.meta["collect"]["n_demos"]
        if not (isinstance(index, int) and 0 <= index < n):
            raise DatasetError(f"episode index {index!r} outside [0, collect.n_demos={n})")
        final = self.episodes_dir / f"{index:06d}"
        if final.exists():
            raise DatasetError(f"episode {index} is already written in {self.folder}; resume skips done_indices()")
        done = self.done_indices()
        first = _read_json(self.episodes_dir / f"{done[0]:06d}" / INFO_JSON) if done else {}
        check_episode(td, index, self.meta["collect"]["obs_signals"], self.meta["task"]["control_period"],
                      first.get("objects"), first.get("sim_state_dim"))
        info = {**_check_info(info, index), "index": index, "length": int(td.batch_size[0]),
                "objects": object_names(td), "sim_state_dim": state_dim(td)}
        with atomic_path(final) as tmp:
            td.memmap(prefix=tmp)
            atomic_write_json(tmp / INFO_JSON, info)
        return final


def _digest(path: Path) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _file_records(root: Path) -> dict:
    return {str(p.relative_to(root)): {"bytes": p.stat().st_size, "sha256": _digest(p)}
            for p in sorted(root.rglob("*")) if p.is_file()}


def finished_episodes(folder) -> list[int]:
    """Indices of the episodes finished in `folder` (a collection in progress, interrupted or done)."""
    return _done_indices(Path(folder) / EPISODES_DIR)


def is_finalized(folder) -> bool:
    """Whether `folder` holds a finished demonstration set (what `load_demos` reads)."""
    return (Path(folder) / META_JSON).is_file()


def finalize(folder) -> Path:
    """Concatenate the finished episodes into the flat memmapped TensorDict and write `meta.json`.

    All `collect.n_demos` episodes must be finished. The train/test split is a permutation seeded
    from the root seed (`seeding.numpy_rng(seed, "split")`): the first `collect.n_train` are train.
    Returns `folder`; a finalized folder is returned as it is.
    """
    folder = Path(folder)
    if is_finalized(folder):
        return folder
    if not (folder / COLLECTION_JSON).is_file():
        raise DatasetError(f"{folder} holds no collection ({COLLECTION_JSON} missing)")
    with contextlib.closing(_locked(folder / FINALIZE_LOCK)):
        if not is_finalized(folder):  # another process may have finished it meanwhile
            _finalize(folder)
    return folder


def _finalize(folder: Path) -> None:
    meta = _read_json(folder / COLLECTION_JSON)
    _check_collection_meta(meta)
    episodes_dir = folder / EPISODES_DIR
    n, n_train = meta["collect"]["n_demos"], meta["collect"]["n_train"]
    missing = sorted(set(range(n)) - set(_done_indices(episodes_dir)))
    if missing:
        raise DatasetError(f"{folder}: {n - len(missing)} of {n} episodes finished, missing {missing}; "
                           "resume the collection first")
    obs_signals, period = meta["collect"]["obs_signals"], meta["task"]["control_period"]
    tds, infos = [], []
    for i in range(n):
        td, info = _read_episode(episodes_dir / f"{i:06d}", obs_signals)
        check_episode(td, i, obs_signals, period, object_names(tds[0]) if tds else None,
                      state_dim(tds[0]) if tds else None)
        tds.append(td)
        infos.append(info)
    perm = numpy_rng(meta["seed"], "split").permutation(n)
    split = {"train": sorted(int(i) for i in perm[:n_train]), "test": sorted(int(i) for i in perm[n_train:])}
    of = {i: name for name in SPLITS for i in split[name]}
    starts = torch.tensor([0] + [td.batch_size[0] for td in tds]).cumsum(0).tolist()
    episodes = [{**info, "start": starts[i], "split": of[i]} for i, info in enumerate(infos)]

    remove_stale_tmp(folder)
    data = folder / DATA_DIR
    if data.exists():  # left by a finalize killed before meta.json: never read
        shutil.rmtree(data)
    with atomic_path(data) as tmp:
        torch.cat(tds).memmap(prefix=tmp)
    objects = object_names(tds[0])
    schema = {key_name(k): [list(shape), str(dtype)]
              for k, (shape, dtype) in step_schema(obs_signals, objects, state_dim(tds[0])).items()}
    atomic_write_json(folder / META_JSON, {
        **meta, "n_steps": starts[-1], "n_train": n_train, "objects": objects, "episodes": episodes,
        "split": split, "schema": schema, "files": _file_records(data)})


@dataclass(frozen=True)
class Demos:
    """A loaded demonstration set: `td` flat [N], `meta` (meta.json).

    `td` is read-only: it is locked (setting or updating a key raises), and its tensors map the
    set's files privately, so even an in-place write into a tensor changes this process's copy
    only, never the set on disk."""

    folder: Path
    meta: dict
    td: TensorDictBase

    def indices(self, split: str = "all") -> list[int]:
        """Episode indices of `split` ("train", "test" or "all")."""
        if split == "all":
            return list(range(len(self.meta["episodes"])))
        if split not in SPLITS:
            raise KeyError(f"unknown split {split!r}; use one of {SPLITS} or 'all'")
        return list(self.meta["split"][split])

    def episodes(self, split: str = "all") -> list[TensorDictBase]:
        """The episodes of `split`, each a [T_i] view of `td` (clone one to modify it)."""
        eps = self.meta["episodes"]
        return [self.td[eps[i]["start"]: eps[i]["start"] + eps[i]["length"]] for i in self.indices(split)]

    def split(self, name: str) -> TensorDictBase:
        """The episodes of split `name`, concatenated into one flat in-memory TensorDict."""
        return torch.cat(self.episodes(name))


def _state_width(meta: Mapping) -> int:
    """SIM_STATE's width recorded in meta.json's schema (an int >= 1, else DatasetError)."""
    entry = (meta.get("schema") or {}).get(key_name(SIM_STATE))
    width = entry[0][0] if isinstance(entry, list) and entry and isinstance(entry[0], list) and entry[0] else None
    if type(width) is not int or width < 1:
        raise DatasetError(f"metadata schema gives {key_name(SIM_STATE)} as {entry!r}; need [[width >= 1], dtype]")
    return width


def load_demos(folder, expect: Mapping | None = None) -> Demos:
    """Load and check the demonstration set in `folder`.

    `expect`: a nested mapping that must match the metadata leaf by leaf, e.g.
    `{"task": {"name": "cup_placing", "control_period": 0.1}, "collect": {"obs_signals": ["pos", "torque"]}}`
    or whole config subtrees, `{"task": cfg.task, "collect": cfg.collect}`.
    Raises DatasetError on a missing or unfinished set, a schema or expectation mismatch, a
    truncated, altered or missing tensor file and any file that is not one of the schema's
    tensors (naming it), and on a value outside the robot's envelope; nothing in the set is
    unpickled, run or written (see the module docstring).
    """
    folder = Path(folder)
    if not is_finalized(folder):
        if (folder / COLLECTION_JSON).is_file():
            raise DatasetError(f"{folder} is not finalized (no {META_JSON}); finish the collection and finalize()")
        raise DatasetError(f"no demonstration set at {folder} (no {META_JSON})")
    meta = _read_json(folder / META_JSON)
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise DatasetError(f"{folder / META_JSON}: schema version {meta.get('schema_version')!r}, this code reads "
                           f"{SCHEMA_VERSION} (version 2 added 'action' and 'sim_state'); collect the set again: "
                           "demo_folder() names a new folder for this version")
    for dotted in (*REQUIRED_META, "n_steps", "objects", "episodes", "split", "files"):
        _get(meta, dotted)
    if expect:  # may hold DictConfig subtrees, e.g. {"task": cfg.task}, resolved against their own root
        expect = {k: OmegaConf.to_container(v, resolve=True) if OmegaConf.is_config(v) else v for k, v in expect.items()}
        if isinstance(expect.get("collect"), Mapping):  # the metadata holds no COLLECT_HOW keys
            expect["collect"] = collection_identity(expect["collect"])
        check_expected(meta, expect)
    data = folder / DATA_DIR
    obs_signals, n_steps = meta["collect"]["obs_signals"], meta["n_steps"]
    schema = step_schema(obs_signals, meta["objects"], _state_width(meta))
    if type(n_steps) is not int or n_steps < 1:
        raise DatasetError(f"{folder / META_JSON}: n_steps={n_steps!r} must be an int >= 1")
    files = _schema_files(data, schema, n_steps)
    recorded = {key_name(k): [list(shape), str(dtype)] for k, (shape, dtype) in schema.items()}
    if meta.get("schema") != recorded:
        raise DatasetError(f"{folder / META_JSON}: its schema is not this code's for obs_signals {obs_signals}, "
                           f"objects {meta['objects']} (differs at {_diff_paths(meta.get('schema') or {}, recorded)})")
    for rel, rec in meta["files"].items():
        path = data / rel
        if not path.is_file():
            raise DatasetError(f"missing file {path}")
        if path.stat().st_size != rec["bytes"]:
            raise DatasetError(f"file {path} has {path.stat().st_size} bytes, expected {rec['bytes']} (truncated?)")
        if _digest(path) != rec["sha256"]:
            raise DatasetError(f"file {path} is corrupt (SHA-256 differs from {META_JSON})")
    unlisted = [str(f.relative_to(data)) for f in files.values() if str(f.relative_to(data)) not in meta["files"]]
    if unlisted:
        raise DatasetError(f"{folder / META_JSON}: no checksum for {unlisted}")
    td = _map_tensors(data, files, schema, n_steps)
    check_layout(td, obs_signals, meta["objects"], str(data))
    check_values(td, str(data), obs_signals)
    check_derived(td, obs_signals, str(data))
    eps = meta["episodes"]
    lengths = [e["length"] for e in eps]
    if td.batch_size[0] != meta["n_steps"] or sum(lengths) != meta["n_steps"]:
        raise DatasetError(f"{data}: {td.batch_size[0]} steps, meta says n_steps={meta['n_steps']} "
                           f"and episode lengths sum to {sum(lengths)}")
    if [e["index"] for e in eps] != list(range(len(eps))) or len(eps) != meta["collect"]["n_demos"]:
        raise DatasetError(f"{folder / META_JSON}: episodes must be 0..{meta['collect']['n_demos'] - 1} in order")
    expected_ep = torch.repeat_interleave(torch.arange(len(eps)), torch.tensor(lengths))
    if not torch.equal(td.get(EPISODE), expected_ep):
        raise DatasetError(f"{data}: key {EPISODE!r} does not match the episode lengths in {META_JSON}")
    init = torch.zeros(meta["n_steps"], dtype=torch.bool)
    init[[e["start"] for e in eps]] = True
    if not torch.equal(td.get(IS_INIT).squeeze(-1), init):
        raise DatasetError(f"{data}: key {IS_INIT!r} does not mark the episode starts in {META_JSON}")
    train, test = meta["split"]["train"], meta["split"]["test"]
    if sorted(train + test) != list(range(len(eps))) or len(train) != meta["n_train"]:
        raise DatasetError(f"{folder / META_JSON}: split {meta['split']} is not a partition with n_train={meta['n_train']}")
    return Demos(folder, meta, td)
