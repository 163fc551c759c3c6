"""The simulated person at the leader arm.

The operator turns a task `Plan` into a joint reference and pushes the leader toward it with a
joint-space impedance, as a hand holding the arm does:

    tau = M qdd_ref + F tanh(qd_ref / v) + K (q_ref - q) + D (qd_ref - qd) + I
                                                  per axis, clipped to a human effort bound
    dI/dt = K (q_ref - q) / T_i                   |I| <= integral_max (a persistent offset, e.g.
                                                  joint friction, makes the person push harder)

  M qdd_ref + F tanh(qd_ref / v) is the person's internal model of the tool (people learn the
  inertia and friction of what they move; Shadmehr & Mussa-Ivaldi 1994): `feedforward` times what
  the pair of arms shows under bilateral control, inertia 2 diag(M(q0)) / Kf (the leader's mass
  matrix at the start pose) and Coulomb friction 2 frictionloss / Kf, smoothed over v = 0.05 rad/s.
  No gravity term: the leader's disturbance observer holds the arm's weight and its RFOB removes
  the modelled bias torques, so the person only feels inertia, friction and contact.

* Reference: each plan segment is a minimum-jerk move of the gripper site in Cartesian space
  (hands move along nearly straight, bell-shaped-speed paths; Flash & Hogan 1985), sampled every
  `ik_dt` s, turned into joint angles by IK on the bare CRANE-X7 (`SiteIK`, mink), and splined to
  the 2 ms grid. The gripper axis follows a minimum-jerk angle profile; while gripping, its
  torque is limited to the trial's grip moment (the person squeezes with that moment).
* Variation per trial (seeded `rng`), as a person repeating the task varies: an overall timing
  factor (log-normal, coefficient of variation `time_cv`, movement times of a repeated reach vary
  by 10-20 %) and a per-segment one (`segment_cv`); the speed profile (the minimum-jerk phase is
  warped so the peak speed comes earlier or later, `profile_skew`); the path (a sideways bow of up
  to `path_bow_m` mid-reach, and the plan's per-target `jitter_m`, which also moves the grasp
  point); pauses and hesitations between segments (`pause_prob`, `pause_s`); the grip moment.
  Optional perturbations (`perturbation.rate_hz` > 0): a brief push in free space, on the hand
  (`target: hand`; the person's impedance corrects it, and the leader's angles, the labels, carry the
  push) or on the follower arm (`target: follower`, `follower_push`: DART as published, noise in
  the arm that executes; the bilateral coupling moves the leader with it, and the person's
  impedance pulls both back toward the plan).
* What the person knows (the information rule): the nominal scene (the env's `anchors()`: where
  things are meant to be), the leader arm it holds (angles, rates: its own hand), and, at a felt
  contact, which side of the target fixture the held object touched and whether it rests on the
  fixture's floor (`touch()`, a contact the follower's torques also show). It never reads where
  the objects actually are.
* Yielding, on the segments the plan marks `on_contact` (elsewhere the person pushes through,
  e.g. the weight of a lifted cup): the operator feels the reflected contact as resistance: the
  leader stops while the reference goes on, so the deviation of the leader's gripper site from
  the reference site grows (the impedance torque K e is what the leader's RFOB estimates as the
  operator's push). When it exceeds `contact.deviation_m` for `contact.dwell_s`, the person
  yields: "yield" stops pushing (the reference becomes the leader's actual pose), pauses, then
  retries the segment from where the arm is; "realign" (placing into a tray or case) asks what was
  met: the floor ends the segment there (touch-down), a wall or rim makes the person back off
  upward, shift the hand away from it by the segment's `step_m` (1.5 times further each time the
  same wall is met again, half as far after a reversal, as one homes in), then retry straight down. After `contact.max_retries` it pushes on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from ssm_imitation.control.lockstep import impedance
from ssm_imitation.keys import N_AXES
from ssm_imitation.teleop.ik import SiteIK
from ssm_imitation.teleop.plan import GRIP, Plan, Segment

GRIPPER = N_AXES - 1  # index of the gripper axis (finger A)
FRICTION_SMOOTHING = 0.05  # rad/s, velocity over which the felt Coulomb friction changes sign
STEP_GROWTH = 1.5  # a realignment that meets the same wall again shifts this much further than the last
BOW_FULL_REACH_M = 0.2  # m: horizontal reach from which a move bows by the full drawn amount


def min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk phase 10 s^3 - 15 s^4 + 6 s^5 of the normalised time s in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def min_jerk_rate(s: np.ndarray) -> np.ndarray:
    """d/ds of `min_jerk`."""
    s = np.clip(s, 0.0, 1.0)
    return 30.0 * s**2 * (1.0 - s) ** 2


def min_jerk_accel(s: np.ndarray) -> np.ndarray:
    """d^2/ds^2 of `min_jerk`."""
    s = np.clip(s, 0.0, 1.0)
    return 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)


@dataclass
class OperatorSettings:
    """Impedance and behaviour of the simulated person (from `collect.operator`)."""

    stiffness: np.ndarray  # [8] N*m/rad
    damping: np.ndarray  # [8] N*m*s/rad
    integral_time_s: float  # s, T_i of the persistent-offset correction
    feedforward: float  # fraction of the felt inertia in the internal model (0: none, 1: exact)
    integral_max: np.ndarray  # [8] N*m, its bound
    max_torque: np.ndarray  # [8] N*m, human effort bound per axis
    grip_moment: tuple[float, float]  # N*m, per-trial uniform range of the squeeze on axis 8
    grip_close_deg: float  # finger-A reference while gripping (deg, below the contact angle)
    ik_dt: float  # s, Cartesian path sampling for IK
    time_cv: float  # coefficient of variation of the per-trial timing factor
    segment_cv: float  # coefficient of variation of each segment's duration
    profile_skew: float  # +- bound of the speed-profile warp (0 = minimum jerk)
    path_bow_m: float  # m, bound of the mid-move sideways bow of a 20 cm reach (less on shorter ones)
    path_scale: float  # multiplier on the plan's jitter_m
    pause_prob: float  # chance of a pause (hesitation) before each segment
    pause_s: tuple[float, float]  # s, uniform range of a pause (hesitation, or after yielding)
    perturbation_rate_hz: float  # expected pushes per second in free-space segments (0 = off)
    perturbation_nm: np.ndarray  # [8] N*m, peak torque of a push per axis
    perturbation_s: float  # s, duration of a push
    perturbation_target: str  # "hand" (the leader) or "follower" (the follower arm: `Operator.follower_push`)
    deviation_m: float  # m, site deviation felt as contact
    dwell_s: float  # s, how long the deviation must last
    backoff_m: float  # m, upward back-off before a realigned retry
    backoff_s: float  # s, duration of the back-off move
    max_retries: int  # corrections per segment, then the operator pushes on
    realign_noise_m: float  # m, std of the person's error in the realignment shift

    @classmethod
    def from_cfg(cls, cfg) -> OperatorSettings:
        c, v, p = cfg.contact, cfg.variation, cfg.variation.perturbation
        return cls(
            stiffness=_axes(cfg.stiffness, "stiffness"),
            damping=_axes(cfg.damping, "damping"),
            integral_time_s=float(cfg.integral_time_s),
            feedforward=float(cfg.feedforward),
            integral_max=_axes(cfg.integral_max, "integral_max"),
            max_torque=_axes(cfg.max_torque, "max_torque"),
            grip_moment=(float(cfg.grip_moment[0]), float(cfg.grip_moment[1])),
            grip_close_deg=float(cfg.grip_close_deg),
            ik_dt=float(cfg.ik_dt),
            time_cv=float(v.time_cv),
            segment_cv=float(v.segment_cv),
            profile_skew=float(v.profile_skew),
            path_bow_m=float(v.path_bow_m),
            path_scale=float(v.path_scale),
            pause_prob=float(v.pause_prob),
            pause_s=(float(v.pause_s[0]), float(v.pause_s[1])),
            perturbation_rate_hz=float(p.rate_hz),
            perturbation_nm=_axes(p.torque_nm, "variation.perturbation.torque_nm"),
            perturbation_s=float(p.duration_s),
            perturbation_target=str(p.target),
            deviation_m=float(c.deviation_m),
            dwell_s=float(c.dwell_s),
            backoff_m=float(c.backoff_m),
            backoff_s=float(c.backoff_s),
            max_retries=int(c.max_retries),
            realign_noise_m=float(c.realign_noise_m),
        )


def _axes(v, name: str) -> np.ndarray:
    a = np.asarray(list(v), dtype=float)
    if a.shape != (N_AXES,) or np.any(a < 0):
        raise ValueError(f"operator.{name} must be {N_AXES} non-negative numbers, got {list(v)}")
    return a


@dataclass
class _Move:
    """A resolved segment: where the site and gripper go, in how long (s), and how."""

    name: str
    duration_s: float
    pos: np.ndarray | None  # [3] m, site target in the leader's frame; None: hold
    rot: np.ndarray | None  # [3, 3]; None: keep
    gripper: float | None  # rad, finger-A target; None: keep
    grip: bool  # squeeze with the grip moment during and after this move
    on_contact: str | None = None  # "yield", "realign" or None (push through)
    step_m: float = 0.0  # m, first realignment shift ("realign")
    skew: float = 0.0  # speed-profile warp in [-1, 1] (0 = minimum jerk)
    bow: float = 0.0  # m, mid-move offset of the path, sideways to a horizontal reach (signed)
    retries: int = 0

    @property
    def watch(self) -> bool:
        """Whether contact is monitored during this move."""
        return self.on_contact is not None


@dataclass
class OperatorEvent:
    t: float  # s
    kind: str  # "yield" | "realign" | "touchdown" | "perturbation"
    segment: str
    deviation_m: float
    shift_m: list[float] = field(default_factory=list)


def _warp(s: np.ndarray, skew: float) -> np.ndarray:
    """Monotonic time warp of s in [0, 1] (w(0) = 0, w(1) = 1): the phase of a skewed profile."""
    return (1.0 - skew) * s + skew * s * s


class Operator:
    """A person pushing the leader arm along a plan: `torque(t, q, qd) -> tau [8]` (N*m).

    model: the bare CRANE-X7 MjModel (the leader's); site: its gripper site; axis_qpos: qpos
    addresses of the 8 axes in `model`; q0: the arms' initial angles [8] (rad); anchors: nominal
    places (m) in the leader's frame; rng: the trial's random generator; touch: what the hand feels
    of the target at a contact, `() -> (sides [2] in the leader's frame, on the floor)` (the task
    env's `touch`), None where nothing is placed; force_gain: the bilateral Kf (the pair of arms
    feels like 2 J / Kf to the person).
    """

    def __init__(
        self,
        plan: Plan,
        model: mujoco.MjModel,
        rng: np.random.Generator,
        *,
        settings: OperatorSettings,
        site: str,
        axis_qpos: np.ndarray,
        q0: np.ndarray,
        anchors: dict[str, np.ndarray],
        touch: Callable[[], tuple[np.ndarray, bool]] | None = None,
        dt: float = 0.002,
        force_gain: float = 1.0,
    ):
        missing = plan.anchors() - set(anchors)
        if missing:
            raise ValueError(f"plan {plan.task!r} needs anchors {sorted(missing)}; the env gives {sorted(anchors)}")
        self.plan, self.s, self.rng, self.dt = plan, settings, rng, float(dt)
        self.touch = touch
        self.axis_qpos = np.asarray(axis_qpos, dtype=int)
        self._qpos = np.zeros(model.nq)
        q0 = np.asarray(q0, dtype=float)
        self._qpos[self.axis_qpos] = q0
        self.ik = SiteIK(model, site, self._qpos.copy())
        data = mujoco.MjData(model)
        data.qpos[:] = self._qpos
        mujoco.mj_forward(model, data)
        diag = data.qM[model.dof_Madr]  # mass-matrix diagonal (kg*m^2), armature included
        dofs = [model.jnt_dofadr[np.flatnonzero(model.jnt_qposadr == a)[0]] for a in self.axis_qpos]
        self._inertia = settings.feedforward * 2.0 * diag[dofs] / float(force_gain)  # kg*m^2 [8]
        self._friction = settings.feedforward * 2.0 * model.dof_frictionloss[dofs] / float(force_gain)  # N*m [8]
        self.anchors = {k: np.asarray(v, dtype=float) for k, v in anchors.items()}
        self.anchors.setdefault("base", np.zeros(3))
        self.events: list[OperatorEvent] = []
        self.grip_moment = float(rng.uniform(*settings.grip_moment))
        self.time_scale = float(np.exp(rng.normal(0.0, _log_sigma(settings.time_cv))))
        self._queue = [m for seg in plan.segments for m in self._resolve(seg)]
        self._tau = np.zeros(N_AXES)
        self._integral = np.zeros(N_AXES)  # N*m
        self._ki_dt = self.s.stiffness * self.dt / self.s.integral_time_s  # N*m/rad per step
        self._gripping = False
        self._dev_time = 0.0
        self._monitor_every = max(1, int(round(0.01 / self.dt)))  # check contact every 10 ms
        self._push = np.zeros(N_AXES)  # N*m, the current perturbation (zero when none)
        self._push_left = 0  # 2 ms steps the current perturbation still lasts
        self.follower_push = np.zeros(N_AXES)  # N*m, the push on the follower's axes now (`perturbation.target: follower`)
        self._push_on_hand = settings.perturbation_target == "hand"
        self._follower_pushed = False  # follower_push holds a push to clear once it ends
        self._last_shift: np.ndarray | None = None  # m, the last realignment shift (homing in on the opening)
        self._calls = 0
        self._t_origin: float | None = None  # time (s) of the first call: the plan starts there
        # the reference at the end of the previous move: site pose, joint angles, gripper angle
        pos, rot = self.ik.fk(self._qpos)
        self._end = (pos, rot, self._qpos.copy(), float(q0[GRIPPER]))
        self._start_move(0.0)

    # ---- plan -> moves -------------------------------------------------------------------
    def _resolve(self, seg: Segment) -> list[_Move]:
        """The move(s) of one plan segment for this trial: a hesitation before it, perhaps, then the move."""
        s, rng = self.s, self.rng
        dur = seg.duration_s * self.time_scale * float(np.exp(rng.normal(0.0, _log_sigma(s.segment_cv))))
        pos = None
        if seg.anchor is not None:
            jitter = np.asarray(seg.jitter_m) * s.path_scale
            pos = self.anchors[seg.anchor] + np.asarray(seg.offset_m) + rng.uniform(-jitter, jitter)
        rot = None if seg.rpy_deg is None else Rotation.from_euler("xyz", seg.rpy_deg, degrees=True).as_matrix()
        grip = seg.gripper == GRIP
        gripper = np.radians(s.grip_close_deg) if grip else (None if seg.gripper is None else np.radians(seg.gripper))
        skew = float(rng.uniform(-s.profile_skew, s.profile_skew))
        bow = float(rng.uniform(-s.path_bow_m, s.path_bow_m))
        moves = []
        if rng.uniform() < s.pause_prob:
            moves.append(_Move("pause", float(rng.uniform(*s.pause_s)), None, None, None, False))  # a hesitation
        moves.append(_Move(seg.name, dur, pos, rot, gripper, grip, seg.on_contact, seg.step_m, skew, bow))
        return moves

    def _start_move(self, t: float) -> None:
        """Make the next queued move the current one, starting at time t (s)."""
        if self._queue:
            self._move = self._queue.pop(0)
        else:  # the plan is over: hold the last reference
            self._move = _Move("done", np.inf, None, None, None, self._gripping)
        self._t0 = t
        self._build(self._move)
        self._dev_time = 0.0

    def _build(self, m: _Move) -> None:
        """Sample the move on the 2 ms grid: joint reference q, qd [N, 8] and site path [N, 3]."""
        p0, r0, qpos0, g0 = self._end
        p1 = p0 if m.pos is None else m.pos
        r1 = r0 if m.rot is None else m.rot
        g1 = g0 if m.gripper is None else m.gripper
        if m.grip:
            self._gripping = True
        elif m.gripper is not None:
            self._gripping = False
        dur = m.duration_s if np.isfinite(m.duration_s) else self.dt
        n = int(np.floor(dur / self.dt + 1e-9)) + 1
        tg = np.arange(n) * self.dt
        sg = tg / dur
        moving = np.linalg.norm(p1 - p0) > 1e-6 or not np.allclose(r1, r0, atol=1e-6)
        # the bow is sideways to the move's horizontal direction, in proportion to its horizontal length
        # (a reach across the table curves, a straight descent into a case does not)
        across = np.array([-(p1 - p0)[1], (p1 - p0)[0], 0.0])
        reach = float(np.linalg.norm(across))
        bow = across / reach * m.bow * min(1.0, reach / BOW_FULL_REACH_M) if reach > 1e-6 else np.zeros(3)

        def site(phase):
            return p0 + phase[:, None] * (p1 - p0) + 4.0 * (phase * (1.0 - phase))[:, None] * bow

        q = np.repeat(qpos0[self.axis_qpos][None], n, 0)
        qd = np.zeros((n, N_AXES))
        qdd = np.zeros((n, N_AXES))
        path = np.repeat(p0[None], n, 0)
        qpos1 = qpos0.copy()
        if moving:
            k = max(2, int(np.ceil(dur / self.s.ik_dt)) + 1)
            ts = np.linspace(0.0, dur, k)
            phase = min_jerk(_warp(ts / dur, m.skew))
            slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([r0, r1])))
            rots = slerp(phase).as_matrix()
            points = site(phase)
            samples = np.empty((k, self.axis_qpos.size))
            qpos = qpos0.copy()
            for i in range(k):
                qpos = self.ik.solve(qpos, points[i], rots[i])
                samples[i] = qpos[self.axis_qpos]
            spline = CubicSpline(ts, samples[:, :GRIPPER], bc_type="clamped")
            q[:, :GRIPPER] = spline(tg)
            qd[:, :GRIPPER] = spline(tg, 1)
            qdd[:, :GRIPPER] = spline(tg, 2)
            path = site(min_jerk(_warp(sg, m.skew)))
            qpos1 = qpos
            p1, r1 = self.ik.fk(qpos1)  # the end the IK reached
        q[:, GRIPPER] = g0 + min_jerk(sg) * (g1 - g0)
        qd[:, GRIPPER] = min_jerk_rate(sg) / dur * (g1 - g0)
        qdd[:, GRIPPER] = min_jerk_accel(sg) / dur**2 * (g1 - g0)
        qpos1[self.axis_qpos[GRIPPER]] = g1
        self._q, self._qd, self._path, self._n = q, qd, path, n
        self._tau_ff = qdd * self._inertia + np.tanh(qd / FRICTION_SMOOTHING) * self._friction
        st = self.s  # `impedance`'s arguments after the row, the state and the grip moment, packed once a move
        self._impedance_args = (self._tau, self._integral, q, qd, self._tau_ff, st.stiffness, st.damping, self._ki_dt,
                                st.integral_max, st.max_torque)
        self._end = (p1, r1, qpos1, g1)

    # ---- the 2 ms loop --------------------------------------------------------------------
    def torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Operator torque (N*m) on the leader's 8 axes at time t (s), angles q (rad), rates qd (rad/s)."""
        if self._t_origin is None:
            self._t_origin = t
        t -= self._t_origin
        i = self._row(t)
        if i >= self._n and np.isfinite(self._move.duration_s):
            self._start_move(self._t0 + (self._n - 1) * self.dt)
            i = self._row(t)
        i = min(max(i, 0), self._n - 1)
        self._calls += 1
        if self._calls % self._monitor_every == 0:
            if self._move.watch:
                self._monitor(t, q, i)
                i = min(max(self._row(t), 0), self._n - 1)
            elif self.s.perturbation_rate_hz > 0:
                self._maybe_push(t)
        impedance(i, q, qd, self._grip_limit, *self._impedance_args)
        if self._push_left > 0:
            if self._push_on_hand:
                self._tau += self._push
            else:
                self.follower_push[:] = self._push
                self._follower_pushed = True
            self._push_left -= 1
        elif self._follower_pushed:  # a flag, not an array test, on the 2 ms path
            self.follower_push[:] = 0.0
            self._follower_pushed = False
        return self._tau

    def take_steady(self, step0: int, dt: float, limit: int) -> tuple[int, tuple | None]:
        """Claim the next k <= `limit` calls, at t = (step0 + j) dt (s), j < k, when they are the
        impedance alone (no move change, contact check or push): returns k and the `hand` argument
        of `control.lockstep.teleop_substeps`, which must then run them (the torque lands in the
        operator's torque array). (0, None) when the next call needs Python."""
        if self._t_origin is None or self._push_left > 0 or self._follower_pushed:
            return 0, None
        k = limit
        if self._move.watch or self.s.perturbation_rate_hz > 0:  # the next contact check / push draw
            k = min(k, (self._monitor_every - (self._calls + 1) % self._monitor_every) % self._monitor_every)
        if np.isfinite(self._move.duration_s):  # before the first call past the move's last row
            k = min(k, self._n - self._row(step0 * dt - self._t_origin))
            while k > 0 and self._row((step0 + k - 1) * dt - self._t_origin) >= self._n:
                k -= 1
        if k <= 0:
            return 0, None
        self._calls += k
        return k, (self._t_origin, self._t0, self.dt, self._n, self._grip_limit, self._impedance_args)

    @property
    def _grip_limit(self) -> float:
        """N*m, the bound of the gripper axis's torque: the grip moment while gripping, else none."""
        return self.grip_moment if self._gripping else np.inf

    def _row(self, t: float) -> int:
        """The current move's reference row at t (s since the plan's start), unclipped."""
        return int((t - self._t0) / self.dt + 0.5)

    @property
    def segment(self) -> str:
        """Name of the move the operator is carrying out ("pause", "back_off" when correcting)."""
        return self._move.name

    @property
    def finished(self) -> bool:
        """True once every plan segment has been carried out (the operator holds still)."""
        return not np.isfinite(self._move.duration_s)

    # ---- perturbations ----------------------------------------------------------------------
    def _maybe_push(self, t: float) -> None:
        """Start a push on the hand with probability rate * 10 ms (free-space moves, none under way)."""
        if self._push_left > 0 or self.finished or self._move.pos is None:
            return
        if self.rng.uniform() < self.s.perturbation_rate_hz * self._monitor_every * self.dt:
            self._push = self.s.perturbation_nm * self.rng.choice([-1.0, 1.0], N_AXES) * self.rng.uniform(0.5, 1.0, N_AXES)
            self._push[GRIPPER] = 0.0
            self._push_left = max(1, int(round(self.s.perturbation_s / self.dt)))
            self.events.append(OperatorEvent(float(t), "perturbation", self._move.name, 0.0))

    # ---- yielding and correcting ------------------------------------------------------------
    def _monitor(self, t: float, q: np.ndarray, i: int) -> None:
        self._qpos[self.axis_qpos] = q
        pos, rot = self.ik.fk(self._qpos)
        dev = float(np.linalg.norm(pos - self._path[i]))
        self._dev_time = self._dev_time + self._monitor_every * self.dt if dev > self.s.deviation_m else 0.0
        if self._dev_time < self.s.dwell_s:
            return
        m = self._move
        sides, floor = (np.zeros(2), False) if self.touch is None else self.touch()
        here = self._qpos.copy()
        here[self.axis_qpos[GRIPPER]] = self._q[i, GRIPPER]  # keep the hand as it was
        if m.on_contact == "realign" and floor and not sides.any():  # touch-down: the segment ends here
            self._end = (pos, rot, here, float(self._q[i, GRIPPER]))
            self.events.append(OperatorEvent(float(t), "touchdown", m.name, dev))
            self._integral[:] = 0.0
            self._start_move(t)
            return
        if m.retries >= self.s.max_retries:
            m.on_contact = None  # the person pushes on
            return
        remaining = max(m.duration_s - (t - self._t0), 0.3 * m.duration_s)
        retry = _Move(m.name, remaining, m.pos, m.rot, m.gripper, m.grip, m.on_contact, m.step_m, m.skew,
                      retries=m.retries + 1)
        self._end = (pos, rot, here, float(self._q[i, GRIPPER]))
        pause = _Move("pause", float(self.rng.uniform(*self.s.pause_s)), None, None, None, m.grip)
        inserted = [pause]
        shift = np.zeros(3)
        kind = "yield"
        if m.on_contact == "realign" and sides.any():
            kind = "realign"
            away = -sides / np.linalg.norm(sides)
            step = m.step_m
            if self._last_shift is not None and float(away @ self._last_shift[:2]) < 0:
                step = 0.5 * float(np.linalg.norm(self._last_shift[:2]))  # overshot: back by half the last shift
            elif self._last_shift is not None:  # the same wall again: not far enough, go further
                step = STEP_GROWTH * float(np.linalg.norm(self._last_shift[:2]))
            shift[:2] = away * step + self.rng.normal(0.0, self.s.realign_noise_m, 2)
            self._last_shift = shift.copy()
            up = pos + np.array([0.0, 0.0, self.s.backoff_m])  # lift clear of the wall first, then shift
            inserted += [_Move("back_off", self.s.backoff_s, up, None, None, m.grip),
                         _Move("shift", 0.5 * self.s.backoff_s, up + shift, None, None, m.grip)]
            retry.pos = np.array([pos[0] + shift[0], pos[1] + shift[1], m.pos[2]])  # straight down from there
        self.events.append(OperatorEvent(float(t), kind, m.name, dev, shift[:2].tolist()))
        self._queue[:0] = inserted + [retry]
        self._integral[:] = 0.0  # stop pushing
        self._start_move(t)


def _log_sigma(cv: float) -> float:
    """Standard deviation of log(x) for a log-normal x with coefficient of variation `cv`."""
    return float(np.sqrt(np.log1p(float(cv) ** 2)))
