"""The compiled closed loop: impedance controller + robot + plate, many rollouts in lockstep.

One call advances a *block* of ``LANES`` rollouts (one gain vector each) of
the same scenario step by step together. Every per-rollout quantity is an
array whose last, contiguous axis is the lane, so the loops over lanes
compile to SIMD code (AVX2 / AVX-512); rollouts that diverge or finish are
masked out without stopping the others. :func:`run_block` is the one entry
point; ``simulate`` runs a block with one active lane and records it,
``evaluate`` runs blocks in threads (``imptune.sim.rollout``). The readable
NumPy twin of the step is :mod:`imptune.sim.reference`; the tests hold the
two together.

Per step ``k`` (time ``t_k = k dt``), with the end point ``p`` and its
velocity ``v = J qd``:

1. reference ``x_r = x_d - n * offset`` (offset > 0 only for the virtual
   trajectory), error ``e = x_r - p``, ``ed = xd_d - v``;
2. eq. 12 + eq. 16: ``F = K e + B ed + I int(x_d - p) + F_ff`` (the integral
   acts on the task-path error, so a virtual trajectory, whose reference lies
   below the surface on purpose, does not wind it up);
3. ``tau = tau_id + J^T F`` (eq. 15 + Fig. 2), clipped to the torque limits;
4. plate force ``f_n n + f_t`` (:mod:`imptune.sim.laws`), acting through ``J^T``;
5. ``qdd = M^-1 (tau + J^T (f_n n + f_t) - h)``, then the integrator step.

The control torque is held over the step (a sampled controller); RK4 only
refines the physics within the step.

Only the dynamics (``p, J, M, h, g`` at a state) differ between robots:

- :func:`_dynamics_closed_form` for 3-joint arms whose joints 2 and 3 are
  parallel, the paper's among them: the closed form of
  :mod:`imptune.robot.closed_form_rrr` as a sparse table of nonzero products
  specialised to the robot when the plan is built
  (:mod:`imptune.robot.closed_form_table`); vectorised across lanes;
- :func:`_dynamics_generic` for any serial chain: world-frame kinematics and
  recursive Newton-Euler (:mod:`imptune.robot.kernels`), lane by lane.

Everything else (control law, contact, solve, objective, integrator,
divergence checks) is written once, below and in :mod:`imptune.sim.laws`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from imptune.numba_setup import JIT
from imptune.robot import kernels as K
from imptune.robot.closed_form_table import ClosedFormTable
from imptune.sim import laws

OK, NON_FINITE, TOO_FAST, SINGULAR = 0, 1, 2, 3
STATUS_TEXT = {
    OK: "ok",
    NON_FINITE: "state became non-finite",
    TOO_FAST: "a joint exceeded simulation.max_joint_speed",
    SINGULAR: "the mass matrix became singular",
}
FF_DESIRED, FF_MEASURED, FF_GRAVITY, FF_NONE = 0, 1, 2, 3
KELVIN_VOIGT, HUNT_CROSSLEY = laws.KELVIN_VOIGT, laws.HUNT_CROSSLEY
SEMI_IMPLICIT_EULER, RK4 = 0, 1
CLOSED_FORM, GENERIC = 0, 1

#: Rollouts per compiled block (the SIMD batch width).
LANES = 16
#: Gains per rollout: ``kx ky kz bx by bz ix iy iz``.
N_GAINS = 9


class RobotData(NamedTuple):
    """The robot's numbers (shapes in :mod:`imptune.robot.kernels`)."""

    dh: np.ndarray
    base_R: np.ndarray
    base_p: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    gravity: np.ndarray
    tool: np.ndarray


class TaskData(NamedTuple):
    """The task, one row per step (S steps)."""

    x_d: np.ndarray  # (S, 3) desired end point [m]
    xd_d: np.ndarray  # (S, 3) desired end-point velocity [m/s]
    qdd_d: np.ndarray  # (S, n) desired joint acceleration (measured feed-forward)
    tau_d: np.ndarray  # (S, n) inverse dynamics along the desired path [N m]
    f_ff: np.ndarray  # (S, 3) eq. 16 force feed-forward [N]
    f_des: np.ndarray  # (S,) desired normal force in the objective [N]
    vt_force: np.ndarray  # (S,) force the virtual trajectory is planned for [N]


class SurfaceData(NamedTuple):
    """The plate: a plane ``n . x = offset`` with its contact law."""

    normal: np.ndarray  # (3,) unit, pointing out of the plate
    offset: float  # n . point [m]
    model: int  # KELVIN_VOIGT or HUNT_CROSSLEY
    stiffness: float
    damping: float
    exponent: float
    friction: float  # Coulomb coefficient (0: frictionless, the paper)
    friction_speed: float  # regularising slip speed [m/s]


class ControllerData(NamedTuple):
    feedforward: int  # FF_DESIRED, FF_MEASURED, FF_GRAVITY or FF_NONE
    torque_limit: np.ndarray  # (n,) [N m], inf for none


class ObjectiveData(NamedTuple):
    w_pos: np.ndarray  # (S,) weight of |x_d - p|^2 (unit and dt included)
    w_force: np.ndarray  # (S,) weight of (f_n - f_des)^2 (dt included)


class RunData(NamedTuple):
    dt: float
    integrator: int  # SEMI_IMPLICIT_EULER or RK4
    max_speed: float  # [rad/s]
    penalty: float
    q0: np.ndarray  # (n,)
    qd0: np.ndarray  # (n,)


class KernelPlan(NamedTuple):
    """Everything the kernel reads; built once per scenario (see plan.py)."""

    robot: RobotData
    task: TaskData
    surface: SurfaceData
    controller: ControllerData
    objective: ObjectiveData
    run: RunData
    closed_form: ClosedFormTable  # empty when the robot has no closed form
    # CLOSED_FORM when the table applies, else GENERIC; GENERIC may be forced
    # (the results agree to rounding; see docs/performance.md)
    dynamics: int = CLOSED_FORM


class Recording(NamedTuple):
    """Per-step series of lane 0 when ``record`` is true (else zero-length arrays)."""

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


@njit(**{**JIT, "inline": "always"})
def dynamics_rows(n):
    """Row offsets of ``p, J, M, h, g`` in the dynamics block ``D`` and its row count.

    ``D`` (rows, LANES): ``p`` (3), ``J`` row-major (3 n), ``M`` row-major (n n),
    ``h = c + g`` (n) and ``g`` (n); see :func:`closed_form_rows`.
    """
    P0, J0 = 0, 3
    M0 = J0 + 3 * n
    H0 = M0 + n * n
    G0 = H0 + n
    return P0, J0, M0, H0, G0, G0 + n


def closed_form_rows() -> dict[str, tuple[int, ...]]:
    """Where each output of the RRR closed form lands in ``D`` (M symmetric, h = c + g)."""
    _, J0, M0, H0, G0, _ = dynamics_rows(3)
    rows: dict[str, tuple[int, ...]] = {f"p{r}": (r,) for r in range(3)}
    rows.update({f"J{r}{c}": (J0 + 3 * r + c,) for r in range(3) for c in range(3)})
    for r in range(3):
        for c in range(r, 3):
            rows[f"M{r}{c}"] = tuple(sorted({M0 + 3 * r + c, M0 + 3 * c + r}))
        rows[f"c{r}_"] = (H0 + r,)
        rows[f"g{r}"] = (H0 + r, G0 + r)
    return rows


_INLINE = {**JIT, "inline": "always"}


@njit(**_INLINE)
def _dynamics_closed_form(table, q, qd, F, D):
    """Fill ``D`` for all lanes from the sparse closed form (vectorised)."""
    W = q.shape[1]
    off = table.offsets
    for l in range(W):
        s0, c0 = laws.sincos(q[0, l] + off[0])
        s10, c10 = laws.sincos(q[1, l] + off[1])
        s01, c01 = laws.sincos(q[2, l] + off[2])
        c11 = c10 * c01 - s10 * s01
        s11 = s10 * c01 + c10 * s01
        c20 = c10 * c10 - s10 * s10
        s20 = s10 * c10 + c10 * s10
        c21 = c10 * c11 - s10 * s11
        s21 = s10 * c11 + c10 * s11
        c22 = c11 * c11 - s11 * s11
        s22 = s11 * c11 + c11 * s11
        F[0, l] = 1.0
        F[1, l] = c0
        F[2, l] = s0
        F[3, l] = c01
        F[4, l] = s01
        F[5, l] = c10
        F[6, l] = s10
        F[7, l] = c11
        F[8, l] = s11
        F[9, l] = c20
        F[10, l] = s20
        F[11, l] = c21
        F[12, l] = s21
        F[13, l] = c22
        F[14, l] = s22
        F[15, l] = qd[0, l] * qd[0, l]
        F[16, l] = qd[0, l] * qd[1, l]
        F[17, l] = qd[0, l] * qd[2, l]
        F[18, l] = qd[1, l] * qd[1, l]
        F[19, l] = qd[1, l] * qd[2, l]
        F[20, l] = qd[2, l] * qd[2, l]
    D[:, :] = 0.0
    coef, dest, fa, fb = table.coef, table.dest, table.fa, table.fb
    for t in range(coef.shape[0]):
        c = coef[t]
        r, a, b = dest[t], fa[t], fb[t]
        for l in range(W):
            D[r, l] += c * (F[a, l] * F[b, l])


@njit(**_INLINE)
def _dynamics_generic(robot, need_gravity, q, qd, D, ws):
    """Fill ``D`` lane by lane with RNEA and the link-Jacobian mass matrix."""
    R, o, c, Iw, p, J, M, h, zero, work, ql, qdl = ws
    n, W = q.shape
    _, J0, M0, H0, G0, _ = dynamics_rows(n)
    for l in range(W):
        for i in range(n):
            ql[i] = q[i, l]
            qdl[i] = qd[i, l]
        K.kinematics_for_dynamics(robot.dh, robot.base_R, robot.base_p, robot.com,
                                  robot.inertia, ql, R, o, c, Iw)  # fmt: skip
        K.end_point(R, o, robot.tool, p)
        K.point_jacobian(R, o, p, J)
        K.rnea(R, o, c, Iw, robot.mass, robot.armature, robot.gravity, qdl, zero, 1.0, h, work)
        K.mass_matrix(R, o, c, Iw, robot.mass, robot.armature, M)
        for r in range(3):
            D[r, l] = p[r]
            for i in range(n):
                D[J0 + r * n + i, l] = J[r, i]
        for i in range(n):
            D[H0 + i, l] = h[i]
            for j in range(n):
                D[M0 + i * n + j, l] = M[i, j]
        if need_gravity:
            K.rnea(R, o, c, Iw, robot.mass, robot.armature, robot.gravity, zero, zero, 1.0,
                   h, work)  # fmt: skip
            for i in range(n):
                D[G0 + i, l] = h[i]


@njit(**_INLINE)
def _dynamics(kind, plan, q, qd, F, D, ws):
    if kind == CLOSED_FORM:
        _dynamics_closed_form(plan.closed_form, q, qd, F, D)
    else:
        _dynamics_generic(plan.robot, plan.controller.feedforward == FF_GRAVITY, q, qd, D, ws)


@njit(**_INLINE)
def _velocity(n, D, qd, v):
    """End-point velocity ``v = J qd`` (3, W)."""
    J0 = dynamics_rows(n)[1]
    W = qd.shape[1]
    for r in range(3):
        for l in range(W):
            v[r, l] = 0.0
        for i in range(n):
            for l in range(W):
                v[r, l] += D[J0 + r * n + i, l] * qd[i, l]


@njit(**_INLINE)
def _accelerate(surface, n, D, qd, tau, v, fn, ft, L, rhs, qdd, ok, tmp):
    """Plate force and joint accelerations ``qdd`` for every lane; ``ok`` False if M singular.

    Every loop over lanes is innermost and branch-free, so it compiles to SIMD.
    """
    _, J0, M0, H0, _, _ = dynamics_rows(n)
    W = qd.shape[1]
    nx, ny, nz = surface.normal[0], surface.normal[1], surface.normal[2]
    model, k, c, expo = surface.model, surface.stiffness, surface.damping, surface.exponent
    mu, v_eps, offset = surface.friction, surface.friction_speed, surface.offset
    for l in range(W):
        depth = offset - (nx * D[0, l] + ny * D[1, l] + nz * D[2, l])
        vn = nx * v[0, l] + ny * v[1, l] + nz * v[2, l]
        f = laws.normal_force(model, k, c, expo, depth, -vn)
        fn[l] = f
        t0 = v[0, l] - vn * nx
        t1 = v[1, l] - vn * ny
        t2 = v[2, l] - vn * nz
        scale = laws.friction_scale(f, mu, v_eps, t0, t1, t2)
        ft[0, l] = scale * t0
        ft[1, l] = scale * t1
        ft[2, l] = scale * t2
    for i in range(n):
        for l in range(W):
            fx = fn[l] * nx + ft[0, l]
            fy = fn[l] * ny + ft[1, l]
            fz = fn[l] * nz + ft[2, l]
            rhs[i, l] = (tau[i, l] - D[H0 + i, l]) + (
                D[J0 + i, l] * fx + D[J0 + n + i, l] * fy + D[J0 + 2 * n + i, l] * fz
            )
    # Cholesky M = L L^T per lane; a pivot below 1e-12 of its diagonal entry
    # (lost to rounding) means M is singular here
    for l in range(W):
        ok[l] = True
    for j in range(n):
        for l in range(W):
            tmp[l] = D[M0 + j * n + j, l]
        for kk in range(j):
            for l in range(W):
                tmp[l] -= L[j, kk, l] * L[j, kk, l]
        for l in range(W):
            piv = tmp[l]
            good = piv > 1e-12 * D[M0 + j * n + j, l]
            ok[l] = ok[l] and good
            L[j, j, l] = math.sqrt(piv if good else 1.0)
        for i in range(j + 1, n):
            for l in range(W):
                tmp[l] = D[M0 + i * n + j, l]
            for kk in range(j):
                for l in range(W):
                    tmp[l] -= L[i, kk, l] * L[j, kk, l]
            for l in range(W):
                L[i, j, l] = tmp[l] / L[j, j, l]
    for i in range(n):
        for l in range(W):
            qdd[i, l] = rhs[i, l]
        for kk in range(i):
            for l in range(W):
                qdd[i, l] -= L[i, kk, l] * qdd[kk, l]
        for l in range(W):
            qdd[i, l] = qdd[i, l] / L[i, i, l]
    for i in range(n - 1, -1, -1):
        for kk in range(i + 1, n):
            for l in range(W):
                qdd[i, l] -= L[kk, i, l] * qdd[kk, l]
        for l in range(W):
            qdd[i, l] = qdd[i, l] / L[i, i, l]


@njit(**_INLINE)
def _control(plan, s, n, gains, D, integ, v, e, Fi, tau):
    """Eqs. 12, 15, 16 for every lane: interaction force ``Fi`` and clipped torque ``tau``."""
    task, surface, ctrl = plan.task, plan.surface, plan.controller
    _, J0, M0, H0, G0, _ = dynamics_rows(n)
    W = gains.shape[1]
    normal = surface.normal
    nx, ny, nz = normal[0], normal[1], normal[2]
    force = task.vt_force[s]
    model, k, expo = surface.model, surface.stiffness, surface.exponent
    xd0, xd1, xd2 = task.x_d[s, 0], task.x_d[s, 1], task.x_d[s, 2]
    for l in range(W):
        kn = gains[0, l] * nx * nx + gains[1, l] * ny * ny + gains[2, l] * nz * nz
        off = laws.virtual_offset(model, k, expo, force, kn)
        e[0, l] = (xd0 - off * nx) - D[0, l]
        e[1, l] = (xd1 - off * ny) - D[1, l]
        e[2, l] = (xd2 - off * nz) - D[2, l]
    for r in range(3):
        vd, ff = task.xd_d[s, r], task.f_ff[s, r]
        for l in range(W):
            Fi[r, l] = (gains[r, l] * e[r, l] + gains[3 + r, l] * (vd - v[r, l])
                        + gains[6 + r, l] * integ[r, l] + ff)  # fmt: skip
    mode = ctrl.feedforward
    for i in range(n):
        if mode == FF_DESIRED:
            u = task.tau_d[s, i]
            for l in range(W):
                tau[i, l] = u
        elif mode == FF_MEASURED:
            for l in range(W):
                tau[i, l] = D[H0 + i, l]
            for j in range(n):
                a = task.qdd_d[s, j]
                for l in range(W):
                    tau[i, l] += D[M0 + i * n + j, l] * a
        elif mode == FF_GRAVITY:
            for l in range(W):
                tau[i, l] = D[G0 + i, l]
        else:
            for l in range(W):
                tau[i, l] = 0.0
        lim = ctrl.torque_limit[i]
        for l in range(W):
            t = tau[i, l] + (D[J0 + i, l] * Fi[0, l] + D[J0 + n + i, l] * Fi[1, l]
                             + D[J0 + 2 * n + i, l] * Fi[2, l])  # fmt: skip
            tau[i, l] = min(max(t, -lim), lim)


@njit(**JIT)
def _lockstep(kind, plan, gains, active, record, rec, objective, status, steps):
    """Advance every lane of ``gains`` (9, W) through the whole task; see :func:`run_block`."""
    task, surface, obj, run = plan.task, plan.surface, plan.objective, plan.run
    n = run.q0.shape[0]
    W = gains.shape[1]
    S = task.x_d.shape[0]
    rows = dynamics_rows(n)[5]
    dt = run.dt
    q = np.empty((n, W))
    qd = np.empty((n, W))
    for i in range(n):
        for l in range(W):
            q[i, l] = run.q0[i]
            qd[i, l] = run.qd0[i]
    D = np.zeros((rows, W))
    F = np.zeros((21, W))
    v = np.zeros((3, W))
    e = np.zeros((3, W))
    Fi = np.zeros((3, W))
    integ = np.zeros((3, W))
    dx = np.zeros((3, W))
    tau = np.zeros((n, W))
    fn = np.zeros(W)
    tmp = np.zeros(W)
    ft = np.zeros((3, W))
    L = np.zeros((n, n, W))
    rhs = np.zeros((n, W))
    qdd = np.zeros((n, W))
    ok = np.ones(W, dtype=np.bool_)
    bad = np.zeros(W, dtype=np.int64)
    ok_all = np.ones(W, dtype=np.bool_)
    alive = np.empty(W, dtype=np.bool_)
    q1 = np.zeros((n, W))
    qd1 = np.zeros((n, W))
    kq = np.zeros((4, n, W))
    kv = np.zeros((4, n, W))
    ws = (
        np.zeros((n + 1, 3, 3)), np.zeros((n + 1, 3)), np.zeros((n, 3)), np.zeros((n, 3, 3)),
        np.zeros(3), np.zeros((3, n)), np.zeros((n, n)), np.zeros(n), np.zeros(n),
        np.zeros((n, 12)), np.zeros(n), np.zeros(n),
    )  # fmt: skip
    n_alive = 0
    for l in range(W):
        alive[l] = active[l]
        objective[l] = 0.0
        status[l] = OK
        steps[l] = 0
        n_alive += 1 if active[l] else 0
    for s in range(S):
        if n_alive == 0:
            break
        _dynamics(kind, plan, q, qd, F, D, ws)
        _velocity(n, D, qd, v)
        _control(plan, s, n, gains, D, integ, v, e, Fi, tau)
        _accelerate(surface, n, D, qd, tau, v, fn, ft, L, rhs, qdd, ok, tmp)
        wp, wf, fd = obj.w_pos[s], obj.w_force[s], task.f_des[s]
        for l in range(W):
            dx0 = task.x_d[s, 0] - D[0, l]
            dx1 = task.x_d[s, 1] - D[1, l]
            dx2 = task.x_d[s, 2] - D[2, l]
            dx[0, l] = dx0
            dx[1, l] = dx1
            dx[2, l] = dx2
            ferr = fn[l] - fd
            term = wp * (dx0 * dx0 + dx1 * dx1 + dx2 * dx2) + wf * (ferr * ferr)
            objective[l] += term if (alive[l] and ok[l]) else 0.0
        if record and alive[0] and ok[0]:
            for i in range(n):
                rec.q[s, i] = q[i, 0]
                rec.qd[s, i] = qd[i, 0]
                rec.tau[s, i] = tau[i, 0]
            for r in range(3):
                rec.x[s, r] = D[r, 0]
                rec.xr[s, r] = e[r, 0] + D[r, 0]
                rec.f_contact[s, r] = fn[0] * surface.normal[r] + ft[r, 0]
                rec.f_int[s, r] = Fi[r, 0]
        if run.integrator == SEMI_IMPLICIT_EULER:
            for i in range(n):
                for l in range(W):
                    qd[i, l] += dt * qdd[i, l]
                    q[i, l] += dt * qd[i, l]
        else:
            for i in range(n):
                for l in range(W):
                    kq[0, i, l] = qd[i, l]
                    kv[0, i, l] = qdd[i, l]
            for l in range(W):
                ok_all[l] = ok[l]
            for stage in range(1, 4):
                a = 0.5 * dt if stage < 3 else dt
                for i in range(n):
                    for l in range(W):
                        q1[i, l] = q[i, l] + a * kq[stage - 1, i, l]
                        qd1[i, l] = qd[i, l] + a * kv[stage - 1, i, l]
                _dynamics(kind, plan, q1, qd1, F, D, ws)
                _velocity(n, D, qd1, v)
                _accelerate(surface, n, D, qd1, tau, v, fn, ft, L, rhs, qdd, ok, tmp)
                for i in range(n):
                    for l in range(W):
                        kq[stage, i, l] = qd1[i, l]
                        kv[stage, i, l] = qdd[i, l]
                for l in range(W):
                    ok_all[l] = ok_all[l] and ok[l]
            for i in range(n):
                for l in range(W):
                    q[i, l] += dt / 6.0 * (kq[0, i, l] + 2.0 * kq[1, i, l] + 2.0 * kq[2, i, l]
                                           + kq[3, i, l])  # fmt: skip
                    qd[i, l] += dt / 6.0 * (kv[0, i, l] + 2.0 * kv[1, i, l]
                                            + 2.0 * kv[2, i, l] + kv[3, i, l])  # fmt: skip
            for l in range(W):
                ok[l] = ok_all[l]
        # the integral acts on the task-path error (== e without a virtual trajectory)
        for r in range(3):
            for l in range(W):
                integ[r, l] += dt * dx[r, l]
        # lanes that ended this step: singular (step not completed), non-finite, too fast
        for l in range(W):
            bad[l] = NON_FINITE if not ok[l] else OK
        for i in range(n):
            for l in range(W):
                x, xd = q[i, l], qd[i, l]
                finite = (x - x == 0.0) and (xd - xd == 0.0)
                code = OK if finite else NON_FINITE
                code = TOO_FAST if (finite and abs(xd) > run.max_speed) else code
                bad[l] = max(bad[l], code)
        ended = False
        for l in range(W):
            ended = ended or (alive[l] and (bad[l] != OK or not ok[l]))
        if ended:
            for l in range(W):
                if not alive[l] or (bad[l] == OK and ok[l]):
                    continue
                status[l] = SINGULAR if not ok[l] else bad[l]
                steps[l] = s if not ok[l] else s + 1
                alive[l] = False
                n_alive -= 1
                for i in range(n):  # park the lane on a harmless state
                    q[i, l] = run.q0[i]
                    qd[i, l] = run.qd0[i]
    for l in range(W):
        if alive[l]:
            steps[l] = S
    for l in range(W):
        if status[l] != OK or not math.isfinite(objective[l]):
            if status[l] == OK:
                status[l] = NON_FINITE
            # diverging later is better than diverging sooner, and both worse than any run
            objective[l] = run.penalty * (2.0 - steps[l] / S)


@njit(**JIT)
def _block_closed_form(plan, gains, active, record, rec, objective, status, steps):
    _lockstep(CLOSED_FORM, plan, gains, active, record, rec, objective, status, steps)


@njit(**JIT)
def _block_generic(plan, gains, active, record, rec, objective, status, steps):
    _lockstep(GENERIC, plan, gains, active, record, rec, objective, status, steps)


def run_block(
    plan: KernelPlan, gains: np.ndarray, record: Recording | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run up to ``LANES`` rollouts of ``plan`` in lockstep.

    Parameters
    ----------
    plan : KernelPlan
    gains : (N, 9) per-axis gains ``kx ky kz bx by bz ix iy iz``, ``1 <= N <= LANES``
    record : fill this :class:`Recording` (S rows) with the series of row 0

    Returns
    -------
    objective : (N,) float (the divergence penalty where a run diverged)
    status : (N,) int (OK, NON_FINITE, TOO_FAST, SINGULAR)
    steps : (N,) int, steps completed
    """
    N = gains.shape[0]
    if not 1 <= N <= LANES:
        raise ValueError(f"gains: a block holds 1 to {LANES} rows, got {N}")
    block = np.empty((N_GAINS, LANES))
    block[:, :N] = gains.T
    block[:, N:] = gains[-1][:, None]  # idle lanes repeat a real row, masked out
    active = np.zeros(LANES, dtype=np.bool_)
    active[:N] = True
    objective = np.zeros(LANES)
    status = np.zeros(LANES, dtype=np.int64)
    steps = np.zeros(LANES, dtype=np.int64)
    rec = record if record is not None else empty_recording(plan.run.q0.shape[0])
    kernel = _block_closed_form if plan.dynamics == CLOSED_FORM else _block_generic
    kernel(plan, block, active, record is not None, rec, objective, status, steps)
    return objective[:N], status[:N], steps[:N]


def rollout(
    plan: KernelPlan, gains: np.ndarray, record: bool = False, rec: Recording | None = None
) -> tuple[float, int, int]:
    """One rollout: ``(objective, status, steps)``; fills ``rec`` when ``record``."""
    obj, st, ns = run_block(plan, np.asarray(gains, dtype=float)[None, :], rec if record else None)
    return float(obj[0]), int(st[0]), int(ns[0])
