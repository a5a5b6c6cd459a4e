"""The compiled closed-loop kernel: impedance controller + robot + plate contact.

One call runs a whole scenario for one gain vector (:func:`rollout`), or a
batch of gain vectors in parallel threads (:func:`rollout_batch`). The
readable NumPy twin of this step is :mod:`imptune.sim.reference`; the tests
hold the two together.

Per step ``k`` (time ``t_k = k dt``), with the end point ``p`` and its
velocity ``v = J qd``:

1. reference ``x_r = x_d - n * offset`` (offset > 0 only for the virtual
   trajectory), error ``e = x_r - p``, ``ed = xd_d - v``;
2. eq. 12 + eq. 16: ``F = K e + B ed + I int(e) + F_ff``;
3. ``tau = tau_id + J^T F`` (eq. 15 + Fig. 2), clipped to the torque limits;
4. plate force ``f_n n`` from the contact model, acting through ``J^T``;
5. ``qdd = M^-1 (tau + J^T f_n n - h)``, then the integrator step.

The control torque is held over the step (a sampled controller); RK4 only
refines the physics within the step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from imptune.robot import kernels as K

OK, NON_FINITE, TOO_FAST, SINGULAR = 0, 1, 2, 3
STATUS_TEXT = {
    OK: "ok",
    NON_FINITE: "state became non-finite",
    TOO_FAST: "a joint exceeded simulation.max_joint_speed",
    SINGULAR: "the mass matrix became singular",
}
FF_DESIRED, FF_MEASURED, FF_GRAVITY, FF_NONE = 0, 1, 2, 3
KELVIN_VOIGT, HUNT_CROSSLEY = 0, 1
SEMI_IMPLICIT_EULER, RK4 = 0, 1


class KernelPlan(NamedTuple):
    """Everything the kernel reads; built once per scenario (see plan.py)."""

    # robot (see imptune.robot.kernels for shapes)
    dh: np.ndarray
    base_R: np.ndarray
    base_p: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    gravity: np.ndarray
    tool: np.ndarray
    # task, per step (S steps)
    x_d: np.ndarray  # (S, 3) desired end point [m]
    xd_d: np.ndarray  # (S, 3) desired end-point velocity [m/s]
    qdd_d: np.ndarray  # (S, n) desired joint acceleration (measured feed-forward)
    tau_d: np.ndarray  # (S, n) inverse dynamics along the desired path
    f_ff: np.ndarray  # (S, 3) eq. 16 force feed-forward [N]
    f_des: np.ndarray  # (S,) desired normal force in the objective [N]
    vt_force: np.ndarray  # (S,) force the virtual trajectory is planned for [N]
    w_pos: np.ndarray  # (S,) weight of |x_d - p|^2 (unit and dt included)
    w_force: np.ndarray  # (S,) weight of (f_n - f_des)^2 (dt included)
    # plate
    normal: np.ndarray  # (3,)
    plane_offset: float  # n . point [m]
    contact_model: int
    contact_k: float
    contact_c: float
    contact_exp: float
    # controller and run
    ff_mode: int
    torque_limit: np.ndarray  # (n,) [N m], inf for none
    dt: float
    integrator: int
    max_speed: float
    penalty: float
    q0: np.ndarray  # (n,)
    qd0: np.ndarray  # (n,)


class Recording(NamedTuple):
    """Per-step series filled when ``record`` is true (else zero-length arrays)."""

    q: np.ndarray  # (S, n)
    qd: np.ndarray  # (S, n)
    x: np.ndarray  # (S, 3)
    xr: np.ndarray  # (S, 3) reference the controller tracked
    f_contact: np.ndarray  # (S, 3) plate force on the robot [N]
    f_int: np.ndarray  # (S, 3) eq. 12/16 interaction force [N]
    tau: np.ndarray  # (S, n) actuator torque [N m]


def empty_recording(n: int, steps: int = 0) -> Recording:
    return Recording(
        np.zeros((steps, n)), np.zeros((steps, n)), np.zeros((steps, 3)), np.zeros((steps, 3)),
        np.zeros((steps, 3)), np.zeros((steps, 3)), np.zeros((steps, n)),
    )  # fmt: skip


_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
# helpers of the hot loop are inlined by Numba: a call passing the plan
# (a tuple of arrays) costs reference-count updates on every array
_HOT = {**_JIT, "inline": "always"}


@njit(**_HOT)
def contact_force(normal, plane_offset, model, k, c, expo, p, v):
    """Normal plate force [N] (>= 0: the plate pushes, never pulls)."""
    n = normal
    depth = plane_offset - (n[0] * p[0] + n[1] * p[1] + n[2] * p[2])
    if depth <= 0.0:
        return 0.0
    rate = -(n[0] * v[0] + n[1] * v[1] + n[2] * v[2])
    if model == KELVIN_VOIGT:
        f = k * depth + c * rate
    else:
        f = k * depth**expo * (1.0 + c * rate)
    return f if f > 0.0 else 0.0


@njit(**_HOT)
def _virtual_offset(model, k, expo, force, kn):
    """How far below the surface to aim so the steady push equals ``force``."""
    if force <= 0.0:
        return 0.0
    if model == KELVIN_VOIGT:
        depth = force / k
    else:
        depth = (force / k) ** (1.0 / expo)
    return depth + (force / kn if kn > 0.0 else 0.0)


@njit(**_HOT)
def _sense(dh, base_R, base_p, com, inertia, tool, q, qd, R, o, c, Iw, p, J, v):
    K.kinematics_for_dynamics(dh, base_R, base_p, com, inertia, q, R, o, c, Iw)
    K.end_point(R, o, tool, p)
    K.point_jacobian(R, o, p, J)
    n = q.shape[0]
    for r in range(3):
        s = 0.0
        for i in range(n):
            s += J[r, i] * qd[i]
        v[r] = s


@njit(**_HOT)
def _accelerate(mass, armature, gravity, normal, fn, qd, tau, R, o, c, Iw, J, M, L, h, work,
                zero, rhs, qdd):  # fmt: skip
    """Joint accelerations at the sensed state under plate force ``fn``; False if M is singular."""
    n = qd.shape[0]
    K.rnea(R, o, c, Iw, mass, armature, gravity, qd, zero, 1.0, h, work)
    K.mass_matrix(R, o, c, Iw, mass, armature, M)
    for i in range(n):
        rhs[i] = tau[i] - h[i] + fn * (J[0, i] * normal[0] + J[1, i] * normal[1]
                                       + J[2, i] * normal[2])  # fmt: skip
    return K.cholesky_solve(M, rhs, L, qdd)


@njit(**_JIT)
def _rollout(
    dh, base_R, base_p, mass, com, inertia, armature, gravity, tool, x_d, xd_d, qdd_d, tau_d, f_ff, f_des, vt_force, w_pos, w_force, normal, plane_offset, contact_model, contact_k, contact_c, contact_exp, ff_mode, torque_limit, dt, integrator, max_speed, penalty, q0, qd0,
    gains, record, rec_q, rec_qd, rec_x, rec_xr, rec_f_contact, rec_f_int, rec_tau,
):  # fmt: skip
    """Body of :func:`rollout` on unpacked arrays (no tuple access in the hot loop)."""
    n = q0.shape[0]
    S = x_d.shape[0]
    R = np.zeros((n + 1, 3, 3))
    o = np.zeros((n + 1, 3))
    c = np.zeros((n, 3))
    Iw = np.zeros((n, 3, 3))
    M = np.zeros((n, n))
    L = np.zeros((n, n))
    work = np.zeros((n, 12))
    p = np.zeros(3)
    J = np.zeros((3, n))
    v = np.zeros(3)
    h = np.zeros(n)
    zero = np.zeros(n)
    rhs = np.zeros(n)
    tau = np.zeros(n)
    qdd = np.zeros(n)
    e = np.zeros(3)
    F = np.zeros(3)
    integ = np.zeros(3)
    q = q0.copy()
    qd = qd0.copy()
    # RK4 stage buffers
    q1 = np.zeros(n)
    qd1 = np.zeros(n)
    kq = np.zeros((4, n))
    kv = np.zeros((4, n))
    nx, ny, nz = normal[0], normal[1], normal[2]
    kn = gains[0] * nx * nx + gains[1] * ny * ny + gains[2] * nz * nz
    objective = 0.0
    status = OK
    steps = 0
    for s in range(S):
        _sense(dh, base_R, base_p, com, inertia, tool, q, qd, R, o, c, Iw, p, J, v)
        off = _virtual_offset(contact_model, contact_k, contact_exp, vt_force[s], kn) if vt_force[s] > 0.0 else 0.0
        pos_err2 = 0.0
        for r in range(3):
            xr = x_d[s, r] - off * normal[r]
            e[r] = xr - p[r]
            d = x_d[s, r] - p[r]
            pos_err2 += d * d
            F[r] = (gains[r] * e[r] + gains[3 + r] * (xd_d[s, r] - v[r])
                    + gains[6 + r] * integ[r] + f_ff[s, r])  # fmt: skip
        # inverse-dynamics torque (Fig. 2) plus J^T F (eq. 15)
        if ff_mode == FF_DESIRED:
            for i in range(n):
                tau[i] = tau_d[s, i]
        elif ff_mode == FF_MEASURED:
            K.rnea(R, o, c, Iw, mass, armature, gravity, qd, qdd_d[s], 1.0, tau, work)
        elif ff_mode == FF_GRAVITY:
            K.rnea(R, o, c, Iw, mass, armature, gravity, zero, zero, 1.0, tau, work)
        else:
            for i in range(n):
                tau[i] = 0.0
        for i in range(n):
            t = tau[i] + J[0, i] * F[0] + J[1, i] * F[1] + J[2, i] * F[2]
            lim = torque_limit[i]
            tau[i] = min(max(t, -lim), lim)
        fn = contact_force(normal, plane_offset, contact_model, contact_k, contact_c, contact_exp,
                           p, v)  # fmt: skip
        ok = _accelerate(mass, armature, gravity, normal, fn, qd, tau, R, o, c, Iw, J, M, L, h,
                         work, zero, rhs, qdd)  # fmt: skip
        if not ok:
            status = SINGULAR
            break
        ferr = fn - f_des[s]
        objective += w_pos[s] * pos_err2 + w_force[s] * ferr * ferr
        if record:
            for i in range(n):
                rec_q[s, i] = q[i]
                rec_qd[s, i] = qd[i]
                rec_tau[s, i] = tau[i]
            for r in range(3):
                rec_x[s, r] = p[r]
                rec_xr[s, r] = e[r] + p[r]
                rec_f_contact[s, r] = fn * normal[r]
                rec_f_int[s, r] = F[r]
        if integrator == SEMI_IMPLICIT_EULER:
            for i in range(n):
                qd[i] += dt * qdd[i]
                q[i] += dt * qd[i]
        else:
            for i in range(n):
                kq[0, i] = qd[i]
                kv[0, i] = qdd[i]
            for stage in range(1, 4):
                a = 0.5 * dt if stage < 3 else dt
                for i in range(n):
                    q1[i] = q[i] + a * kq[stage - 1, i]
                    qd1[i] = qd[i] + a * kv[stage - 1, i]
                _sense(dh, base_R, base_p, com, inertia, tool, q1, qd1, R, o, c, Iw, p, J, v)
                f1 = contact_force(normal, plane_offset, contact_model, contact_k, contact_c,
                                   contact_exp, p, v)  # fmt: skip
                ok = _accelerate(mass, armature, gravity, normal, f1, qd1, tau, R, o, c, Iw, J, M,
                                 L, h, work, zero, rhs, qdd)  # fmt: skip
                if not ok:
                    break
                for i in range(n):
                    kq[stage, i] = qd1[i]
                    kv[stage, i] = qdd[i]
            if not ok:
                status = SINGULAR
                break
            for i in range(n):
                q[i] += dt / 6.0 * (kq[0, i] + 2.0 * kq[1, i] + 2.0 * kq[2, i] + kq[3, i])
                qd[i] += dt / 6.0 * (kv[0, i] + 2.0 * kv[1, i] + 2.0 * kv[2, i] + kv[3, i])
        for r in range(3):
            integ[r] += dt * e[r]
        steps = s + 1
        fast = False
        for i in range(n):
            if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
                status = NON_FINITE
            elif abs(qd[i]) > max_speed:
                fast = True
        if status == OK and fast:
            status = TOO_FAST
        if status != OK:
            break
    if status != OK or not math.isfinite(objective):
        if status == OK:
            status = NON_FINITE
        # diverging later is better than diverging sooner, and both worse than any run
        objective = penalty * (2.0 - steps / S)
    return objective, status, steps




@njit(**_JIT)
def rollout(P, gains, record, rec):
    """Simulate the scenario for one gain vector.

    Parameters
    ----------
    P : KernelPlan
    gains : (9,) ``[kx, ky, kz, bx, by, bz, ix, iy, iz]``
    record : bool, fill ``rec`` (a :class:`Recording` with S rows)

    Returns
    -------
    objective : float (the divergence penalty if the run diverged)
    status : int (OK, NON_FINITE, TOO_FAST, SINGULAR)
    steps : int, steps completed
    """
    return _rollout(
        P.dh, P.base_R, P.base_p, P.mass, P.com, P.inertia, P.armature, P.gravity, P.tool, P.x_d, P.xd_d, P.qdd_d, P.tau_d, P.f_ff, P.f_des, P.vt_force, P.w_pos, P.w_force, P.normal, P.plane_offset, P.contact_model, P.contact_k, P.contact_c, P.contact_exp, P.ff_mode, P.torque_limit, P.dt, P.integrator, P.max_speed, P.penalty, P.q0, P.qd0,
        gains, record, rec.q, rec.qd, rec.x, rec.xr, rec.f_contact, rec.f_int, rec.tau,
    )  # fmt: skip


@njit(parallel=True, **_JIT)
def rollout_batch(P, gains, objective, status, steps):
    """Run :func:`rollout` for every row of ``gains`` (N, 9), in parallel threads."""
    rec = Recording(
        np.zeros((0, 1)), np.zeros((0, 1)), np.zeros((0, 3)), np.zeros((0, 3)),
        np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 1)),
    )  # fmt: skip
    for k in prange(gains.shape[0]):
        f, st, ns = rollout(P, gains[k], False, rec)
        objective[k] = f
        status[k] = st
        steps[k] = ns
