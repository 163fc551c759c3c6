"""The raw MuJoCo structs behind robosuite's `MjSim`.

robosuite wraps `mujoco.MjModel` / `mujoco.MjData` (`sim.model`, `sim.data`) for mujoco-py-style
name lookups and offers no public accessor to the structs themselves, which `mujoco.mj_*`
functions need; robosuite's own controllers read `sim.model._model` and `sim.data._data`. This is
the one place this project does. Everything else goes through the wrappers' public attributes.
"""

from __future__ import annotations

import mujoco


def raw_model(sim) -> mujoco.MjModel:
    """The `mujoco.MjModel` of a robosuite `MjSim`."""
    return sim.model._model


def raw_data(sim) -> mujoco.MjData:
    """The `mujoco.MjData` of a robosuite `MjSim`."""
    return sim.data._data
