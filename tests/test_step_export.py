"""torch.export of each encoder in step mode: the exported program gives the step mode's actions
over whole episodes (resets inside), runs from a .pt2 file with torch alone, and the serve app
writes it for a trained run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch
from hydra.utils import instantiate
from tensordict import TensorDict
from norm_weights import with_random_norm_weights

from ssm_imitation.config import compose
from ssm_imitation.keys import ACTION, IS_INIT, NEXT, OBSERVATION
from ssm_imitation.policy.export import example_inputs, export_step, program_info

ENCODERS = [("mamba", "w20"), ("lstm", "w20"), ("transformer", "w20"), ("transformer", "full")]
MAMBA_NORM = ("model.norm=true", "+model.skips=false")  # Mamba with its RMSNorm, without its linear paths
STEPS, RESET_AT = 40, 25


def _encoder(model: str, window: str, seed: int = 0, overrides: tuple[str, ...] = ()):
    torch.manual_seed(seed)
    cfg = compose([f"+model={model}", f"window={window}", "task=up_down_twice", "task.max_duration=3.0",
                   "objective=absolute", *overrides])  # one-step commands (test_objective.py: chunks)
    enc = instantiate(cfg.model)  # the full window's Transformer holds the 30-step episode
    enc.set_normalization(torch.randn(16), torch.rand(16) + 0.5, torch.randn(16), torch.rand(16) + 0.5)
    return with_random_norm_weights(enc).eval()


def _step_mode_actions(enc, obs: torch.Tensor, starts: torch.Tensor) -> torch.Tensor:
    """Actions [T, B, 16] of the encoder's TensorDict step mode, state carried as TorchRL does."""
    out, state = [], None
    for t in range(obs.shape[0]):
        td = TensorDict({OBSERVATION: obs[t], IS_INIT: starts[t]}, obs.shape[1:2])
        if state is not None:
            td.update(state)
        with torch.no_grad():
            td = enc(td)
        state = td.get(NEXT).clone()
        out.append(td[ACTION])
    return torch.stack(out)


def _program_actions(step, enc, obs: torch.Tensor, starts: torch.Tensor) -> torch.Tensor:
    _, _, *state = example_inputs(enc, obs.shape[1])
    out = []
    for t in range(obs.shape[0]):
        action, *state = step(obs[t], starts[t], *state)
        out.append(action)
    return torch.stack(out)


def _inputs(batch: int):
    g = torch.Generator().manual_seed(1)
    obs = torch.randn(STEPS, batch, 16, generator=g)
    starts = torch.zeros(STEPS, batch, 1, dtype=torch.bool)
    starts[0] = starts[RESET_AT] = True  # a second episode starts inside the run
    return obs, starts


@pytest.mark.parametrize("model,window,overrides", [(*e, ()) for e in ENCODERS] + [("mamba", "w20", MAMBA_NORM)])
def test_exported_step_gives_the_same_actions(model, window, overrides):
    enc = _encoder(model, window, overrides=overrides)
    program = export_step(enc)
    assert isinstance(program, torch.export.ExportedProgram)
    obs, starts = _inputs(1)
    expected = _step_mode_actions(enc, obs, starts)
    got = _program_actions(program.module(), enc, obs, starts)
    torch.testing.assert_close(got, expected, atol=2e-6, rtol=1e-5)
    assert (expected[RESET_AT] != expected[RESET_AT - 1]).any()  # the inputs drive the output


def test_batched_program_and_a_file_that_runs_with_torch_alone(tmp_path):
    enc = _encoder("mamba", "w20")
    program = export_step(enc, batch=3)
    torch.export.save(program, tmp_path / "policy.pt2")
    obs, starts = _inputs(3)
    starts[7, 1] = True  # one row restarts alone
    torch.save({"obs": obs, "starts": starts, "expected": _step_mode_actions(enc, obs, starts),
                "state_shapes": program_info(enc, 3)["state_shapes"]}, tmp_path / "io.pt")
    code = f"""
import sys, torch
step = torch.export.load({str(tmp_path / 'policy.pt2')!r}).module()
io = torch.load({str(tmp_path / 'io.pt')!r})
state = [torch.zeros(s) for s in io["state_shapes"].values()]
got = []
for t in range(io["obs"].shape[0]):
    a, *state = step(io["obs"][t], io["starts"][t], *state)
    got.append(a)
torch.testing.assert_close(torch.stack(got), io["expected"], atol=2e-6, rtol=1e-5)
print(sorted(m for m in sys.modules if m.split(".")[0] in ("ssm_imitation", "torchrl", "tensordict", "numba")))
"""
    out = subprocess.run([sys.executable, "-I", "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"  # neither the project nor the training stack was imported


def test_serve_app_exports_a_trained_run(tmp_path):
    from synthetic_demos import write_synthetic_demos

    from ssm_imitation.__main__ import run
    from ssm_imitation.serve import main as serve_main

    base = ["+model=lstm", f"data.root={tmp_path / 'demos'}", "task=up_down_twice", "task.max_duration=3.0",
            "collect.n_demos=4", "collect.n_train=3", "train.epochs=1", "stages=[train]"]
    write_synthetic_demos(compose(base), [30, 31, 32, 30])
    run(compose(base), tmp_path / "run", {"model": "lstm"})
    serve_main([str(tmp_path / "run"), "--export", str(tmp_path / "lstm.pt2")])
    info = json.loads((tmp_path / "lstm.json").read_text())
    assert info["inputs"] == ["observation", "is_init", "recurrent_state_h", "recurrent_state_c"]
    assert info["state_shapes"]["recurrent_state_h"] == [1, 2, 50] and info["control_period_s"] == 0.1
    from ssm_imitation import load_policy

    enc = load_policy(tmp_path / "run")
    obs, starts = _inputs(1)
    step = torch.export.load(tmp_path / "lstm.pt2").module()
    torch.testing.assert_close(_program_actions(step, enc, obs, starts), _step_mode_actions(enc, obs, starts),
                               atol=2e-6, rtol=1e-5)
