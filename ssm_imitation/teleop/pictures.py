"""Pictures of a demonstration set, saved in its folder (matplotlib Agg, MuJoCo offscreen).

* `signals.png`: leader (solid) and follower (dashed) angle (rad) and torque (N*m) of the 8 axes
  over time (s) for the first few demonstrations.
* `stills.png`: the scene at the end of the grasp and of the release of demonstration 0 (for the
  up-and-down tasks: at the top of the first stroke and at the end), re-simulated from its seed
  with `MUJOCO_GL=egl` offscreen rendering.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ssm_imitation.keys import FOLLOWER, LEADER, N_AXES, POS, TIME, TORQUE

log = logging.getLogger("ssm_imitation.collect")
STILL_SEGMENTS = ("grasp", "release")  # a still at the end of each (first occurrence)
SIGNALS_PNG = "signals.png"
STILLS_PNG = "stills.png"


def plot_signals(demos, path: Path, n: int = 3) -> Path:
    """Leader/follower angle and torque of the 8 axes for the first `n` episodes, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    episodes = demos.episodes("all")[:n]
    fig, axes = plt.subplots(N_AXES, 2, figsize=(12, 2.0 * N_AXES), sharex=True)
    for e, (ep, colour) in enumerate(zip(episodes, plt.cm.tab10.colors)):
        t = ep.get(TIME).squeeze(-1).numpy()
        for col, (sig, unit) in enumerate(((POS, "rad"), (TORQUE, "N m"))):
            lead, foll = ep.get((LEADER, sig)).numpy(), ep.get((FOLLOWER, sig)).numpy()
            for a in range(N_AXES):
                ax = axes[a, col]
                ax.plot(t, lead[:, a], color=colour, lw=1.0, label=f"demo {e} leader" if a == 0 else None)
                ax.plot(t, foll[:, a], color=colour, lw=1.0, ls="--", label=f"demo {e} follower" if a == 0 else None)
                ax.set_ylabel(f"axis {a + 1} {sig} ({unit})", fontsize=8)
    axes[0, 0].legend(fontsize=7, ncol=2)
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    fig.suptitle(f"{demos.meta['task']['name']}: leader (solid) and follower (dashed)")
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=80)
    plt.close(fig)
    return path


def render_stills(session, meta: dict, path: Path, size: tuple[int, int] = (360, 480)) -> Path:
    """Re-simulate demonstration 0 from its seed in `session` (a `Teleoperation`) and render the
    scene at its key moments."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    from ssm_imitation.mujoco_raw import raw_data, raw_model
    from ssm_imitation.teleop.session import BASE_BODY

    names = [s.name for s in session.plan.segments]
    wanted = [s for s in STILL_SEGMENTS if s in names] or [names[1], names[-1]]
    model, data = raw_model(session.env.sim), raw_data(session.env.sim)
    camera = mujoco.MjvCamera()  # a free camera on the workspace, in front of the robot and to its left
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = data.xpos[model.body(BASE_BODY).id] + np.array([0.22, 0.0, 0.12])
    camera.distance, camera.azimuth, camera.elevation = 0.75, 150.0, -25.0
    frames: dict[str, tuple[float, np.ndarray]] = {}
    prev = [None]
    with mujoco.Renderer(model, *size) as renderer:

        def on_period(k: int, operator) -> None:
            if prev[0] in wanted and prev[0] not in frames and (operator.segment != prev[0] or operator.finished):
                renderer.update_scene(data, camera=camera)
                frames[prev[0]] = (k * session.period, renderer.render().copy())
            prev[0] = operator.segment

        episode = meta["episodes"][0]
        at = session.run(int(episode["seed"]), on_period=on_period)
        for name in wanted:  # a segment the recording ended in (episode cut at task.max_duration)
            if name not in frames:
                renderer.update_scene(data, camera=camera)
                frames[name] = ((at.td.batch_size[0] - 1) * session.period, renderer.render().copy())
    fig, axes = plt.subplots(1, len(wanted), figsize=(5 * len(wanted), 4))
    for ax, name in zip(np.atleast_1d(axes), wanted):
        if name in frames:
            t, img = frames[name]
            ax.imshow(img)
            ax.set_title(f"{name} (t = {t:.1f} s)")
        ax.axis("off")
    fig.suptitle(f"{meta['task']['name']}: demonstration 0")
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=80)
    plt.close(fig)
    return path


def save_pictures(demos, session) -> list[Path]:
    """Both pictures of the loaded set `demos` (ssm_imitation.data.Demos), written atomically;
    `session` (a `Teleoperation` of the set's configs) re-simulates the stills.

    Without an OpenGL context (MUJOCO_GL must be set, e.g. to egl, before mujoco is first
    imported) the stills are skipped with a warning; the signal plot is always made."""
    import mujoco

    from ssm_imitation.files import atomic_path

    out = []
    for name, make in ((SIGNALS_PNG, lambda p: plot_signals(demos, p)),
                       (STILLS_PNG, lambda p: render_stills(session, demos.meta, p))):
        try:
            with atomic_path(demos.folder / name) as tmp:
                make(tmp)
        except mujoco.FatalError as e:
            log.warning("no %s: offscreen rendering failed (%s); set MUJOCO_GL=egl before importing mujoco", name, e)
            continue
        out.append(demos.folder / name)
    return out
