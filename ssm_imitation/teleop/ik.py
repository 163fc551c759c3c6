"""Inverse kinematics of the gripper site on the bare CRANE-X7, with mink (QP with joint limits)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np


class SiteIK:
    """Pose of one site (m, rotation matrix) <-> joint angles (rad) of a MuJoCo model.

    `solve` runs mink's differential IK (a pose task on the site, a light posture task that picks
    one arm configuration out of the 7-axis redundancy, joint limits as QP constraints),
    warm-started from the previous solution, so a densely sampled path is followed continuously.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        posture: np.ndarray,
        *,
        orientation_cost: float = 0.3,
        posture_cost: float = 1e-3,
        tol_m: float = 2e-4,
        tol_rad: float = 2e-3,
        max_iters: int = 20,
    ):
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            raise ValueError(f"site {site!r} not in the IK model")
        self.model = model
        self.site = site
        self.configuration = mink.Configuration(model, np.asarray(posture, float))
        self.frame_task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=orientation_cost)
        self.posture_task = mink.PostureTask(model, cost=posture_cost)
        self.posture_task.set_target(np.asarray(posture, float))
        self.limits = [mink.ConfigurationLimit(model)]
        self.tol_m, self.tol_rad, self.max_iters = tol_m, tol_rad, max_iters
        self._site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)

    def fk(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Site position (m) and rotation matrix [3, 3] in the model's world frame at `qpos`."""
        d = self.configuration.data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self._site_id].copy(), d.site_xmat[self._site_id].reshape(3, 3).copy()

    def solve(self, qpos_init: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """Joint positions (full qpos) putting the site at `pos` (m) with rotation `rot` [3, 3].

        Raises `ValueError` when the target is not reached within tolerance (unreachable pose).
        """
        cfg = self.configuration
        cfg.update(np.asarray(qpos_init, float))
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(np.asarray(rot, float)), np.asarray(pos, float))
        self.frame_task.set_target(target)
        for _ in range(self.max_iters):
            err = self.frame_task.compute_error(cfg)  # [6]: translation (m), rotation (rad)
            if np.linalg.norm(err[:3]) < self.tol_m and np.linalg.norm(err[3:]) < self.tol_rad:
                return cfg.q.copy()
            v = mink.solve_ik(cfg, [self.frame_task, self.posture_task], dt=1.0, solver="quadprog", damping=1e-6, limits=self.limits)
            cfg.integrate_inplace(v, 1.0)
        err = self.frame_task.compute_error(cfg)
        if np.linalg.norm(err[:3]) < 10 * self.tol_m and np.linalg.norm(err[3:]) < 10 * self.tol_rad:
            return cfg.q.copy()
        raise ValueError(
            f"IK did not reach the site target {np.round(pos, 4).tolist()} m: residual "
            f"{np.linalg.norm(err[:3]) * 1e3:.1f} mm, {np.degrees(np.linalg.norm(err[3:])):.1f} deg (out of reach or limits)"
        )
