"""Checkpoints build only the project's encoders (no foreign code, whatever callable a checkpoint
names) and carry a checksum of their weights and metadata, verified on every load."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import hydra.utils
import pytest
import torch
from safetensors.torch import load_file, safe_open, save_file

from ssm_imitation import load_policy
from ssm_imitation.config import compose, resolved
from ssm_imitation.policy import checkpoint as ckpt
from ssm_imitation.policy.checkpoint import MODEL_FILE, CheckpointError, build_model, read_checkpoint, save_checkpoint

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def config():
    return resolved(compose(["+model=mamba"]))


@pytest.fixture(scope="module")
def weights(config):
    torch.manual_seed(0)
    return build_model(config["model"]).state_dict()


@pytest.fixture
def victim(tmp_path):
    """A file that a hostile checkpoint tries to copy, delete or overwrite, and where it would leave a trace."""
    path = tmp_path / "victim.txt"
    path.write_text("precious")
    return path


def hostile_models(tmp_path: Path, victim: Path) -> dict[str, dict]:
    """`model` sections that name something to run: functions with side effects, a module whose
    import has one, the project's own class under another path, Hydra's special keys."""
    trace = str(tmp_path / "trace")
    (tmp_path / "evil_checkpoint_module.py").write_text(f"open({trace!r}, 'w').write('imported')\ndef run(): pass\n")
    mamba = resolved(compose(["+model=mamba"]))["model"]
    return {
        "copyfile": {"_target_": "shutil.copyfile", "src": str(victim), "dst": trace},
        "system": {"_target_": "os.system", "command": f"touch {trace}"},
        "subprocess": {"_target_": "subprocess.run", "args": ["touch", trace]},
        "remove": {"_target_": "os.remove", "path": str(victim)},
        "exec": {"_target_": "builtins.exec", "_args_": [f"open({trace!r}, 'w')"]},
        "import": {"_target_": "evil_checkpoint_module.run"},
        "other_path": {**mamba, "_target_": "ssm_imitation.models.mamba.Mamba"},
        "nested": {**mamba, "a_init": {"_target_": "shutil.copyfile", "src": str(victim), "dst": trace}},
        "recursive": {**mamba, "_recursive_": True, "_args_": [f"touch {trace}"]},
        "no_target": {k: v for k, v in mamba.items() if k != "_target_"},
    }


@pytest.mark.parametrize("name", ["copyfile", "system", "subprocess", "remove", "exec", "import", "other_path",
                                  "nested", "recursive", "no_target"])
def test_a_checkpoint_naming_foreign_code_is_refused_with_no_side_effect(name, tmp_path, victim, weights, config,
                                                                         monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / MODEL_FILE
    save_checkpoint(path, weights, {**config, "model": hostile_models(tmp_path, victim)[name]}, {"train_key": "x"})
    before = sorted(p.name for p in tmp_path.iterdir())
    calls = []
    monkeypatch.setattr(hydra.utils, "instantiate", lambda *a, **k: calls.append("instantiate"))
    real_import = ckpt.importlib.import_module
    monkeypatch.setattr(ckpt.importlib, "import_module", lambda m, *a: calls.append(m) or real_import(m, *a))

    with pytest.raises(CheckpointError, match="is refused, its model is not one the project builds") as e:
        load_policy(path)
    assert "model" in str(e.value)
    assert calls == []  # nothing instantiated, no module the checkpoint names imported
    assert "evil_checkpoint_module" not in sys.modules
    assert victim.read_text() == "precious" and sorted(p.name for p in tmp_path.iterdir()) == before  # no trace


def test_the_refusal_names_what_is_allowed(tmp_path, victim, weights, config):
    models = hostile_models(tmp_path, victim)
    for name, want in [("copyfile", "model._target_='shutil.copyfile': must be one of 'ssm_imitation.models.Mamba'"),
                       ("nested", "model.a_init._target_="), ("recursive", "model._recursive_=true: unknown key")]:
        save_checkpoint(tmp_path / name, weights, {**config, "model": models[name]}, {})
        with pytest.raises(CheckpointError, match=want.replace("(", r"\(").replace(".", r"\.")):
            load_policy(tmp_path / name)


def test_arguments_outside_the_encoders_schema_are_refused(tmp_path, weights, config):
    save_checkpoint(tmp_path / MODEL_FILE, weights, {**config, "model": {**config["model"], "d_state": 0}}, {})
    with pytest.raises(CheckpointError, match=r"model\.d_state=0: must be an integer >= 1"):
        load_policy(tmp_path)


def test_a_checkpoint_naming_an_absurd_size_is_refused_before_anything_is_built(tmp_path, weights, config):
    """A checkpoint whose config says d_model=10**6 (its tensors small): refused by the schema's
    upper bound, never a MemoryError building the model."""
    save_checkpoint(tmp_path / MODEL_FILE, weights, {**config, "model": {**config["model"], "d_model": 10**6}}, {})
    with pytest.raises(CheckpointError, match=r"model\.d_model=1000000: must be an integer >= 1 and <= 4096"):
        load_policy(tmp_path)


def test_serve_refuses_a_foreign_checkpoint_in_one_line(tmp_path, victim, weights, config):
    save_checkpoint(tmp_path / MODEL_FILE, weights, {**config, "model": hostile_models(tmp_path, victim)["copyfile"]}, {})
    out = subprocess.run([sys.executable, "-m", "ssm_imitation.serve", str(tmp_path), "--insecure"],
                         capture_output=True, text=True,
                         timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 1 and "Traceback" not in out.stderr, out.stderr
    assert "is refused, its model is not one the project builds" in out.stderr.splitlines()[-1]
    assert not (tmp_path / "trace").exists() and victim.read_text() == "precious"


def test_round_trip_and_checksum_of_weights_and_metadata(tmp_path, weights, config):
    path = save_checkpoint(tmp_path / MODEL_FILE, weights, config, {"train_key": "abc"})
    state, cfg, info = read_checkpoint(path)
    assert cfg == config and info == {"train_key": "abc"} and all(torch.equal(state[k], v) for k, v in weights.items())
    with safe_open(str(path), framework="pt") as f:
        meta = f.metadata()
    assert len(meta[ckpt.CHECKSUM]) == 64

    flipped = tmp_path / "flipped.safetensors"  # one bit of the last weight
    data = bytearray(path.read_bytes())
    data[-1] ^= 0x01
    flipped.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="is damaged: its weights or metadata do not match the sha256"):
        load_policy(flipped)

    edited = tmp_path / "edited.safetensors"  # other metadata with the old checksum
    cfg_edit = json.loads(meta["config"])
    cfg_edit["model"]["dropout"] = 0.125  # a value no config has
    save_file(load_file(str(path)), str(edited), metadata={**meta, "config": json.dumps(cfg_edit)})
    with pytest.raises(CheckpointError, match="is damaged"):
        load_policy(edited)

    unchecked = tmp_path / "unchecked.safetensors"  # our format, no checksum
    save_file(load_file(str(path)), str(unchecked), metadata={k: v for k, v in meta.items() if k != ckpt.CHECKSUM})
    with pytest.raises(CheckpointError, match="is damaged"):
        load_policy(unchecked)


def test_a_checkpoint_from_before_the_checksum_is_refused_with_the_way_out(tmp_path, weights, config):
    old = tmp_path / MODEL_FILE
    save_file({k: v.contiguous() for k, v in weights.items()}, str(old),
              metadata={"format": "ssm_imitation.checkpoint/1", "config": json.dumps(config), "info": "{}"})
    with pytest.raises(CheckpointError, match=r"written before weights were checksummed; it is not loaded: retrain"):
        load_policy(tmp_path)
