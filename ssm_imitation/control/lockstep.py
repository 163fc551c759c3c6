"""Runs of 2 ms substeps in compiled code.

Between the operator's Python events (a new move, a contact check, a push) and the env's trial
bookkeeping, every substep of teleoperation is the same arithmetic: both arms' `mj_step1`, the
bilateral law, the operator's joint impedance, both arms' `mj_step2`; under a policy, the
follower's step1, the held or interpolated reference, the law and its step2. `teleop_substeps`
and `policy_substeps` run such a run in one numba call, calling MuJoCo's C functions
(`ssm_imitation.mujoco_raw.call_step`) in the order and with the operations of the Python path,
so results are bit-identical to it.

The kernels copy arrays element by element, never by slice assignment: a slice assignment brings
numba's shape-mismatch error message, whose string formatting costs more compile time than the
kernel itself (a first run on a fresh machine compiles them).
"""

from __future__ import annotations

from numba import njit

from ssm_imitation.control.bilateral import policy_step, teleop_step
from ssm_imitation.mujoco_raw import call_step


@njit(cache=True)
def impedance(i, q, qd, grip_moment, tau, integral, q_ref, qd_ref, tau_ff, k, d, ki_dt, i_max, tau_max):
    """A hand's joint impedance at row i of a move's reference (angles q_ref rad, rates qd_ref
    rad/s, feedforward tau_ff N*m, [rows, 8]) on an arm at q (rad), qd (rad/s):
    tau = tau_ff + K e + D e' + I (N*m, written to `tau`), I += ki_dt e (`integral`), each clipped
    (`i_max`, `tau_max`); the last axis (the gripper) clipped to +-grip_moment."""
    for a in range(tau.shape[0]):
        e = q_ref[i, a] - q[a]
        integral[a] = min(max(integral[a] + ki_dt[a] * e, -i_max[a]), i_max[a])
        tau[a] = min(max(tau_ff[i, a] + k[a] * e + d[a] * (qd_ref[i, a] - qd[a]) + integral[a], -tau_max[a]), tau_max[a])
    g = tau.shape[0] - 1
    tau[g] = min(max(tau[g], -grip_moment), grip_moment)


@njit(cache=True)
def teleop_substeps(steps, arms, n, step0, dt, law_args, noise_block, q, qd, leader_push, hand):
    """n teleoperation substeps; returns 1.0 if any axis saturated.

    steps: addresses of mj_step1, mj_step2 (`simulation.step_functions`); arms: addresses of the
    follower's model and data, then the leader's (int64 [4]); step0: the controller's substep count
    at the first one, dt: its timestep (s), so substep j runs at t = (step0 + j) dt; law_args: the
    `BilateralLaw`'s `teleop_step` arguments; noise_block: its torque noise per substep
    ([n, 2, 8] N*m, or [0, 2, 8] when noise is off); q, qd: the leader's axes (rad, rad/s, views);
    leader_push: its external torque (N*m, [8], its qfrc_applied at the axes); hand: the operator's
    (t_origin s, t0 s, dt s, rows, grip moment N*m, `impedance`'s arguments after the grip
    moment), whose row at t is round((t - t_origin - t0) / dt), clipped to the move."""
    s1, s2 = steps[0], steps[1]
    fm, fd, lm, ld = arms[0], arms[1], arms[2], arms[3]
    t_origin, t0, op_dt, rows, grip, imp = hand
    noise = law_args[4]
    sat = 0.0
    for j in range(n):
        call_step(s1, fm, fd)
        call_step(s1, lm, ld)
        if noise_block.shape[0] > 0:
            _copy_noise(noise, noise_block, j)
        sat = max(sat, teleop_step(*law_args))
        t = (step0 + j) * dt
        t -= t_origin
        i = min(max(int((t - t0) / op_dt + 0.5), 0), rows - 1)
        impedance(i, q, qd, grip, *imp)
        tau = imp[0]
        for a in range(leader_push.shape[0]):
            leader_push[a] = tau[a]
        call_step(s2, lm, ld)
        call_step(s2, fm, fd)
    return sat


@njit(cache=True, inline="always")
def _copy_noise(noise, noise_block, j):
    """noise[:, :] = noise_block[j], element by element (see the module docstring)."""
    for s in range(noise.shape[0]):
        for a in range(noise.shape[1]):
            noise[s, a] = noise_block[j, s, a]


@njit(cache=True)
def policy_substeps(steps, follower, n, step0, dt, law_args, noise_block, idx, interpolate, start, target, now, t_last, span):
    """n substeps of the follower against a policy's reference; returns 1.0 if any axis saturated.

    steps, dt, step0, noise_block: as `teleop_substeps`; follower: its model's and data's addresses
    (int64 [2]); law_args: `policy_step`'s leading arguments, idx its index rows; the reference
    (`PolicyReference`): `now` [16] (angles rad, torques N*m) is `target`, or with `interpolate`
    start + (target - start) clip((t - t_last) / span, 0, 1) (span > 0 s)."""
    s1, s2 = steps[0], steps[1]
    fm, fd = follower[0], follower[1]
    noise = law_args[4]
    half = now.shape[0] // 2
    sat = 0.0
    for j in range(n):
        call_step(s1, fm, fd)
        if interpolate:
            r = min(max(((step0 + j) * dt - t_last) / span, 0.0), 1.0)
            for a in range(now.shape[0]):
                now[a] = (target[a] - start[a]) * r + start[a]
        else:
            for a in range(now.shape[0]):
                now[a] = target[a]
        if noise_block.shape[0] > 0:
            _copy_noise(noise, noise_block, j)
        sat = max(sat, policy_step(*law_args, now[:half], now[half:], idx))
        call_step(s2, fm, fd)
    return sat
