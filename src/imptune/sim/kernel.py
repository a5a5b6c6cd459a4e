"""The compiled closed-loop kernel: impedance controller + robot + plate contact.

One call runs a whole scenario for one gain vector (:func:`rollout`), or a
batch of gain vectors in parallel threads (:func:`rollout_batch`). The
readable NumPy twin of this step is :mod:`imptune.sim.reference`; the tests
hold the two together.

Per step ``k`` (time ``t_k = k dt``), with the end point ``p`` and its
velocity ``v = J qd``:

1. reference ``x_r = x_d - n * offset`` (offset > 0 only for the virtual
   trajectory), error ``e = x_r - p``, ``ed = xd_d - v``;
2. eq. 12 + eq. 16: ``F = K e + B ed + I int(x_d - p) + F_ff`` (the integral
   acts on the task-path error, so a virtual trajectory, whose reference lies
   below the surface on purpose, does not wind it up);
3. ``tau = tau_id + J^T F`` (eq. 15 + Fig. 2), clipped to the torque limits;
4. plate force ``f_n n`` from the contact model, acting through ``J^T``;
5. ``qdd = M^-1 (tau + J^T (f_n n + f_t) - h)`` (``f_t``: optional plate friction),
   then the integrator step.

The control torque is held over the step (a sampled controller); RK4 only
refines the physics within the step.

Two implementations of that step, chosen per rollout by :func:`rollout`:

- the generic one (:func:`_rollout`) for any serial chain: world-frame
  kinematics, RNEA for ``h``, the mass matrix from link Jacobians and a
  Cholesky solve (:mod:`imptune.robot.kernels`);
- a fast one (:func:`_rollout_rrr`) for 3-joint arms whose joints 2 and 3
  are parallel, the paper's among them: the same step on scalars with
  closed-form ``p, J, M, h`` (:mod:`imptune.robot.closed_form_rrr`,
  generated with sympy from the D-H model; the robot's numbers are read from
  the plan at run time) and an adjugate 3 x 3 solve. It is about 9x faster
  and agrees with the generic step to rounding (``KernelPlan.closed_form =
  False`` forces the generic one; see docs/performance.md).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from imptune.robot import closed_form_rrr as CF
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
    friction_mu: float  # Coulomb coefficient (0: frictionless, the paper)
    friction_v: float  # regularising slip speed [m/s]
    # controller and run
    ff_mode: int
    torque_limit: np.ndarray  # (n,) [N m], inf for none
    dt: float
    integrator: int
    max_speed: float
    penalty: float
    q0: np.ndarray  # (n,)
    qd0: np.ndarray  # (n,)
    # speed switch, not physics: use the closed-form dynamics of
    # imptune.robot.closed_form_rrr when the arm's structure allows (results
    # agree with the generic path to rounding); False forces the generic path
    closed_form: bool = True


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
def friction_force(nx, ny, nz, v0, v1, v2, fn, mu, v_eps):
    """Plate friction on the end point, ``-mu f_n v_t / sqrt(|v_t|^2 + v_eps^2)``.

    Coulomb friction against the tangential velocity ``v_t``, smoothed below
    ``v_eps`` so the explicit step does not chatter; zero when ``mu = 0``.
    """
    if mu == 0.0 or fn == 0.0:
        return 0.0, 0.0, 0.0
    vn = nx * v0 + ny * v1 + nz * v2
    t0 = v0 - vn * nx
    t1 = v1 - vn * ny
    t2 = v2 - vn * nz
    scale = -mu * fn / math.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + v_eps * v_eps)
    return scale * t0, scale * t1, scale * t2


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
def _accelerate(mass, armature, gravity, normal, fn, ft, qd, tau, R, o, c, Iw, J, M, L, h,
                work, zero, rhs, qdd):  # fmt: skip
    """Joint accelerations under plate force ``fn n + ft``; False if M is singular."""
    n = qd.shape[0]
    K.rnea(R, o, c, Iw, mass, armature, gravity, qd, zero, 1.0, h, work)
    K.mass_matrix(R, o, c, Iw, mass, armature, M)
    for i in range(n):
        rhs[i] = tau[i] - h[i] + fn * (J[0, i] * normal[0] + J[1, i] * normal[1]
                                       + J[2, i] * normal[2])  # fmt: skip
        rhs[i] += J[0, i] * ft[0] + J[1, i] * ft[1] + J[2, i] * ft[2]
    return K.cholesky_solve(M, rhs, L, qdd)


@njit(**_JIT)
def _rollout(
    dh, base_R, base_p, mass, com, inertia, armature, gravity, tool, x_d, xd_d, qdd_d, tau_d, f_ff,
    f_des, vt_force, w_pos, w_force, normal, plane_offset, contact_model, contact_k, contact_c,
    contact_exp, friction_mu, friction_v, ff_mode, torque_limit, dt, integrator, max_speed,
    penalty, q0, qd0, gains, record, rec_q, rec_qd, rec_x, rec_xr, rec_f_contact, rec_f_int,
    rec_tau,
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
    dx = np.zeros(3)
    ft = np.zeros(3)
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
        off = 0.0
        if vt_force[s] > 0.0:
            off = _virtual_offset(contact_model, contact_k, contact_exp, vt_force[s], kn)
        pos_err2 = 0.0
        for r in range(3):
            xr = x_d[s, r] - off * normal[r]
            e[r] = xr - p[r]
            d = x_d[s, r] - p[r]
            dx[r] = d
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
        ft[0], ft[1], ft[2] = friction_force(normal[0], normal[1], normal[2], v[0], v[1], v[2],
                                             fn, friction_mu, friction_v)  # fmt: skip
        ok = _accelerate(mass, armature, gravity, normal, fn, ft, qd, tau, R, o, c, Iw, J, M, L,
                         h, work, zero, rhs, qdd)  # fmt: skip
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
                rec_f_contact[s, r] = fn * normal[r] + ft[r]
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
                ft[0], ft[1], ft[2] = friction_force(
                    normal[0], normal[1], normal[2], v[0], v[1], v[2], f1, friction_mu, friction_v
                )
                ok = _accelerate(mass, armature, gravity, normal, f1, ft, qd1, tau, R, o, c, Iw, J,
                                 M, L, h, work, zero, rhs, qdd)  # fmt: skip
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
        # the integral acts on the task-path error (== e without a virtual trajectory)
        for r in range(3):
            integ[r] += dt * dx[r]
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


@njit(**_HOT)
def _rrr_accel(t, tau0, tau1, tau2, fn, nx, ny, nz, f0, f1, f2):
    """Closed-form twin of :func:`_accelerate`: ``(ok, qdd0, qdd1, qdd2)`` at terms ``t``."""
    (_p0, _p1, _p2, J00, J01, J02, J10, J11, J12, J20, J21, J22,
     M00, M01, M02, M11, M12, M22, c0, c1, c2, g0, g1, g2) = t  # fmt: skip
    b0 = tau0 - (c0 + g0) + fn * (J00 * nx + J10 * ny + J20 * nz)
    b1 = tau1 - (c1 + g1) + fn * (J01 * nx + J11 * ny + J21 * nz)
    b2 = tau2 - (c2 + g2) + fn * (J02 * nx + J12 * ny + J22 * nz)
    b0 += J00 * f0 + J10 * f1 + J20 * f2
    b1 += J01 * f0 + J11 * f1 + J21 * f2
    b2 += J02 * f0 + J12 * f1 + J22 * f2
    return CF.solve(M00, M01, M02, M11, M12, M22, b0, b1, b2)


@njit(**_HOT)
def _rrr_velocity(t, qd0, qd1, qd2):
    """End-point velocity ``v = J qd`` from the closed-form terms ``t``."""
    v0 = t[3] * qd0 + t[4] * qd1 + t[5] * qd2
    v1 = t[6] * qd0 + t[7] * qd1 + t[8] * qd2
    v2 = t[9] * qd0 + t[10] * qd1 + t[11] * qd2
    return v0, v1, v2


@njit(**_HOT)
def _contact_scalar(nx, ny, nz, plane_offset, model, k, c, expo, p0, p1, p2, v0, v1, v2):
    """:func:`contact_force` on scalars (same arithmetic, same order)."""
    depth = plane_offset - (nx * p0 + ny * p1 + nz * p2)
    if depth <= 0.0:
        return 0.0
    rate = -(nx * v0 + ny * v1 + nz * v2)
    if model == KELVIN_VOIGT:
        f = k * depth + c * rate
    else:
        f = k * depth**expo * (1.0 + c * rate)
    return f if f > 0.0 else 0.0


@njit(**_JIT)
def _rollout_rrr(
    Kc, x_d, xd_d, qdd_d, tau_d, f_ff, f_des, vt_force, w_pos, w_force, normal, plane_offset,
    contact_model, contact_k, contact_c, contact_exp, friction_mu, friction_v, ff_mode,
    torque_limit, dt, integrator, max_speed, penalty, q_init, qd_init,
    gains, record, rec_q, rec_qd, rec_x, rec_xr, rec_f_contact, rec_f_int, rec_tau,
):  # fmt: skip
    """:func:`_rollout` for an arm :mod:`imptune.robot.closed_form_rrr` handles.

    The same step in the same order, on scalars: the state lives in
    registers, and kinematics plus dynamics come from the closed form with
    the robot's coefficients ``Kc`` (computed once, before the loop).
    """
    S = x_d.shape[0]
    q0, q1, q2 = q_init[0], q_init[1], q_init[2]
    qd0, qd1, qd2 = qd_init[0], qd_init[1], qd_init[2]
    nx, ny, nz = normal[0], normal[1], normal[2]
    kx, ky, kz = gains[0], gains[1], gains[2]
    bx, by, bz = gains[3], gains[4], gains[5]
    ix, iy, iz = gains[6], gains[7], gains[8]
    lim0, lim1, lim2 = torque_limit[0], torque_limit[1], torque_limit[2]
    kn = kx * nx * nx + ky * ny * ny + kz * nz * nz
    int0 = 0.0
    int1 = 0.0
    int2 = 0.0
    kq = np.zeros((4, 3))
    kv = np.zeros((4, 3))
    objective = 0.0
    status = OK
    steps = 0
    ok = True
    for s in range(S):
        t = CF.terms(Kc, q0, q1, q2, qd0, qd1, qd2)
        p0, p1, p2 = t[0], t[1], t[2]
        J00, J01, J02, J10, J11, J12, J20, J21, J22 = t[3:12]
        v0, v1, v2 = _rrr_velocity(t, qd0, qd1, qd2)
        off = 0.0
        if vt_force[s] > 0.0:
            off = _virtual_offset(contact_model, contact_k, contact_exp, vt_force[s], kn)
        e0 = (x_d[s, 0] - off * nx) - p0
        e1 = (x_d[s, 1] - off * ny) - p1
        e2 = (x_d[s, 2] - off * nz) - p2
        dx0 = x_d[s, 0] - p0
        dx1 = x_d[s, 1] - p1
        dx2 = x_d[s, 2] - p2
        pos_err2 = dx0 * dx0 + dx1 * dx1 + dx2 * dx2
        F0 = kx * e0 + bx * (xd_d[s, 0] - v0) + ix * int0 + f_ff[s, 0]
        F1 = ky * e1 + by * (xd_d[s, 1] - v1) + iy * int1 + f_ff[s, 1]
        F2 = kz * e2 + bz * (xd_d[s, 2] - v2) + iz * int2 + f_ff[s, 2]
        if ff_mode == FF_DESIRED:
            u0, u1, u2 = tau_d[s, 0], tau_d[s, 1], tau_d[s, 2]
        elif ff_mode == FF_MEASURED:
            a0, a1, a2 = qdd_d[s, 0], qdd_d[s, 1], qdd_d[s, 2]
            M00, M01, M02, M11, M12, M22 = t[12:18]
            u0 = (M00 * a0 + M01 * a1 + M02 * a2) + (t[18] + t[21])
            u1 = (M01 * a0 + M11 * a1 + M12 * a2) + (t[19] + t[22])
            u2 = (M02 * a0 + M12 * a1 + M22 * a2) + (t[20] + t[23])
        elif ff_mode == FF_GRAVITY:
            u0, u1, u2 = t[21], t[22], t[23]
        else:
            u0, u1, u2 = 0.0, 0.0, 0.0
        tau0 = min(max(u0 + J00 * F0 + J10 * F1 + J20 * F2, -lim0), lim0)
        tau1 = min(max(u1 + J01 * F0 + J11 * F1 + J21 * F2, -lim1), lim1)
        tau2 = min(max(u2 + J02 * F0 + J12 * F1 + J22 * F2, -lim2), lim2)
        fn = _contact_scalar(nx, ny, nz, plane_offset, contact_model, contact_k, contact_c,
                             contact_exp, p0, p1, p2, v0, v1, v2)  # fmt: skip
        ft0, ft1, ft2 = friction_force(nx, ny, nz, v0, v1, v2, fn, friction_mu, friction_v)
        ok, a0, a1, a2 = _rrr_accel(t, tau0, tau1, tau2, fn, nx, ny, nz, ft0, ft1, ft2)
        if not ok:
            status = SINGULAR
            break
        ferr = fn - f_des[s]
        objective += w_pos[s] * pos_err2 + w_force[s] * ferr * ferr
        if record:
            rec_q[s, 0] = q0
            rec_q[s, 1] = q1
            rec_q[s, 2] = q2
            rec_qd[s, 0] = qd0
            rec_qd[s, 1] = qd1
            rec_qd[s, 2] = qd2
            rec_tau[s, 0] = tau0
            rec_tau[s, 1] = tau1
            rec_tau[s, 2] = tau2
            rec_x[s, 0] = p0
            rec_x[s, 1] = p1
            rec_x[s, 2] = p2
            rec_xr[s, 0] = e0 + p0
            rec_xr[s, 1] = e1 + p1
            rec_xr[s, 2] = e2 + p2
            rec_f_contact[s, 0] = fn * nx + ft0
            rec_f_contact[s, 1] = fn * ny + ft1
            rec_f_contact[s, 2] = fn * nz + ft2
            rec_f_int[s, 0] = F0
            rec_f_int[s, 1] = F1
            rec_f_int[s, 2] = F2
        if integrator == SEMI_IMPLICIT_EULER:
            qd0 += dt * a0
            qd1 += dt * a1
            qd2 += dt * a2
            q0 += dt * qd0
            q1 += dt * qd1
            q2 += dt * qd2
        else:
            kq[0, 0], kq[0, 1], kq[0, 2] = qd0, qd1, qd2
            kv[0, 0], kv[0, 1], kv[0, 2] = a0, a1, a2
            for stage in range(1, 4):
                h = 0.5 * dt if stage < 3 else dt
                y0 = q0 + h * kq[stage - 1, 0]
                y1 = q1 + h * kq[stage - 1, 1]
                y2 = q2 + h * kq[stage - 1, 2]
                z0 = qd0 + h * kv[stage - 1, 0]
                z1 = qd1 + h * kv[stage - 1, 1]
                z2 = qd2 + h * kv[stage - 1, 2]
                ts = CF.terms(Kc, y0, y1, y2, z0, z1, z2)
                w0, w1, w2 = _rrr_velocity(ts, z0, z1, z2)
                f1 = _contact_scalar(nx, ny, nz, plane_offset, contact_model, contact_k,
                                     contact_c, contact_exp, ts[0], ts[1], ts[2],
                                     w0, w1, w2)  # fmt: skip
                r0, r1, r2 = friction_force(nx, ny, nz, w0, w1, w2, f1, friction_mu, friction_v)
                ok, b0, b1, b2 = _rrr_accel(ts, tau0, tau1, tau2, f1, nx, ny, nz, r0, r1, r2)
                if not ok:
                    break
                kq[stage, 0], kq[stage, 1], kq[stage, 2] = z0, z1, z2
                kv[stage, 0], kv[stage, 1], kv[stage, 2] = b0, b1, b2
            if not ok:
                status = SINGULAR
                break
            q0 += dt / 6.0 * (kq[0, 0] + 2.0 * kq[1, 0] + 2.0 * kq[2, 0] + kq[3, 0])
            q1 += dt / 6.0 * (kq[0, 1] + 2.0 * kq[1, 1] + 2.0 * kq[2, 1] + kq[3, 1])
            q2 += dt / 6.0 * (kq[0, 2] + 2.0 * kq[1, 2] + 2.0 * kq[2, 2] + kq[3, 2])
            qd0 += dt / 6.0 * (kv[0, 0] + 2.0 * kv[1, 0] + 2.0 * kv[2, 0] + kv[3, 0])
            qd1 += dt / 6.0 * (kv[0, 1] + 2.0 * kv[1, 1] + 2.0 * kv[2, 1] + kv[3, 1])
            qd2 += dt / 6.0 * (kv[0, 2] + 2.0 * kv[1, 2] + 2.0 * kv[2, 2] + kv[3, 2])
        # the integral acts on the task-path error (== e without a virtual trajectory)
        int0 += dt * dx0
        int1 += dt * dx1
        int2 += dt * dx2
        steps = s + 1
        finite = (math.isfinite(q0) and math.isfinite(qd0) and math.isfinite(q1)
                  and math.isfinite(qd1) and math.isfinite(q2) and math.isfinite(qd2))  # fmt: skip
        if not finite:
            status = NON_FINITE
            break
        if abs(qd0) > max_speed or abs(qd1) > max_speed or abs(qd2) > max_speed:
            status = TOO_FAST
            break
    if status != OK or not math.isfinite(objective):
        if status == OK:
            status = NON_FINITE
        objective = penalty * (2.0 - steps / S)
    return objective, status, steps


@njit(**_JIT)
def _use_closed_form(closed_form, dh):
    return closed_form and CF.applies(dh)


@njit(**_JIT)
def _closed_form_constants(dh, base_R, base_p, mass, com, inertia, armature, gravity, tool):
    Kc = np.zeros(CF.N_CONSTANTS)
    CF.constants(dh, base_R, base_p, mass, com, inertia, armature, gravity, tool, Kc)
    return Kc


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

    An arm :mod:`imptune.robot.closed_form_rrr` handles (the paper's) runs
    :func:`_rollout_rrr` unless ``P.closed_form`` is False; any other arm
    runs the generic :func:`_rollout`. Both give the same run to rounding.
    """
    if _use_closed_form(P.closed_form, P.dh):
        Kc = _closed_form_constants(P.dh, P.base_R, P.base_p, P.mass, P.com, P.inertia,
                                    P.armature, P.gravity, P.tool)  # fmt: skip
        return _rollout_rrr(
            Kc, P.x_d, P.xd_d, P.qdd_d, P.tau_d, P.f_ff, P.f_des, P.vt_force, P.w_pos, P.w_force,
            P.normal, P.plane_offset, P.contact_model, P.contact_k, P.contact_c, P.contact_exp,
            P.friction_mu, P.friction_v, P.ff_mode, P.torque_limit, P.dt, P.integrator,
            P.max_speed, P.penalty, P.q0, P.qd0,
            gains, record, rec.q, rec.qd, rec.x, rec.xr, rec.f_contact, rec.f_int, rec.tau,
        )  # fmt: skip
    return _rollout(
        P.dh, P.base_R, P.base_p, P.mass, P.com, P.inertia, P.armature, P.gravity, P.tool, P.x_d,
        P.xd_d, P.qdd_d, P.tau_d, P.f_ff, P.f_des, P.vt_force, P.w_pos, P.w_force, P.normal,
        P.plane_offset, P.contact_model, P.contact_k, P.contact_c, P.contact_exp, P.friction_mu,
        P.friction_v, P.ff_mode, P.torque_limit, P.dt, P.integrator, P.max_speed, P.penalty,
        P.q0, P.qd0,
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
