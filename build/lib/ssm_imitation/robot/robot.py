"""The simulated-robot class robosuite instantiates for "CraneX7" (a fixed-base arm)."""

from __future__ import annotations

from robosuite.robots.fixed_base_robot import FixedBaseRobot

from ssm_imitation.control.composite import BilateralCompositeController, controller_config


class CraneX7Robot(FixedBaseRobot):
    """robosuite `FixedBaseRobot` for the CRANE-X7, with the BILATERAL controller by default.

    Under BILATERAL, `control` runs the part controller directly (the torques are written to the
    sim by the law) and keeps the reference source across the controller rebuild robosuite does
    at every reset. Any other robosuite controller config runs the stock path."""

    def __init__(self, robot_type: str, idn=0, composite_controller_config=None, **kwargs):
        if composite_controller_config is None:
            composite_controller_config = controller_config()
        super().__init__(robot_type, idn=idn, composite_controller_config=composite_controller_config, **kwargs)

    def _load_controller(self):
        old = self.composite_controller
        super()._load_controller()
        new = self.composite_controller
        if isinstance(old, BilateralCompositeController) and isinstance(new, BilateralCompositeController):
            new.set_reference(old.reference)

    def control(self, action, policy_step=False):
        ctrl = self.composite_controller
        if not isinstance(ctrl, BilateralCompositeController):
            return super().control(action, policy_step=policy_step)
        if policy_step:
            if len(action) != self.action_dim:
                raise ValueError(f"CraneX7 BILATERAL action must have {self.action_dim} values, got {len(action)}")
            ctrl.set_goal(action)
        ctrl.part.run_controller()
        if policy_step:
            self.recent_qpos.push(self._joint_positions)
            self.recent_actions.push(action)
