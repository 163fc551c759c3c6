"""`TaskEnv`: the table arena, the CRANE-X7 on it, exact control periods, and trial bookkeeping.

One `env.step(action)` is one model control period (`task.control_period`, or the
`control_period` override): at control step k it runs round((k+1) P/dt) - round(k P/dt) MuJoCo
substeps of dt = 2 ms, so a 25 ms period (12.5 substeps) is exact on average. robosuite's own
loop runs int(P/dt) substeps; `step` below is its loop with that count replaced. Observables are
read once per control step (robosuite reads them every substep). Reset never recompiles the XML
(robosuite `hard_reset=False`).

Frames: world as robosuite's TableArena (table top at z = TABLE_TOP_Z); the robot base sits on
the table top, BASE_FROM_BACK_EDGE in from the back edge, facing +x. Task positions in the task
config are (x, y) in that base frame (m). Poses: position (m) + quaternion (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from robosuite.environments.base import REGISTERED_ENVS
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import array_to_string
from robosuite.utils.observables import Observable, sensor

from ssm_imitation import keys
from ssm_imitation.config import episode_steps
from ssm_imitation.control.composite import NAME as CONTROLLER
from ssm_imitation.control.composite import ROBOT
from ssm_imitation.envs import detect
from ssm_imitation.envs.scene import Scene, sample_scene, scene_ranges
from ssm_imitation.robot.crane_x7 import TABLE_HEIGHT as TABLE_TOP_Z  # world height of the table top (m)
from ssm_imitation.robot.crane_x7 import CraneX7Gripper
from ssm_imitation.mujoco_raw import raw_data, raw_model

GRIPPER = CraneX7Gripper.__name__  # the one supported pairing: ROBOT with GRIPPER under CONTROLLER

TABLE_FULL_SIZE = (0.8, 0.8, 0.05)  # table (x, y, thickness) (m)
BASE_FROM_BACK_EDGE = 0.06  # robot base centre from the table's back edge (m)
TRACK_PERIOD = 0.01  # contact bookkeeping period (s), the same at every control period
RESTING_TOLERANCE = 0.02  # |centre height - upright resting height| of an object at rest (m)
BELOW_TABLE = 0.02  # object centre this far under the table top: it fell off (m)
DROP_HEIGHT = 0.0005  # an object starts this far above its support: no initial penetration (m)
# Fixture parts the item can meet, and the side of the target each faces (unit vector in the table
# plane, world x forward, y left; [0, 0] = the floor the item lands on). The operator feels which.
FIXTURE_SIDES = {"floor": (0.0, 0.0), "wall_front": (1.0, 0.0), "wall_back": (-1.0, 0.0), "wall_left": (0.0, 1.0),
                 "wall_right": (0.0, -1.0), "rim_front": (1.0, 0.0), "rim_back": (-1.0, 0.0), "rim_left": (0.0, 1.0),
                 "rim_right": (0.0, -1.0)}


@dataclass(frozen=True)
class Outcome:
    """How a trial stands (the one rule, used by collection and evaluation)."""

    success: bool | None  # object in the target, upright, released; None: the task has no success criterion
    failure_kind: str | None  # keys.FAILURE_KINDS, None on success (and for a criterion-less task without failure)

    @property
    def ok(self) -> bool:
        """A successful trial; for a task without a success criterion, one without a failure."""
        return self.failure_kind is None if self.success is None else self.success


ROBOT_PREFIX = "robot0_"  # robosuite's naming prefix of the env's one robot (robot_model.naming_prefix)


def signal_obs_name(side: str, signal: str) -> str:
    """robosuite observable name of one controller signal, e.g. "robot0_follower_torque" (with the
    robot's prefix, as robosuite names proprioception and robomimic's env wrapper expects)."""
    keys.signal_key(side, signal)  # validates
    return f"{ROBOT_PREFIX}{side}_{signal}"


def pose_obs_name(obj: str) -> str:
    """robosuite observable name of one object's pose [7]."""
    return f"{obj}_pose"


class TaskEnv(ManipulationEnv):
    """A task on the table for one CRANE-X7 under the BILATERAL controller.

    Takes robosuite's constructor arguments (those of its stock manipulation envs, e.g. Lift),
    with these task-specific meanings and defaults:

    Args:
        robots: "CraneX7" (the only robot; with its gripper and the BILATERAL controller).
        controller_configs: None (the robot's BILATERAL default) or a BILATERAL composite config,
            e.g. `load_composite_controller_config(controller="BILATERAL")`.
        use_camera_obs: add `<camera>_image` observations (H x W x 3 uint8, robosuite's image
            convention), as the stock envs do; off by default (the encoders are blind).
        use_object_obs: add the object pose observation `<object>_pose` [7] (object tasks).
        reward_scale: the reward's maximum (1 on success); None leaves it unscaled.
        reward_shaping: dense staged reward in [0, 1) before success (see `staged_reward`); else
            sparse: 1 when `_check_success()`, 0 otherwise.
        has_offscreen_renderer: build an offscreen renderer (frames via env.sim.render); None
            builds one when `use_camera_obs` needs it.
        control_freq: model control rate (Hz); the same as `control_period` = 1 / control_freq.
            Default: the task's control_period (10 Hz).
        horizon: episode limit (model steps); default the task's max_duration at the control
            period (`ssm_imitation.config.episode_steps`).
        hard_reset: reload the model at every reset (robosuite's default is True; here False:
            a reset restores the state without recompiling the XML).
        camera_names, camera_heights, camera_widths, camera_depths, camera_segmentations,
        initialization_noise, gripper_types, base_types, env_configuration, lite_physics,
        has_renderer, render_camera, render_collision_mesh, render_visual_mesh,
        render_gpu_device_id, renderer, renderer_config, ignore_done: as in robosuite.
        seed: seed of the env's generator (object placement); `reset(seed=...)` reseeds.
        task_cfg: the task config (mapping with the keys of conf/task/*.yaml); None takes the
            packaged one (`ssm_imitation.config.default_config("task", task_name)`).
        control_period: model period (s) overriding task_cfg["control_period"] (e.g. 0.025).
        compiled_substeps: run substeps in compiled code where the reference can (teleoperation
            between the operator's events, a policy past a period's first substep;
            `ssm_imitation.control.lockstep`, bit-identical to Python's); False runs each one
            through Python (the reference path, for comparison).
    Subclasses set `task_name` and, for object tasks, build `self.item` in `_load_objects`.
    """

    task_name: str = ""
    required_keys: tuple[str, ...] = ("control_period", "max_duration", "scene")

    def __init__(
        self,
        robots="CraneX7",
        env_configuration="default",
        controller_configs=None,
        gripper_types="default",
        base_types="default",
        initialization_noise=None,
        use_camera_obs=False,
        use_object_obs=True,
        reward_scale=1.0,
        reward_shaping=False,
        has_renderer=False,
        has_offscreen_renderer=None,
        render_camera="frontview",
        render_collision_mesh=False,
        render_visual_mesh=True,
        render_gpu_device_id=-1,
        control_freq=None,
        lite_physics=True,
        horizon=None,
        ignore_done=False,
        hard_reset=False,
        camera_names="agentview",
        camera_heights=256,
        camera_widths=256,
        camera_depths=False,
        camera_segmentations=None,
        renderer="mjviewer",
        renderer_config=None,
        seed=None,
        *,
        task_cfg=None,
        control_period: float | None = None,
        compiled_substeps: bool = True,
    ):
        self.compiled_substeps = bool(compiled_substeps)
        self._check_pairing(robots, controller_configs, gripper_types)
        if task_cfg is None:
            from ssm_imitation.config import default_config

            task_cfg = default_config("task", self.task_name)
        task = dict(task_cfg)
        missing = [k for k in self.required_keys if k not in task]
        if missing:
            name = type(self).__name__
            raise ValueError(f"task config for {name} lacks {missing} (see conf/task/{self.task_name}.yaml)")
        self.task_cfg = task
        self.control_period = self._period(task, control_period, control_freq)
        self.max_duration = float(task["max_duration"])
        if self.control_period <= 0 or self.max_duration <= 0:
            raise ValueError(
                f"control_period ({self.control_period} s) and max_duration ({self.max_duration} s) must be > 0"
            )
        self.scene_ranges = scene_ranges(task["scene"])  # checked now: a clear error before the model is built
        self.scene: Scene | None = None  # this trial's draw (set at reset)
        self.use_object_obs = bool(use_object_obs)
        self.reward_scale, self.reward_shaping = reward_scale, bool(reward_shaping)
        self.base_pos = np.array([-TABLE_FULL_SIZE[0] / 2 + BASE_FROM_BACK_EDGE, 0.0, TABLE_TOP_Z])
        self.item = None  # the task's free object (MujocoXMLObject), None for the motion-only tasks
        self.item_name = None
        self.fixture = None  # the target the item goes into or onto (MujocoXMLObject), moved per trial; None: none
        self.history = detect.TrialHistory()
        self._box_cache = None  # `_boxes`, per trial
        super().__init__(
            robots=robots,
            env_configuration=env_configuration,
            controller_configs=controller_configs,
            base_types=base_types,
            gripper_types=gripper_types,
            initialization_noise=initialization_noise,
            use_camera_obs=use_camera_obs,
            has_renderer=has_renderer,
            has_offscreen_renderer=bool(use_camera_obs) if has_offscreen_renderer is None else has_offscreen_renderer,
            render_camera=render_camera,
            render_collision_mesh=render_collision_mesh,
            render_visual_mesh=render_visual_mesh,
            render_gpu_device_id=render_gpu_device_id,
            control_freq=1.0 / self.control_period,
            lite_physics=lite_physics,
            horizon=episode_steps(self.max_duration, self.control_period) if horizon is None else int(horizon),
            ignore_done=ignore_done,
            hard_reset=hard_reset,
            camera_names=camera_names,
            camera_heights=camera_heights,
            camera_widths=camera_widths,
            camera_depths=camera_depths,
            camera_segmentations=camera_segmentations,
            renderer=renderer,
            renderer_config=renderer_config,
            seed=seed,
        )

    @staticmethod
    def _period(task: dict, control_period: float | None, control_freq: float | None) -> float:
        """The model period (s) from `control_period` (s), robosuite's `control_freq` (Hz) or the task's."""
        if control_freq is not None:
            if not float(control_freq) > 0:
                raise ValueError(f"control_freq must be > 0 Hz, got {control_freq}")
            from_freq = 1.0 / float(control_freq)
            if control_period is not None and abs(float(control_period) - from_freq) > 1e-9:
                raise ValueError(f"control_period={control_period} s and control_freq={control_freq} Hz disagree; give one")
            return from_freq
        return float(task["control_period"] if control_period is None else control_period)

    def _check_pairing(self, robots, controller_configs, gripper_types) -> None:
        """One CraneX7 with its gripper under BILATERAL, else a one-line ValueError naming the pairing."""
        name = type(self).__name__
        robot_list = list(robots) if isinstance(robots, (list, tuple)) else [robots]
        if robot_list != [ROBOT]:
            raise ValueError(f"{name} runs one {ROBOT} under the {CONTROLLER} controller; robots={robots!r} is not supported")
        configs = controller_configs if isinstance(controller_configs, (list, tuple)) else [controller_configs]
        kinds = [c.get("type") if isinstance(c, dict) else c for c in configs if c is not None]
        if any(k != CONTROLLER for k in kinds):
            raise ValueError(f"{name} needs the {CONTROLLER} controller, got {kinds}; leave controller_configs unset "
                             f"or pass load_composite_controller_config(controller={CONTROLLER!r})")
        grippers = gripper_types if isinstance(gripper_types, (list, tuple)) else [gripper_types]
        if any(g not in ("default", GRIPPER) for g in grippers):
            raise ValueError(f"{name} needs the {GRIPPER} (axis 8 of {CONTROLLER}); gripper_types={gripper_types!r} "
                             "is not supported")

    # ----- model -----------------------------------------------------------------------------
    def world(self, xy_base) -> np.ndarray:
        """World point (m) on the table top at (x, y) in the robot base frame."""
        x, y = (float(v) for v in xy_base)
        return self.base_pos + np.array([x, y, 0.0])

    def _load_objects(self) -> list:
        """Task objects (free item and fixed fixtures, positioned); none for motion-only tasks."""
        return []

    def _load_model(self):
        super()._load_model()
        self.robots[0].robot_model.set_base_xpos(self.base_pos)
        arena = TableArena(table_full_size=TABLE_FULL_SIZE, table_offset=(0.0, 0.0, TABLE_TOP_Z))
        arena.set_origin([0, 0, 0])
        objects = self._load_objects()
        if self.item is not None:
            self.item_home = self.world(self.task_cfg["object_pos"])  # nominal centre of the underside (m)
            self.item_bottom = self.item.bottom_offset  # [3] body origin -> underside (m), from the MJCF
            self.item.get_obj().set("pos", array_to_string(self.item_home - self.item_bottom))
        self.model = ManipulationTask(
            mujoco_arena=arena, mujoco_robots=[self.robots[0].robot_model], mujoco_objects=objects
        )

    def _setup_references(self):
        super()._setup_references()
        m = self.sim.model
        gripper = self.robots[0].gripper["right"]
        self._gripper_geoms = frozenset(m.geom_name2id(g) for g in gripper.contact_geoms)
        self._finger_qpos = m.get_joint_qpos_addr(gripper.joints[0])
        # robosuite calls this at every reset; the nominal values the scene scales and moves are read
        # once per compiled model (the scene changes the model in place)
        nominal = getattr(self, "_nominal_of", None) is not m
        self._nominal_of = m
        if self.item is not None:
            self._item_qpos = m.get_joint_qpos_addr(self.item.joints[0])
            self._item_geoms = frozenset(m.geom_name2id(g) for g in self.item.contact_geoms)
            if nominal:
                body = m.body_name2id(self.item.root_body)
                geoms = sorted(self._item_geoms)
                self._item_physics = (body, geoms, float(m.body_mass[body]), m.body_inertia[body].copy(),
                                      m.geom_friction[geoms, 0].copy())
        self._fixture_body = None
        self._fixture_parts: dict[int, np.ndarray] = {}  # geom id -> side it faces (unit [x, y], 0 = floor)
        if self.fixture is not None:
            self._fixture_body = m.body_name2id(self.fixture.root_body)
            if nominal:
                self._fixture_home = m.body_pos[self._fixture_body].copy()  # nominal origin (m, world)
            prefix = self.fixture.naming_prefix
            for name in self.fixture.contact_geoms:
                part = name.removeprefix(prefix)
                if part in FIXTURE_SIDES:
                    self._fixture_parts[m.geom_name2id(name)] = np.asarray(FIXTURE_SIDES[part], float)

    def _setup_observables(self):
        observables = super()._setup_observables()
        for obs in observables.values():  # the robot's proprio: the controller signals replace them
            if obs.modality != "image":  # camera images (use_camera_obs) stay, as in the stock envs
                obs.set_enabled(False)
        rate = 1.0 / self.control_period
        assert self.robots[0].robot_model.naming_prefix == ROBOT_PREFIX
        for side in (keys.FOLLOWER, keys.LEADER):
            for signal in keys.SIGNALS:
                name = signal_obs_name(side, signal)

                @sensor(modality="controller")
                def read(obs_cache, _key=(side, signal)):
                    return np.array(self.signals()[_key])

                read.__name__ = name
                observables[name] = Observable(name=name, sensor=read, sampling_rate=rate)
        if self.item is not None and self.use_object_obs:
            name = pose_obs_name(self.item_name)

            @sensor(modality="object")
            def pose(obs_cache):
                return self.item_pose()

            pose.__name__ = name
            observables[name] = Observable(name=name, sensor=pose, sampling_rate=rate)
        return observables

    # ----- reset and step --------------------------------------------------------------------
    def set_seed(self, seed: int | None) -> None:
        """Reseed the env's generator (the scene of the following resets)."""
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None):
        """Start a trial; `seed` reseeds the env's generator first (same seed, same placement)."""
        if seed is not None:
            self.set_seed(seed)
        return super().reset()

    def _reset_internal(self):
        super()._reset_internal()
        self._box_cache = None
        if self.deterministic_reset:  # robosuite's reset_from_xml_string: the loaded model is the scene
            self.scene = None
        else:
            self.scene = sample_scene(self.scene_ranges, self.rng)
            self._apply_scene(self.scene)
        if self.item is not None:
            self._item_start = self.sim.data.qpos[self._item_qpos[0] : self._item_qpos[0] + 3].copy()
        self.robots[0].composite_controller.sync()  # signals valid at t = 0 (sync runs mj_forward)
        self.history = detect.TrialHistory()
        self._substep = 0

    def _apply_scene(self, scene: Scene) -> None:
        """Place the target and the item and set the item's mass and friction for this trial."""
        m = self.sim.model
        self._box_cache = None
        if self._fixture_body is not None:
            m.body_pos[self._fixture_body] = self._fixture_home + np.array([*scene.target_offset, scene.target_height])
        if self.item is not None:
            body, geoms, mass, inertia, friction = self._item_physics
            m.body_mass[body] = mass * scene.mass_scale
            m.body_inertia[body] = inertia * scene.mass_scale
            m.geom_friction[geoms, 0] = friction * scene.friction_scale
            ox, oy = scene.object_offset
            pos = self.item_home + np.array([ox, oy, DROP_HEIGHT]) - self.item_bottom
            self.sim.data.set_joint_qpos(self.item.joints[0], np.concatenate([pos, [1.0, 0.0, 0.0, 0.0]]))
        self.sim.forward()

    @property
    def target_origin(self) -> np.ndarray | None:
        """This trial's origin of the target fixture (m, world): nominal + offset + pad height."""
        return None if self._fixture_body is None else self.sim.model.body_pos[self._fixture_body].copy()

    def substeps(self, k: int) -> int:
        """MuJoCo substeps run at control step k: round((k+1) P/dt) - round(k P/dt), halves rounded up."""
        ratio = self.control_period / self.model_timestep
        return int(np.floor((k + 1) * ratio + 0.5)) - int(np.floor(k * ratio + 0.5))

    def step(self, action):
        """One control period; returns robosuite's (observations, reward, done, info), info holding
        "success" and "failure_kind" (as outcome())."""
        if self.done:
            raise ValueError("executing action in terminated episode")
        if len(action) != self.action_dim:
            raise ValueError(f"action must have {self.action_dim} values, got {len(action)}")
        n = self.substeps(self.timestep)
        self.timestep += 1
        track_every = max(1, int(round(TRACK_PERIOD / self.model_timestep)))
        track = self.item is not None
        # robosuite's substep (sim.step1, _pre_action, sim.step2) with its lookups hoisted: one robot,
        # its action checked above; past the first substep (the policy step) robot.control under
        # BILATERAL runs only the part controller, so that is called directly, or runs whole
        # substeps in compiled code up to the next bookkeeping where the reference can (run_steady).
        model, data = raw_model(self.sim), raw_data(self.sim)
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        robot = self.robots[0]
        part = robot.composite_controller.part
        run, steady = part.run_controller, (part.run_steady if part.steady and self.compiled_substeps else None)
        i = 0
        while i < n:
            k = 0
            if i > 0 and steady is not None:
                k = steady(min(n - i, track_every - self._substep % track_every) if track else n - i)
            if k == 0:
                step1(model, data)
                if i == 0:
                    robot.control(action, policy_step=True)
                else:
                    run()
                step2(model, data)
                k = 1
            i += k
            self._substep += k
            if track and self._substep % track_every == 0:
                self._track()
        self.cur_time = self._substep * self.model_timestep
        reward, done, info = self._post_action(action)
        if self.viewer is not None and self.renderer != "mujoco":
            self.viewer.update()
        return self._get_observations(force_update=True), reward, done, info

    def _post_action(self, action):
        """Saturation flag, horizon, and the trial outcome (one contact query) with its reward."""
        self.history.count_period(bool(self.robots[0].composite_controller.saturated()))
        self.done = self.timestep >= self.horizon and not self.ignore_done
        outcome = self.outcome()
        return self._reward(outcome), self.done, {"success": bool(outcome.success),
                                                 "failure_kind": outcome.failure_kind}

    def reward(self, action=None) -> float:
        """robosuite's reward of the current state: sparse 1 on success (`_check_success`), else 0;
        with `reward_shaping`, `staged_reward()` before success. Scaled to `reward_scale`."""
        return self._reward(self.outcome())

    def _reward(self, outcome: Outcome) -> float:
        r = 1.0 if outcome.success else (self.staged_reward() if self.reward_shaping else 0.0)
        return r if self.reward_scale is None else r * float(self.reward_scale)

    def _check_success(self) -> bool:
        """robosuite's success test: the task's one rule, `outcome().success` (False for the
        motion-only tasks, which have no success criterion)."""
        return bool(self.outcome().success)

    def staged_reward(self) -> float:
        """Dense reward in [0, 1) (object tasks; 0 for the motion-only tasks), as robosuite's stock
        envs stage it: reach 0.25 (1 - tanh(10 d)), d = grip site to object centre (m); grasp 0.25
        while the gripper touches the object; place 0.5 (1 - tanh(10 p)), p = horizontal distance
        of the object centre from the target centre (m). Success gives 1 (`reward`)."""
        if self.item is None:
            return 0.0
        gripper = self.robots[0].gripper["right"]
        d = self._gripper_to_target(gripper, self.item.root_body, target_type="body", return_distance=True)
        touching = self._item_contacts()[0]
        p = float(np.linalg.norm((self.item_pose()[:3] - self.target_centre())[:2]))
        return 0.25 * (1.0 - np.tanh(10.0 * d)) + 0.25 * float(touching) + 0.5 * (1.0 - np.tanh(10.0 * p))

    # ----- what the trial looks like ---------------------------------------------------------
    def signals(self) -> dict:
        """The controller's latest signals: {(side, signal): np.ndarray[8]} (rad, rad/s, N*m)."""
        return self.robots[0].composite_controller.signals()

    @property
    def saturated(self) -> bool:
        """Some axis hit its torque limit during this trial."""
        return self.history.saturated

    @property
    def held_commands(self) -> int:
        """Actions of this trial held to the joint ranges and torque limits (the controller's `held`)."""
        return int(self.robots[0].composite_controller.held)

    def item_pose(self) -> np.ndarray:
        """[7] pose of the task object: centre (m) + quaternion (w, x, y, z)."""
        a = self._item_qpos[0]
        return self.sim.data.qpos[a : a + 7].copy()

    def object_poses(self) -> dict[str, np.ndarray]:
        """Poses [7] of the free task objects by name ({} for motion-only tasks)."""
        return {} if self.item is None else {self.item_name: self.item_pose()}

    def anchors(self) -> dict[str, np.ndarray]:
        """Nominal world points (m) the operator aims at (no placement noise)."""
        return {}

    def _item_contacts(self) -> tuple[bool, bool, list[int]]:
        """(touching the gripper, touching anything else, the fixture geoms touched) for the item."""
        touching = supported = False
        parts = []
        item, grip, fixture = self._item_geoms, self._gripper_geoms, self._fixture_parts
        for g1, g2 in self.sim.data.contact.geom.tolist():  # a few to a few tens of pairs
            other = g2 if g1 in item else g1 if g2 in item else None
            if other is not None:
                if other in grip:
                    touching = True
                else:
                    supported = True
                    if other in fixture:
                        parts.append(other)
        return touching, supported, parts

    def touch(self) -> tuple[np.ndarray, bool]:
        """What the hand holding the item feels of the target fixture now: the sum of the unit sides
        ([x, y], world) of the walls or rims the item touches (zero: none), and whether it rests on
        the fixture's floor. The operator's cue (teleop.operator); the follower's torques show the
        same contact (docs/demonstrations.md, "Collection")."""
        if self.item is None:
            return np.zeros(2), False
        sides = [self._fixture_parts[g] for g in self._item_contacts()[2]]
        walls = [v for v in sides if v.any()]
        return (np.sum(walls, axis=0) if walls else np.zeros(2)), len(walls) < len(sides)

    def _track(self) -> None:
        """Trial bookkeeping every TRACK_PERIOD (contacts, free flight, displacement, phases)."""
        touching, supported, parts = self._item_contacts()
        pose = self.item_pose()
        kinds = {"side" if self._fixture_parts[g].any() else "floor" for g in parts}
        self.history.update(self._substep * self.model_timestep, touching, supported,
                            math.dist(pose[:3].tolist(), self._item_start.tolist()), rise=float(pose[2] - self._item_start[2]),
                            over_target=self._over_target(pose[:3]), in_target=self._in_target(pose[:3]),
                            fixture=tuple(kinds))

    def _over_target(self, pos: np.ndarray) -> bool:
        """Whether an object centre at `pos` (m, world) is above the task's target footprint."""
        centre, half = self._boxes()[0]
        return detect.inside_box(pos[:2], centre, half)

    def _in_target(self, pos: np.ndarray) -> bool:
        """Whether an object centre at `pos` (m, world) rests in the task's target."""
        centre, half = self._boxes()[1]
        return detect.inside_box(pos, centre, half)

    def target_centre(self) -> np.ndarray:
        """World point (m) where the object's centre rests when it stands upright in the target."""
        raise NotImplementedError(f"{type(self).__name__} has no target")

    def _target_boxes(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """This trial's target as world-axis-aligned boxes (centre, half size; m, world): the
        footprint an object centre is over ([2]), and where it rests in the target ([3])."""
        raise NotImplementedError(f"{type(self).__name__} has no target")

    def _boxes(self) -> tuple[tuple[list, list], tuple[list, list]]:
        """`_target_boxes` in plain floats, computed once a trial (the fixture moves only at reset;
        the bookkeeping asks at 100 Hz)."""
        if self._box_cache is None:
            self._box_cache = tuple((np.asarray(c, float).tolist(), np.asarray(h, float).tolist()) for c, h in self._target_boxes())
        return self._box_cache

    def object_state(self) -> detect.ObjectState:
        """The item's state for the detectors, from the current simulation state."""
        pose = self.item_pose()
        touching = self._item_contacts()[0]
        return detect.ObjectState(
            pos=pose[:3],
            quat=pose[3:],
            in_target=self._in_target(pose[:3]),
            touching_gripper=touching,
            fingers_open=bool(self.sim.data.qpos[self._finger_qpos] >= self.task_cfg["release_angle"]),
        )

    def outcome(self) -> Outcome:
        """The trial's outcome if it ended now. Object tasks: success (object in the target,
        upright, released) or the first failure kind that applies (detect.failure_kind). Motion-only
        tasks have no success criterion: success None, failure "saturation" if the torque limits
        bound for a sustained share of the trial (detect.SATURATION_SHARE), else None."""
        if self.item is None:
            return Outcome(None, "saturation" if self.history.saturation_failed else None)
        state, limit = self.object_state(), self.task_cfg["tilt_limit"]
        below = bool(state.pos[2] < TABLE_TOP_Z - BELOW_TABLE)
        why = detect.failure_kind(state, self.history, limit, below)  # None exactly on success
        return Outcome(why is None, why)


REGISTERED_ENVS.pop(TaskEnv.__name__)  # a base class, not a task (robosuite registers every env class)
