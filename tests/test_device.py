"""Where training runs (train.device) and Mamba's torch scan path, the one a GPU runs, checked on the CPU."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.modules import set_recurrent_mode
from norm_weights import with_random_norm_weights

from ssm_imitation.config import compose
from ssm_imitation.config_schema import config_problems
from ssm_imitation.errors import ConfigError
from ssm_imitation.keys import ACTION, IS_INIT, MAMBA_CONV, MAMBA_SSM, NEXT, OBSERVATION
from ssm_imitation.models import Mamba
from ssm_imitation.models.mamba import MambaBlock
from ssm_imitation.models.selective_scan import selective_scan, selective_scan_torch, ssm_torch
from ssm_imitation.train.device import resolve_device


@pytest.mark.parametrize("gpu", [False, True])
def test_device_selection(monkeypatch, gpu):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: gpu)
    assert resolve_device(None) == resolve_device("cpu") == torch.device("cpu")  # the default
    assert resolve_device("auto") == torch.device("cuda" if gpu else "cpu")
    if gpu:
        assert resolve_device("cuda") == torch.device("cuda")
    else:
        with pytest.raises(ConfigError) as e:
            resolve_device("cuda")
        assert "train.device=cuda" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="train.device='gpu'"):
        resolve_device("gpu")
    assert compose(["+model=mamba"]).train.device == "cpu"
    problems = config_problems(compose(["+model=mamba", "train.device=cuda"]), {"model": "mamba"})
    assert len(problems) == (0 if gpu else 1) and (gpu or problems[0].startswith("train.device='cuda': no CUDA"))


def _scan_inputs(dtype, nb=3, nt=45, nd=6, ns=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(nb, nt, nd, generator=g, dtype=dtype)
    delta = torch.nn.functional.softplus(torch.randn(nb, nt, nd, generator=g, dtype=dtype) - 1.0)
    a = -torch.exp(torch.randn(nd, ns, generator=g, dtype=dtype)) * 2.0
    b, c = (torch.randn(nb, nt, ns, generator=g, dtype=dtype) for _ in range(2))
    h0 = torch.randn(nb, nd, ns, generator=g, dtype=dtype)
    reset = torch.zeros(nb, nt, dtype=torch.bool)
    reset[0, 0] = reset[1, 16] = reset[1, 17] = reset[2, 31] = True  # a chunk's first step, inside, its last
    return [x, delta, a, b, c, h0], reset


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("chunk", [1, 7, 16])  # 16 = SCAN_CHUNK; 45 steps: the last chunk padded
def test_torch_scan_equals_numba_kernel_with_gradients(dtype, chunk):
    inputs, reset = _scan_inputs(dtype)
    g = torch.Generator().manual_seed(1)
    outs = []
    for scan in (selective_scan, lambda *v: selective_scan_torch(*v, chunk=chunk)):
        args = [v.clone().requires_grad_() for v in inputs]
        y, hs = scan(*args, reset)
        gy, gh = torch.randn(y.shape, generator=g, dtype=dtype), torch.randn(hs.shape, generator=g, dtype=dtype)
        ((y * gy).sum() + (hs * gh).sum()).backward()
        outs.append([y.detach(), hs.detach(), *(v.grad for v in args)])
        g.manual_seed(1)
    for numba_v, torch_v in zip(*outs):
        assert ((torch_v - numba_v).abs() / (1.0 + numba_v.abs())).max() < 1e-5


def test_mamba_torch_scan_equals_numba_scan_in_sequence_and_training():
    torch.manual_seed(0)
    models = {s: Mamba(n_blocks=2, gmlp=True, dropout=0.0, scan=s) for s in ("numba", "torch", "auto")}
    for m in list(models.values())[1:]:
        m.load_state_dict(models["numba"].state_dict())
    obs = torch.randn(2, 40, 16).cumsum(1) * 0.3
    is_init = torch.zeros(2, 40, 1, dtype=torch.bool)
    is_init[:, 0] = is_init[1, 23] = True
    outs = {}
    for name, m in models.items():
        with set_recurrent_mode(True):
            td = m.train()(TensorDict({OBSERVATION: obs, IS_INIT: is_init}, [2, 40]))
        m.zero_grad()
        m.normalize_action(td[ACTION]).pow(2).mean().backward()
        outs[name] = [td[ACTION].detach(), td[NEXT, MAMBA_SSM].detach(), td[NEXT, MAMBA_CONV].detach(),
                      *(p.grad for p in m.parameters())]
    for other in ("torch", "auto"):
        for a, b in zip(outs["numba"], outs[other]):
            assert ((a - b).abs() / (1.0 + a.abs())).max() < 1e-5
    assert models["auto"]._scan_fn(torch.device("cpu")) is None  # each block one numba op
    assert models["auto"]._scan_fn(torch.device("meta")) is ssm_torch
    with pytest.raises(RuntimeError, match="model.scan=numba runs on the CPU only"):
        models["numba"]._scan_fn(torch.device("meta"))
    with pytest.raises(ValueError, match="scan must be one of"):
        Mamba(scan="cuda")


@pytest.mark.parametrize("gmlp,skips,norm", [(False, True, False), (True, True, False), (True, False, False),
                                            (False, True, True), (False, False, True)])
def test_the_block_as_one_numba_op_equals_its_torch_ops(gmlp, skips, norm):
    """The CPU block (`block_op`: projections, conv, softplus, scan, D skip, gate in one autograd op;
    the residual and the RMSNorm around it) against the block in torch ops with the torch scan
    (float64): the output, both traces and the gradients of u, the carried states and every weight
    (RMSNorm weights not all ones), with a loss on the traces too; resets on a row's first step,
    inside a row and on the conv's taps back from a reset."""
    torch.manual_seed(3)
    block = with_random_norm_weights(MambaBlock(5, 6, 3, 4, 2, gmlp, {"learn": True, "init": "constant", "value": -1.0},
                                                skips=skips, norm=norm).double())
    g = torch.Generator().manual_seed(4)
    u = torch.randn(3, 23, 5, generator=g, dtype=torch.float64)
    h0 = torch.randn(3, 6, 3, generator=g, dtype=torch.float64)
    conv0 = torch.randn(3, 6, 3, generator=g, dtype=torch.float64)
    reset = torch.zeros(3, 23, dtype=torch.bool)
    reset[0, 0] = reset[1, 2] = reset[1, 9] = reset[2, 22] = True
    weights = [torch.randn(s, generator=g, dtype=torch.float64) for s in ((3, 23, 5), (3, 23, 6, 3), (3, 23, 6, 3))]
    outs = []
    for run in (lambda *v: block(*v), lambda *v: block(*v, ssm=ssm_torch)):
        block.zero_grad()
        args = [v.clone().requires_grad_() for v in (u, h0, conv0)]
        out, hs, conv = run(args[0], reset, args[1], args[2])
        (sum((o * w).sum() for o, w in zip((out, hs, conv), weights)) + out.sin().sum()).backward()
        outs.append([out.detach(), hs.detach(), conv.detach(), *(v.grad for v in args),
                     *(p.grad for p in block.parameters())])
    assert len(outs[0]) == len(outs[1]) and all(v is not None for v in outs[0])
    for fused, ops in zip(*outs):
        assert ((fused - ops).abs() / (1.0 + ops.abs())).max() < 1e-9
