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
* Variation per trial (seeded `rng`): an overall timing scale and a per-segment one, a random
  offset of each target within the segment's `jitter_m`, the grip moment.
* Yielding, on the segments the plan marks `on_contact` (elsewhere the person pushes through,
  e.g. the weight of a lifted cup): the operator feels the reflected contact as resistance: the
  leader stops while the reference goes on, so the deviation of the leader's gripper site from
  the reference site grows (the impedance torque K e is what the leader's RFOB estimates as the
  operator's push). When it exceeds `contact.deviation_m` for `contact.dwell_s`, the person
  yields: stops pushing (the reference becomes the leader's actual pose), pauses, then retries
  the segment from where the arm is ("yield") or, on a "realign" segment (the box meets the case
  wall), first backs off upward while shifting the hand by what it sees (the held object's
  horizontal offset from the anchor it must enter, plus a small visual error) and then retries
  the descent straight down from there. After `contact.max_retries` it pushes on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numba import njit
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation, Slerp

from ssm_imitation.keys import N_AXES
from ssm_imitation.teleop.ik import SiteIK
from ssm_imitation.teleop.plan import GRIP, Plan, Segment

GRIPPER = N_AXES - 1  # index of the gripper axis (finger A)
FRICTION_SMOOTHING = 0.05  # rad/s, velocity over which the felt Coulomb friction changes sign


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


@njit(cache=True)
def _impedance(tau, integral, q_ref, qd_ref, tau_ff, q, qd, k, d, ki_dt, i_max, tau_max, grip_moment):
    """tau = tau_ff + K e + D e' + I (I += ki_dt e, both clipped); the gripper clipped to the grip moment."""
    for a in range(tau.shape[0]):
        e = q_ref[a] - q[a]
        integral[a] = min(max(integral[a] + ki_dt[a] * e, -i_max[a]), i_max[a])
        tau[a] = min(max(tau_ff[a] + k[a] * e + d[a] * (qd_ref[a] - qd[a]) + integral[a], -tau_max[a]), tau_max[a])
    g = tau.shape[0] - 1
    tau[g] = min(max(tau[g], -grip_moment), grip_moment)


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
    time_scale: float  # +- fraction, per trial
    segment_time: float  # +- fraction, per segment
    path_scale: float  # multiplier on the plan's jitter_m
    deviation_m: float  # m, site deviation felt as contact
    dwell_s: float  # s, how long the deviation must last
    pause_s: tuple[float, float]  # s, uniform range of the pause after yielding
    backoff_m: float  # m, upward back-off before a realigned retry
    backoff_s: float  # s, duration of the back-off move
    max_retries: int  # corrections per segment, then the operator pushes on
    realign_noise_m: float  # m, std of the visual error of the realignment shift
    max_shift_m: float  # m, largest horizontal correction per retry

    @classmethod
    def from_cfg(cls, cfg) -> OperatorSettings:
        c = cfg.contact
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
            time_scale=float(cfg.variation.time_scale),
            segment_time=float(cfg.variation.segment_time),
            path_scale=float(cfg.variation.path_scale),
            deviation_m=float(c.deviation_m),
            dwell_s=float(c.dwell_s),
            pause_s=(float(c.pause_s[0]), float(c.pause_s[1])),
            backoff_m=float(c.backoff_m),
            backoff_s=float(c.backoff_s),
            max_retries=int(c.max_retries),
            realign_noise_m=float(c.realign_noise_m),
            max_shift_m=float(c.max_shift_m),
        )


def _axes(v, name: str) -> np.ndarray:
    a = np.asarray(list(v), dtype=float)
    if a.shape != (N_AXES,) or np.any(a < 0):
        raise ValueError(f"operator.{name} must be {N_AXES} non-negative numbers, got {list(v)}")
    return a


@dataclass
class _Move:
    """A resolved segment: where the site and gripper go, in how long (s)."""

    name: str
    duration_s: float
    pos: np.ndarray | None  # [3] m, site target in the leader's frame; None: hold
    rot: np.ndarray | None  # [3, 3]; None: keep
    gripper: float | None  # rad, finger-A target; None: keep
    grip: bool  # squeeze with the grip moment during and after this move
    realign: tuple[str, str] | None
    retries: int = 0
    watch: bool = True  # monitor contact during this move


@dataclass
class OperatorEvent:
    t: float  # s
    kind: str  # "yield" | "realign"
    segment: str
    deviation_m: float
    shift_m: list[float] = field(default_factory=list)


class Operator:
    """A person pushing the leader arm along a plan: `torque(t, q, qd) -> tau [8]` (N*m).

    model: the bare CRANE-X7 MjModel (the leader's); site: its gripper site; axis_qpos: qpos
    addresses of the 8 axes in `model`; q0: the arms' initial angles [8] (rad); anchors: nominal
    places (m) in the leader's frame; rng: the trial's random generator; force_gain: the bilateral
    Kf (the pair of arms feels like 2 J / Kf to the person).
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
        dt: float = 0.002,
        force_gain: float = 1.0,
    ):
        missing = plan.anchors() - set(anchors)
        if missing:
            raise ValueError(f"plan {plan.task!r} needs anchors {sorted(missing)}; the env gives {sorted(anchors)}")
        self.plan, self.s, self.rng, self.dt = plan, settings, rng, float(dt)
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
        self.seen: dict[str, np.ndarray] = {}
        self.events: list[OperatorEvent] = []
        self.grip_moment = float(rng.uniform(*settings.grip_moment))
        self.time_scale = 1.0 + float(rng.uniform(-settings.time_scale, settings.time_scale))
        self._queue = [self._resolve(seg) for seg in plan.segments]
        self._tau = np.zeros(N_AXES)
        self._integral = np.zeros(N_AXES)  # N*m
        self._ki_dt = self.s.stiffness * self.dt / self.s.integral_time_s  # N*m/rad per step
        self._gripping = False
        self._dev_time = 0.0
        self._monitor_every = max(1, int(round(0.01 / self.dt)))  # check contact every 10 ms
        self._calls = 0
        self._t_origin: float | None = None  # time (s) of the first call: the plan starts there
        # the reference at the end of the previous move: site pose, joint angles, gripper angle
        pos, rot = self.ik.fk(self._qpos)
        self._end = (pos, rot, self._qpos.copy(), float(q0[GRIPPER]))
        self._start_move(0.0)

    # ---- plan -> moves -------------------------------------------------------------------
    def _resolve(self, seg: Segment) -> _Move:
        dur = seg.duration_s * self.time_scale * (1.0 + self.rng.uniform(-self.s.segment_time, self.s.segment_time))
        pos = None
        if seg.anchor is not None:
            jitter = np.asarray(seg.jitter_m) * self.s.path_scale
            pos = self.anchors[seg.anchor] + np.asarray(seg.offset_m) + self.rng.uniform(-jitter, jitter)
        rot = None if seg.rpy_deg is None else Rotation.from_euler("xyz", seg.rpy_deg, degrees=True).as_matrix()
        grip = seg.gripper == GRIP
        gripper = np.radians(self.s.grip_close_deg) if grip else (None if seg.gripper is None else np.radians(seg.gripper))
        return _Move(seg.name, dur, pos, rot, gripper, grip, seg.realign, watch=seg.on_contact is not None)

    def _start_move(self, t: float) -> None:
        """Make the next queued move the current one, starting at time t (s)."""
        if self._queue:
            self._move = self._queue.pop(0)
        else:  # the plan is over: hold the last reference
            self._move = _Move("done", np.inf, None, None, None, self._gripping, None, watch=False)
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
        q = np.repeat(qpos0[self.axis_qpos][None], n, 0)
        qd = np.zeros((n, N_AXES))
        qdd = np.zeros((n, N_AXES))
        path = np.repeat(p0[None], n, 0)
        qpos1 = qpos0.copy()
        if moving:
            k = max(2, int(np.ceil(dur / self.s.ik_dt)) + 1)
            ts = np.linspace(0.0, dur, k)
            phase = min_jerk(ts / dur)
            slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([r0, r1])))
            rots = slerp(phase).as_matrix()
            samples = np.empty((k, self.axis_qpos.size))
            qpos = qpos0.copy()
            for i in range(k):
                qpos = self.ik.solve(qpos, p0 + phase[i] * (p1 - p0), rots[i])
                samples[i] = qpos[self.axis_qpos]
            spline = CubicSpline(ts, samples[:, :GRIPPER], bc_type="clamped")
            q[:, :GRIPPER] = spline(tg)
            qd[:, :GRIPPER] = spline(tg, 1)
            qdd[:, :GRIPPER] = spline(tg, 2)
            path = p0 + min_jerk(sg)[:, None] * (p1 - p0)
            qpos1 = qpos
            p1, r1 = self.ik.fk(qpos1)  # the end the IK reached
        q[:, GRIPPER] = g0 + min_jerk(sg) * (g1 - g0)
        qd[:, GRIPPER] = min_jerk_rate(sg) / dur * (g1 - g0)
        qdd[:, GRIPPER] = min_jerk_accel(sg) / dur**2 * (g1 - g0)
        qpos1[self.axis_qpos[GRIPPER]] = g1
        self._q, self._qd, self._path, self._n = q, qd, path, n
        self._tau_ff = qdd * self._inertia + np.tanh(qd / FRICTION_SMOOTHING) * self._friction
        self._end = (p1, r1, qpos1, g1)

    # ---- the 2 ms loop --------------------------------------------------------------------
    def torque(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Operator torque (N*m) on the leader's 8 axes at time t (s), angles q (rad), rates qd (rad/s)."""
        if self._t_origin is None:
            self._t_origin = t
        t -= self._t_origin
        i = int((t - self._t0) / self.dt + 0.5)
        if i >= self._n and np.isfinite(self._move.duration_s):
            self._start_move(self._t0 + (self._n - 1) * self.dt)
            i = int((t - self._t0) / self.dt + 0.5)
        i = min(max(i, 0), self._n - 1)
        self._calls += 1
        if self._move.watch and self._calls % self._monitor_every == 0:
            self._monitor(t, q, i)
            i = min(max(int((t - self._t0) / self.dt + 0.5), 0), self._n - 1)
        grip = self.grip_moment if self._gripping else np.inf
        _impedance(self._tau, self._integral, self._q[i], self._qd[i], self._tau_ff[i], q, qd, self.s.stiffness,
                   self.s.damping, self._ki_dt, self.s.integral_max, self.s.max_torque, grip)
        return self._tau

    def see(self, positions: dict[str, np.ndarray]) -> None:
        """What the person sees: object positions [3] (m) in the leader's frame."""
        self.seen = positions

    @property
    def segment(self) -> str:
        """Name of the move the operator is carrying out ("pause", "back_off" when correcting)."""
        return self._move.name

    @property
    def finished(self) -> bool:
        """True once every plan segment has been carried out (the operator holds still)."""
        return not np.isfinite(self._move.duration_s)

    # ---- yielding and correcting ------------------------------------------------------------
    def _monitor(self, t: float, q: np.ndarray, i: int) -> None:
        self._qpos[self.axis_qpos] = q
        pos, rot = self.ik.fk(self._qpos)
        dev = float(np.linalg.norm(pos - self._path[i]))
        self._dev_time = self._dev_time + self._monitor_every * self.dt if dev > self.s.deviation_m else 0.0
        if self._dev_time < self.s.dwell_s:
            return
        m = self._move
        if m.retries >= self.s.max_retries:
            m.watch = False  # the person pushes on
            return
        remaining = max(m.duration_s - (t - self._t0), 0.3 * m.duration_s)
        retry = _Move(m.name, remaining, m.pos, m.rot, m.gripper, m.grip, m.realign, retries=m.retries + 1)
        here = self._qpos.copy()
        here[self.axis_qpos[GRIPPER]] = self._q[i, GRIPPER]  # keep the hand as it was
        self._end = (pos, rot, here, float(self._q[i, GRIPPER]))
        pause = _Move("pause", float(self.rng.uniform(*self.s.pause_s)), None, None, None, m.grip, None, watch=False)
        inserted = [pause]
        shift = np.zeros(3)
        if m.realign is not None and m.realign[0] in self.seen:
            obj, anchor = m.realign
            shift[:2] = self.anchors[anchor][:2] - self.seen[obj][:2] + self.rng.normal(0.0, self.s.realign_noise_m, 2)
            norm = np.linalg.norm(shift[:2])
            if norm > self.s.max_shift_m:
                shift[:2] *= self.s.max_shift_m / norm
            up = pos + shift + np.array([0.0, 0.0, self.s.backoff_m])
            inserted.append(_Move("back_off", self.s.backoff_s, up, None, None, m.grip, None, watch=False))
            retry.pos = np.array([pos[0] + shift[0], pos[1] + shift[1], m.pos[2]])  # straight down from there
        self.events.append(OperatorEvent(float(t), "realign" if m.realign else "yield", m.name, dev, shift[:2].tolist()))
        self._queue[:0] = inserted + [retry]
        self._integral[:] = 0.0  # stop pushing
        self._start_move(t)
