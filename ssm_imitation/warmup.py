"""A first run without the wait: the later stages' numba kernels compiled while the run collects.

numba compiles a kernel on its first call and caches it (`cache=True`, beside the source or in
`NUMBA_CACHE_DIR`); on a fresh machine the training's scan kernels, the policy's fused step and
the closed loop's substeps would each be compiled when the run first reaches them, in its one
busy process. When their caches are empty, the app starts this module in a background process
at the start of a run: it compiles them (by calling them on a tiny model and one short rollout
of the task env, both discarded) and builds matplotlib's font cache, on the core that the
collection leaves idle. The run itself then loads them from the cache; where it gets to a kernel
first, it compiles it itself (the cache files are written atomically, so either way is safe).
Nothing it does enters a result.

    python -m ssm_imitation.warmup TASK [MODEL_TARGET]    (the app starts it; not for users)
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

# (module, kernel) of the stages after the collection: the training's scan and conv, the policy's step,
# the closed loop's substeps
KERNELS = (("ssm_imitation.models.selective_scan", "_scan_fwd_1"), ("ssm_imitation.models.selective_scan", "_scan_bwd_1"),
           ("ssm_imitation.models.block_op", "_conv_fwd"), ("ssm_imitation.models.block_op", "_conv_bwd"),
           ("ssm_imitation.models.mamba", "_fused_step"), ("ssm_imitation.control.lockstep", "policy_substeps"))
MAMBA = "ssm_imitation.models.Mamba"


def cold() -> bool:
    """Whether a kernel of KERNELS has no cache index yet (numba's private layout; False where it
    cannot tell, and when numba's JIT is off)."""
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return False
    try:
        for module, name in KERNELS:
            kernel = getattr(importlib.import_module(module), name)
            if not os.path.exists(kernel._cache._cache_file._index_path):
                return True
    except (AttributeError, ImportError, OSError):
        return False
    return False


def start(task: str, model_target: str | None) -> subprocess.Popen | None:
    """The background warm-up for a run of `task` (with the encoder class `model_target`) when the
    caches are cold, at a lower priority; None when they are warm."""
    if not cold():
        return None
    cmd = [sys.executable, "-m", "ssm_imitation.warmup", str(task), *([model_target] if model_target else [])]
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=lambda: os.nice(5), start_new_session=True)


def stop(proc: subprocess.Popen | None) -> None:
    """End a warm-up the run no longer needs (it may still be compiling when a short run ends)."""
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


def _compile_mamba() -> None:
    """One training step and one policy step of a tiny Mamba (float32, one thread, as training runs),
    then a sequence pass on the process's threads (as the offline evaluation runs)."""
    import torch
    from tensordict import TensorDict

    from ssm_imitation.keys import IS_INIT, OBSERVATION
    from ssm_imitation.models import Mamba
    from ssm_imitation.models.sequence import run_sequence

    threads = torch.get_num_threads()  # the offline evaluation's (training sets train.num_threads, then this back)
    torch.set_num_threads(1)
    model = Mamba(d_model=8)
    obs, init = torch.zeros(2, 4, 16), torch.zeros(2, 4, 1, dtype=torch.bool)
    run_sequence(model, obs, init)["action"].sum().backward()
    model.eval()
    with torch.no_grad():
        model(TensorDict({OBSERVATION: torch.zeros(1, 16), IS_INIT: torch.ones(1, 1, dtype=torch.bool)}, [1]))
        torch.set_num_threads(threads)  # the parallel scan, where there is more than one thread
        run_sequence(model, obs, init)


def _compile_closed_loop(task: str) -> None:
    """Two control periods of the task's policy env (TorchRL's random actions: discarded)."""
    from ssm_imitation.config import compose
    from ssm_imitation.envs.factory import make_policy_env

    cfg = compose([f"task={task}"])
    env = make_policy_env(cfg.task, cfg.bilateral, float(cfg.task.control_period), list(cfg.collect.obs_signals))
    try:
        env.rollout(2)
    finally:
        env.close()


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    import matplotlib.font_manager  # noqa: F401  (builds the font cache when there is none)

    if len(argv) > 1 and argv[1] == MAMBA:
        _compile_mamba()
    if argv:
        _compile_closed_loop(argv[0])


if __name__ == "__main__":
    main()
