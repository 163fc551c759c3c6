"""Four-channel bilateral control per axis, with a disturbance observer (DOB) and a reaction force
observer (RFOB), on two MuJoCo arms (leader, follower) or on a follower and a given leader response.

Per axis i, side s in {leader, follower}, other side o (all 8 axes at once, every 2 ms):

    theta_s          encoder angle (rad), optionally quantised to `encoder_counts` per revolution
    omega_s          pseudo-derivative  g_v s / (s + g_v) of theta_s (rad/s)
    J_s              nominal inertia (kg*m^2): diagonal of the MuJoCo mass matrix (armature included),
                     at every step ("scheduled") or frozen at reset ("constant")
    tau_m            motor torque applied over the last step, as the servo measures it (current
                     quantisation and optional Gaussian noise) (N*m)
    DOB              tau_dis  = g_d/(s+g_d) (tau_m + g_d J omega) - g_d J omega
    RFOB             tau_reac = g_r/(s+g_r) (tau_m + g_r J omega - tau_known) - g_r J omega
                     tau_known = MuJoCo qfrc_bias (gravity, Coriolis, centrifugal), so the RFOB is
                     the *external* torque with the sign convention tau_reac = -(applied external
                     torque); unmodelled joint friction stays in it, as on the real arm.
    law              tau_ref_s = J_s/2 (Kp (theta_o - theta_s) + Kd (omega_o - omega_s))
                                 - Kf/2 (tau_reac_s + tau_reac_o)
                     tau_m_s   = clip(tau_ref_s + tau_dis_s, servo limit)
    servo limit      +-stall torque; while motoring, the motor's torque-speed line
                     stall * (1 - |qd| / no-load speed) (4.817 rad/s at 12 V)

The DOB makes each joint its nominal inertia driven by tau_ref (within its bandwidth). Then the
difference mode obeys  a_d = -Kp theta_d - Kd omega_d  (theta_d = theta_l - theta_f -> 0) and the
common mode  J (a_l + a_f) = -Kf (tau_reac_l + tau_reac_f): in contact (no common-mode motion)
tau_l + tau_f -> 0, in free space the sum is the inertial torque of the motion (the operator feels
2J/Kf plus both arms' friction). Sign convention: reaction = minus the applied
external torque, so an operator pushing the leader by +u reads tau_l ~ -u.

Nominal inertia: the diagonal of the mass matrix changes about 2x with pose on joints 1-2 (the
armature dominates the wrist); with a constant J the RFOB reads (J_true - J) * acceleration as an
external torque, so "scheduled" (the current diagonal, one read per step) is the default. The
off-diagonal coupling is left to the DOB, as on a real arm with a diagonal model.

Filters are discretised by backward Euler (s -> (1 - z^-1) / dt), which keeps unit DC gain and an
exact steady-state velocity for a ramp.

Axis 8 is gripper finger A; finger B is a mimic (q_B = q_A), so its inertia and bias torque are
added to axis 8's (virtual work of the constraint).

The loop is allocation-free numba code on the MuJoCo data arrays; `BilateralLaw` holds the state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from ssm_imitation.keys import N_AXES

FOLLOWER_SIDE, LEADER_SIDE = 0, 1

# State rows, per side and axis.
S_THETA, S_OMEGA, S_YDOB, S_YRFOB, S_TAUM, S_TAUDIS, S_TAUREAC, S_J, S_JCONST, N_STATE = range(10)
# Parameter vector entries.
P_KP, P_KD, P_KF, P_GV, P_GD, P_GR, P_DT, P_RES, P_SCHED, P_W0, N_PARAM = range(11)
# Index rows, per side: qpos address, dof address, mass-matrix diagonal address, actuator id,
# mimic dof address (-1: none), mimic mass-matrix diagonal address (-1: none).
I_QPOS, I_DOF, I_MADR, I_ACT, I_MIMIC_DOF, I_MIMIC_MADR, N_INDEX = range(7)

XM430_TORQUE_STEP = 1.783 * 2.69e-3  # N*m per current count (torque constant * 2.69 mA)
XM540_TORQUE_STEP = 2.409 * 2.69e-3
_NO_NOISE = np.zeros((0, 2, N_AXES))  # `BilateralLaw.noise_block` with the noise off


@dataclass(frozen=True)
class BilateralParams:
    """Gains, cut-offs and sensing options of the law, from the `bilateral` config subtree (whose
    YAML, conf/bilateral/default.yaml, holds the defaults and where they come from)."""

    kp: float  # position gain (1/s^2)
    kd: float  # velocity gain (1/s)
    kf: float  # force gain (-)
    cutoff_velocity: float  # pseudo-differentiation cut-off (rad/s)
    cutoff_dob: float  # disturbance observer cut-off (rad/s)
    cutoff_rfob: float  # reaction force observer cut-off (rad/s)
    nominal_inertia: str  # "scheduled" (mass-matrix diagonal every step) or "constant" (at reset)
    encoder_counts: int  # counts per revolution; 0 = ideal angle
    torque_quantisation: bool  # servo current resolution (2.69 mA * torque constant)
    torque_noise_std: float  # N*m, Gaussian noise on the measured motor torque
    seed: int  # for the torque noise
    no_load_speed: float  # rad/s, servo no-load speed (torque-speed line); 0 = off

    _NUMERIC = {"kp": float, "kd": float, "kf": float, "cutoff_velocity": float, "cutoff_dob": float,
                "cutoff_rfob": float, "torque_noise_std": float, "encoder_counts": int, "seed": int,
                "no_load_speed": float}

    def __post_init__(self):
        for name in ("kp", "kd", "kf", "cutoff_velocity", "cutoff_dob", "cutoff_rfob"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"bilateral.{name} must be a positive finite number, got {v!r}")
        if self.nominal_inertia not in ("scheduled", "constant"):
            raise ValueError(f"bilateral.nominal_inertia must be 'scheduled' or 'constant', got {self.nominal_inertia!r}")
        if int(self.encoder_counts) < 0:
            raise ValueError(f"bilateral.encoder_counts must be >= 0 (0 = off), got {self.encoder_counts!r}")
        if not (self.no_load_speed >= 0):
            raise ValueError(f"bilateral.no_load_speed must be >= 0 rad/s (0 = off), got {self.no_load_speed!r}")
        if not (self.torque_noise_std >= 0):
            raise ValueError(f"bilateral.torque_noise_std must be >= 0 N*m, got {self.torque_noise_std!r}")

    @classmethod
    def from_config(cls, cfg: Mapping) -> "BilateralParams":
        """Build from the `bilateral` config subtree (DictConfig or dict, resolved); unknown keys are an
        error. `cutoff` is the default of the three cut-offs; `policy_reference` is not the law's."""
        d = {k: v for k, v in cfg.items() if k not in ("cutoff", "policy_reference")}
        for k in ("cutoff_velocity", "cutoff_dob", "cutoff_rfob"):
            if d.get(k) is None and cfg.get("cutoff") is not None:
                d[k] = cfg["cutoff"]
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise KeyError(f"unknown bilateral config keys {unknown}; known: {sorted(cls.__dataclass_fields__)} + cutoff, policy_reference")
        missing = sorted(set(cls.__dataclass_fields__) - set(d))
        if missing:
            raise KeyError(f"bilateral config lacks {missing} (conf/bilateral/default.yaml has them all)")
        for k, kind in cls._NUMERIC.items():
            if k in d:
                try:
                    d[k] = kind(d[k])
                except (TypeError, ValueError):
                    raise ValueError(f"bilateral.{k} must be a number, got {d[k]!r}") from None
        return cls(**d)


# ----------------------------------------------------------------------------------------------
# numba kernels


@njit(cache=True, inline="always")
def _quantise(x, step):
    if step > 0.0:
        return np.floor(x / step + 0.5) * step
    return x


@njit(cache=True)
def _observe(st, p, tau_step, noise, qpos, qm, bias, idx):
    """Sensor update of one side: encoder angle, pseudo-derivative, nominal inertia, DOB, RFOB."""
    dt = p[P_DT]
    gv, gd, gr = p[P_GV], p[P_GD], p[P_GR]
    for i in range(st.shape[1]):
        th = _quantise(qpos[idx[I_QPOS, i]], p[P_RES])
        w = (st[S_OMEGA, i] + gv * (th - st[S_THETA, i])) / (1.0 + gv * dt)
        st[S_THETA, i] = th
        st[S_OMEGA, i] = w
        b = bias[idx[I_DOF, i]]
        if idx[I_MIMIC_DOF, i] >= 0:
            b += bias[idx[I_MIMIC_DOF, i]]
        if p[P_SCHED] > 0.0:
            j = qm[idx[I_MADR, i]]
            if idx[I_MIMIC_MADR, i] >= 0:
                j += qm[idx[I_MIMIC_MADR, i]]
        else:
            j = st[S_JCONST, i]
        st[S_J, i] = j
        tm = _quantise(st[S_TAUM, i], tau_step[i]) + noise[i]
        yd = (st[S_YDOB, i] + gd * dt * (tm + gd * j * w)) / (1.0 + gd * dt)
        yr = (st[S_YRFOB, i] + gr * dt * (tm + gr * j * w - b)) / (1.0 + gr * dt)
        st[S_YDOB, i] = yd
        st[S_YRFOB, i] = yr
        st[S_TAUDIS, i] = yd - gd * j * w
        st[S_TAUREAC, i] = yr - gr * j * w


@njit(cache=True)
def _law(st, other_theta, other_omega, other_reac, p, limit, qvel, ctrl, idx):
    """Four-channel law for one side; writes the saturated motor torque to `ctrl`. Returns 1.0 if saturated.

    Servo limit: +-stall torque, and while motoring the torque-speed line of the motor at 12 V,
    stall * (1 - |qd| / no-load speed), using the joint's true speed (back-EMF is physics)."""
    kp, kd, kf, w0 = p[P_KP], p[P_KD], p[P_KF], p[P_W0]
    sat = 0.0
    for i in range(st.shape[1]):
        tref = 0.5 * st[S_J, i] * (kp * (other_theta[i] - st[S_THETA, i]) + kd * (other_omega[i] - st[S_OMEGA, i]))
        tref -= 0.5 * kf * (st[S_TAUREAC, i] + other_reac[i])
        tm = tref + st[S_TAUDIS, i]
        hi, lo = limit[i], -limit[i]
        if w0 > 0.0:
            qd = qvel[idx[I_DOF, i]]
            if qd > 0.0:
                hi = limit[i] * max(0.0, 1.0 - qd / w0)
            elif qd < 0.0:
                lo = -limit[i] * max(0.0, 1.0 + qd / w0)
        if tm > hi:
            tm = hi
            sat = 1.0
        elif tm < lo:
            tm = lo
            sat = 1.0
        st[S_TAUM, i] = tm
        ctrl[idx[I_ACT, i]] = tm
    return sat


@njit(cache=True)
def teleop_step(st, p, limit, tau_step, noise, f_qpos, f_qvel, f_qm, f_bias, f_ctrl, l_qpos, l_qvel, l_qm, l_bias, l_ctrl, idx):
    """One 2 ms step of both arms: observe both, then the law on both. Returns 1.0 if any axis saturated."""
    fs, ls = st[FOLLOWER_SIDE], st[LEADER_SIDE]
    _observe(fs, p, tau_step, noise[FOLLOWER_SIDE], f_qpos, f_qm, f_bias, idx[FOLLOWER_SIDE])
    _observe(ls, p, tau_step, noise[LEADER_SIDE], l_qpos, l_qm, l_bias, idx[LEADER_SIDE])
    sf = _law(fs, ls[S_THETA], ls[S_OMEGA], ls[S_TAUREAC], p, limit, f_qvel, f_ctrl, idx[FOLLOWER_SIDE])
    sl = _law(ls, fs[S_THETA], fs[S_OMEGA], fs[S_TAUREAC], p, limit, l_qvel, l_ctrl, idx[LEADER_SIDE])
    return max(sf, sl)


@njit(cache=True)
def policy_step(st, p, limit, tau_step, noise, f_qpos, f_qvel, f_qm, f_bias, f_ctrl, ref_theta, ref_tau, idx):
    """One 2 ms step of the follower against a given leader response (angle rad, reaction torque N*m).

    The leader side's velocity is the same pseudo-derivative of the given angle."""
    fs, ls = st[FOLLOWER_SIDE], st[LEADER_SIDE]
    _observe(fs, p, tau_step, noise[FOLLOWER_SIDE], f_qpos, f_qm, f_bias, idx[FOLLOWER_SIDE])
    gv, dt = p[P_GV], p[P_DT]
    for i in range(ls.shape[1]):
        ls[S_OMEGA, i] = (ls[S_OMEGA, i] + gv * (ref_theta[i] - ls[S_THETA, i])) / (1.0 + gv * dt)
        ls[S_THETA, i] = ref_theta[i]
        ls[S_TAUREAC, i] = ref_tau[i]
    return _law(fs, ls[S_THETA], ls[S_OMEGA], ls[S_TAUREAC], p, limit, f_qvel, f_ctrl, idx[FOLLOWER_SIDE])


@njit(cache=True)
def _reset_side(st, p, tau_step, qpos, qm, bias, limit, idx):
    """Rest state at the current pose: DOB output = bias torque (gravity held), RFOB output = 0."""
    for i in range(st.shape[1]):
        th = _quantise(qpos[idx[I_QPOS, i]], p[P_RES])
        b = bias[idx[I_DOF, i]]
        j = qm[idx[I_MADR, i]]
        if idx[I_MIMIC_DOF, i] >= 0:
            b += bias[idx[I_MIMIC_DOF, i]]
            j += qm[idx[I_MIMIC_MADR, i]]
        tm = min(max(b, -limit[i]), limit[i])
        tmeas = _quantise(tm, tau_step[i])
        st[S_THETA, i] = th
        st[S_OMEGA, i] = 0.0
        st[S_J, i] = j
        st[S_JCONST, i] = j
        st[S_TAUM, i] = tm
        st[S_YDOB, i] = tmeas
        st[S_TAUDIS, i] = tmeas
        st[S_YRFOB, i] = tmeas - b
        st[S_TAUREAC, i] = tmeas - b


# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ArmBinding:
    """Where one arm's 8 axes live in its MuJoCo model (index arrays into qpos, qvel/dof, qM, ctrl)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    index: np.ndarray  # int64 [N_INDEX, 8]
    torque_limit: np.ndarray  # N*m [8]
    torque_step: np.ndarray  # N*m [8], servo current resolution

    @classmethod
    def from_names(cls, model, data, joints: list[str], actuators: list[str], mimic: str) -> "ArmBinding":
        """`joints`, `actuators`: names of the 8 axes in order (axis 8 = finger A); `mimic`: finger B's joint."""
        return cls.from_ids(model, data, [model.joint(j).id for j in joints], [model.actuator(a).id for a in actuators], model.joint(mimic).id)

    @classmethod
    def from_ids(cls, model, data, joints, actuators, mimic: int) -> "ArmBinding":
        """Same with joint and actuator ids."""
        if len(joints) != N_AXES or len(actuators) != N_AXES:
            raise ValueError(f"need {N_AXES} joints and actuators, got {len(joints)} and {len(actuators)}")
        idx = np.full((N_INDEX, N_AXES), -1, dtype=np.int64)
        for i, (j, a) in enumerate(zip(joints, actuators)):
            if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or model.actuator_trnid[a, 0] != j:
                raise ValueError(f"actuator {a} does not drive joint {j} (axis {i + 1})")
            idx[I_QPOS, i] = model.jnt_qposadr[j]
            idx[I_DOF, i] = model.jnt_dofadr[j]
            idx[I_MADR, i] = model.dof_Madr[model.jnt_dofadr[j]]
            idx[I_ACT, i] = a
        idx[I_MIMIC_DOF, N_AXES - 1] = model.jnt_dofadr[mimic]
        idx[I_MIMIC_MADR, N_AXES - 1] = model.dof_Madr[model.jnt_dofadr[mimic]]
        lim = model.actuator_ctrlrange[idx[I_ACT], 1].astype(np.float64)
        if np.any(lim <= 0):
            raise ValueError(f"actuator torque limits must be positive (N*m), got {lim}")
        # XM540-W270 on axis 2 (the servo with the 10.6 N*m limit), XM430-W350 elsewhere.
        step = np.where(lim > 5.0, XM540_TORQUE_STEP, XM430_TORQUE_STEP)
        return cls(model, data, idx, lim, step)


class BilateralLaw:
    """State and parameters of the bilateral loop; `step_teleop` / `step_policy` once per 2 ms.

    The follower (and leader) MuJoCo data must hold the current state's mass matrix and bias
    forces (after `mj_step1` or `mj_forward`) when a step is called; the torques are written to
    the data's `ctrl`. Signals of the latest step: `theta`, `omega`, `reaction` ([2, 8] views,
    row 0 follower, row 1 leader; rad, rad/s, N*m) and `motor_torque` (N*m)."""

    def __init__(self, params: BilateralParams, follower: ArmBinding, leader: ArmBinding | None, dt: float):
        if not dt > 0:
            raise ValueError(f"dt must be positive (s), got {dt}")
        self.params = params
        self.follower, self.leader = follower, leader
        self.dt = float(dt)
        p = np.zeros(N_PARAM)
        p[P_KP], p[P_KD], p[P_KF] = params.kp, params.kd, params.kf
        p[P_GV], p[P_GD], p[P_GR] = params.cutoff_velocity, params.cutoff_dob, params.cutoff_rfob
        p[P_DT] = self.dt
        p[P_RES] = 2.0 * np.pi / params.encoder_counts if params.encoder_counts else 0.0
        p[P_SCHED] = 1.0 if params.nominal_inertia == "scheduled" else 0.0
        p[P_W0] = params.no_load_speed
        self._p = p
        self._limit = follower.torque_limit.copy()
        self._tau_step = follower.torque_step.copy() if params.torque_quantisation else np.zeros(N_AXES)
        self._idx = np.stack([follower.index, (leader or follower).index])
        self.state = np.zeros((2, N_STATE, N_AXES))
        self._noise = np.zeros((2, N_AXES))
        self._rng = np.random.default_rng(params.seed)
        self._saturated = False
        self._noisy = params.torque_noise_std > 0
        fd = follower.data
        self._f = (fd.qpos, fd.qvel, fd.qM, fd.qfrc_bias, fd.ctrl)  # views, fixed for the data's lifetime
        self._l = None
        head = (self.state, self._p, self._limit, self._tau_step, self._noise)
        self._policy_args = (*head, *self._f)  # the kernels' fixed arguments, packed once (the 2 ms path)
        self._teleop_args = None
        if leader is not None:
            ld = leader.data
            self._l = (ld.qpos, ld.qvel, ld.qM, ld.qfrc_bias, ld.ctrl)
            self._teleop_args = (*head, *self._f, *self._l, self._idx)

    # signals of the latest step ([2, 8] views: row 0 follower, row 1 leader)
    @property
    def theta(self) -> np.ndarray:
        return self.state[:, S_THETA]

    @property
    def omega(self) -> np.ndarray:
        return self.state[:, S_OMEGA]

    @property
    def reaction(self) -> np.ndarray:
        return self.state[:, S_TAUREAC]

    @property
    def motor_torque(self) -> np.ndarray:
        return self.state[:, S_TAUM]

    def reset(self) -> None:
        """Rest state at the arms' current poses (data must be forwarded); leader response = follower's
        when there is no leader arm."""
        fq, _, fm, fb, _ = self._f
        _reset_side(self.state[FOLLOWER_SIDE], self._p, self._tau_step, fq, fm, fb, self._limit, self._idx[0])
        if self._l is not None:
            lq, _, lm, lb, _ = self._l
            _reset_side(self.state[LEADER_SIDE], self._p, self._tau_step, lq, lm, lb, self._limit, self._idx[1])
        else:
            self.state[LEADER_SIDE] = 0.0
            self.state[LEADER_SIDE, S_THETA] = self.state[FOLLOWER_SIDE, S_THETA]
        self._saturated = False

    def _draw_noise(self) -> None:
        self._rng.standard_normal(out=self._noise)
        self._noise *= self.params.torque_noise_std

    def step_teleop(self) -> None:
        """Both arms: torques written to the follower's and the leader's ctrl."""
        if self._teleop_args is None:
            raise RuntimeError("step_teleop needs a law built with a leader arm")
        if self._noisy:
            self._draw_noise()
        if teleop_step(*self._teleop_args):
            self._saturated = True

    @property
    def teleop_args(self) -> tuple:
        """`teleop_step`'s arguments (the state, parameters and both arms' data arrays), for compiled
        callers (`control.lockstep`)."""
        if self._teleop_args is None:
            raise RuntimeError("teleop_args needs a law built with a leader arm")
        return self._teleop_args

    @property
    def policy_args(self) -> tuple:
        """`policy_step`'s arguments before the reference (the state, parameters and the follower's
        data arrays), for compiled callers; its last argument is `index`."""
        return self._policy_args

    @property
    def index(self) -> np.ndarray:
        """Both sides' index rows into their MuJoCo arrays (int64 [2, 7, 8]), the kernels' `idx`."""
        return self._idx

    def noise_block(self, n: int) -> np.ndarray:
        """The measured-torque noise of the next n teleoperation steps ([n, 2, 8] N*m, drawn as n
        `step_teleop` calls draw it; [0, 2, 8] when the noise is off), for compiled callers."""
        if not self._noisy:
            return _NO_NOISE
        z = self._rng.standard_normal((n, 2, N_AXES))
        z *= self.params.torque_noise_std
        return z

    def note_saturated(self, flag: float) -> None:
        """Record a compiled run's saturation flag (nonzero: some axis hit its limit)."""
        if flag:
            self._saturated = True

    def step_policy(self, ref_theta: np.ndarray, ref_tau: np.ndarray) -> None:
        """Follower only, against a leader response: angles (rad) [8], reaction torques (N*m) [8]."""
        if self._noisy:
            self._draw_noise()
        if policy_step(*self._policy_args, ref_theta, ref_tau, self._idx):
            self._saturated = True

    def pop_saturated(self) -> bool:
        """True if any axis hit its torque limit since the last call."""
        s, self._saturated = self._saturated, False
        return s
