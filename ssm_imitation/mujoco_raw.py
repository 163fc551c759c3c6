"""The raw MuJoCo structs behind robosuite's `MjSim`.

robosuite wraps `mujoco.MjModel` / `mujoco.MjData` (`sim.model`, `sim.data`) for mujoco-py-style
name lookups and offers no public accessor to the structs themselves, which `mujoco.mj_*`
functions need; robosuite's own controllers read `sim.model._model` and `sim.data._data`. This is
the one place this project does. Everything else goes through the wrappers' public attributes.

It also gives numba code MuJoCo's C step functions (`step_functions`, `call_step`), for loops of
substeps that stay in compiled code.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic


def raw_model(sim) -> mujoco.MjModel:
    """The `mujoco.MjModel` of a robosuite `MjSim`."""
    return sim.model._model


def raw_data(sim) -> mujoco.MjData:
    """The `mujoco.MjData` of a robosuite `MjSim`."""
    return sim.data._data


# ---- MuJoCo's C API for compiled loops ----------------------------------------------------------
# A numba kernel that steps MuJoCo calls the library the bindings loaded (the same instance, so the
# same globals) by address. The bindings turn a MuJoCo fatal error into mujoco.FatalError only
# around their own calls: inside a compiled run it ends the process with MuJoCo's message.


def _library() -> ctypes.CDLL | None:
    folder = Path(mujoco.__file__).parent
    found = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib")) + sorted(folder.glob("mujoco.dll"))
    return ctypes.CDLL(str(found[0])) if found else None


@functools.cache
def step_functions() -> np.ndarray | None:
    """Addresses of MuJoCo's `mj_step1` and `mj_step2` (int64 [2]) for `call_step`; None where the
    bindings' library is not found next to them (then callers keep to the bindings)."""
    lib = _library()
    if lib is None:
        return None
    return np.array([ctypes.cast(lib.mj_step1, ctypes.c_void_p).value, ctypes.cast(lib.mj_step2, ctypes.c_void_p).value],
                    dtype=np.int64)


def addresses(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """The C addresses of a `mujoco.MjModel` and `mujoco.MjData`, for `call_step`."""
    return model._address, data._address


@intrinsic
def call_step(typingctx, fn, model, data):
    """In numba code: `fn(model, data)` for an address `fn` of a MuJoCo function void(const mjModel*,
    mjData*) (from `step_functions`) and the structs' addresses (`addresses`), all int64."""
    if not all(isinstance(a, types.Integer) for a in (fn, model, data)):
        return None

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [ptr, ptr]).as_pointer())
        builder.call(f, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64), codegen
