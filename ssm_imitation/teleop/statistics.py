"""How varied a demonstration set is: durations, phase timing, hand paths, placements, corrections.

`demo_statistics(demos)` (a loaded `Demos`) gives plain data for the collection report; fields a
set does not record (sets collected before they were recorded) are None.

- duration: mean (s) and coefficient of variation of the episode durations (first to last step);
- phase timing: per plan segment, the mean and std (s) of the time it started, over the demos
  that have it; the mean of those stds;
- path spread: the gripper site's path (forward kinematics of the follower's angles on the bare
  CRANE-X7), each resampled onto the same normalised time; the RMS over time of the distance of
  the demos' paths from their mean path (cm);
- placement spread: std (mm) of where each object started (x, y, from the recorded poses) and of
  the target's offset drawn by the scene;
- corrections: how many demos had one, and in all.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ssm_imitation.keys import FOLLOWER, N_AXES, OBJECTS, POS

PATH_POINTS = 100  # normalised-time samples of each path


def _cv(x: np.ndarray) -> float:
    return float(np.std(x) / np.mean(x)) if len(x) > 1 and np.mean(x) > 0 else 0.0


def site_paths(demos, site: str) -> list[np.ndarray]:
    """The gripper site's path [T_i, 3] (m, robot base frame) of each demo, from the follower's angles."""
    from ssm_imitation.robot.leader import AXIS_JOINTS, FINGER_B, LeaderArm

    arm = LeaderArm()
    model, data = arm.model, mujoco.MjData(arm.model)
    qadr = [model.joint(j).qposadr[0] for j in AXIS_JOINTS]
    mimic = model.joint(FINGER_B).qposadr[0]
    sid = model.site(site).id
    base = model.body("robot0_base").id
    paths = []
    for ep in demos.episodes("all"):
        q = ep[(FOLLOWER, POS)].double().numpy()
        out = np.empty((len(q), 3))
        for k, row in enumerate(q):
            data.qpos[qadr] = row[:N_AXES]
            data.qpos[mimic] = row[N_AXES - 1]
            mujoco.mj_kinematics(model, data)
            r = data.xmat[base].reshape(3, 3)
            out[k] = r.T @ (data.site_xpos[sid] - data.xpos[base])
        paths.append(out)
    return paths


def path_spread_cm(paths: list[np.ndarray]) -> float:
    """RMS over normalised time of the distance (cm) of each path from the mean path."""
    grid = np.linspace(0.0, 1.0, PATH_POINTS)
    resampled = np.stack([np.stack([np.interp(grid, np.linspace(0, 1, len(p)), p[:, a]) for a in range(3)], 1)
                          for p in paths])
    dist = np.linalg.norm(resampled - resampled.mean(0), axis=2)
    return float(np.sqrt(np.mean(dist**2)) * 100.0)


def demo_statistics(demos, site: str = "gripper0_right_grip_site") -> dict:
    """The statistics of a demonstration set (see the module docstring)."""
    eps = demos.meta["episodes"]
    durations = np.array([(e["length"] - 1) * demos.meta["task"]["control_period"] for e in eps], float)
    starts = [e.get("segment_starts") for e in eps]
    phase = None
    if all(s is not None for s in starts):
        names = [n for n in starts[0] if all(n in s for s in starts)]
        phase = {n: {"mean_s": float(np.mean([s[n] for s in starts])), "std_s": float(np.std([s[n] for s in starts]))}
                 for n in names}
    placements = {}
    for name in demos.meta.get("objects", []):
        xy = np.stack([ep[(OBJECTS, name)][0, :2].double().numpy() for ep in demos.episodes("all")]) * 1e3
        placements[name] = {"std_x_mm": float(xy[:, 0].std()), "std_y_mm": float(xy[:, 1].std())}
    scenes = [e.get("scene") for e in eps]
    target = None
    if all(s is not None for s in scenes):
        off = np.array([s["target_offset"] for s in scenes], float) * 1e3
        target = {"std_x_mm": float(off[:, 0].std()), "std_y_mm": float(off[:, 1].std()),
                  "height_std_mm": float(np.std([s["target_height"] for s in scenes]) * 1e3)}
    return {
        "demos": len(eps),
        "duration_mean_s": float(durations.mean()),
        "duration_cv": _cv(durations),
        "phase_start": phase,
        "phase_start_std_mean_s": None if phase is None else float(np.mean([p["std_s"] for p in phase.values()])),
        "path_spread_cm": path_spread_cm(site_paths(demos, site)),
        "object_placement": placements,
        "target_placement": target,
        "demos_with_corrections": sum(1 for e in eps if e.get("corrections")),
        "corrections": sum(len(e.get("corrections", [])) for e in eps),
    }


def statistics_table(columns: dict[str, dict]) -> str:
    """Markdown table of several sets' statistics side by side (column title -> demo_statistics)."""
    def fmt(x, spec):
        return "-" if x is None else format(x, spec)

    def placement(st, kind):
        rows = st["object_placement"] if kind == "object" else {"target": st["target_placement"]}
        parts = [f"{n} {p['std_x_mm']:.1f} / {p['std_y_mm']:.1f}" for n, p in rows.items() if p is not None]
        return "; ".join(parts) or "-"

    rows = [("demonstrations", lambda st: str(st["demos"])),
            ("duration, mean (s)", lambda st: fmt(st["duration_mean_s"], ".1f")),
            ("duration, coefficient of variation", lambda st: fmt(st["duration_cv"], ".3f")),
            ("phase start times, mean std (s)", lambda st: fmt(st["phase_start_std_mean_s"], ".2f")),
            ("hand path spread, RMS (cm)", lambda st: fmt(st["path_spread_cm"], ".2f")),
            ("object start, std x / y (mm)", lambda st: placement(st, "object")),
            ("target offset, std x / y (mm)", lambda st: placement(st, "target")),
            ("demos with corrections / corrections", lambda st: f"{st['demos_with_corrections']} / {st['corrections']}")]
    lines = ["| statistic | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    lines += [f"| {name} | " + " | ".join(get(st) for st in columns.values()) + " |" for name, get in rows]
    return "\n".join(lines) + "\n"
