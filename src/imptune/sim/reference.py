"""Readable NumPy twin of the compiled kernel (:mod:`imptune.sim.kernel`).

Same step, same order, same numbers, written to be read: forward kinematics
from the homogeneous chain (D-H or joint placements) and dynamics from the paper's Lagrange-Euler
trace formulation (:mod:`imptune.robot.lagrange_euler`). It is slow (about a
millisecond per step) and exists to check the kernel and to document it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from imptune.robot import lagrange_euler as le
from imptune.robot.redundancy import posture_torque
from imptune.sim import kernel as Kn
from imptune.sim import laws
from imptune.sim.plan import Prepared
from imptune.vecmath import SINCOS_LIMIT

FloatArray = NDArray[np.float64]


def plate_force(surface: Kn.SurfaceData, p: FloatArray, v: FloatArray) -> float:
    """Normal force of the plate on the end point [N]; zero out of contact, never pulling."""
    depth = surface.offset - surface.normal @ p
    if depth <= laws.CONTACT_DEPTH_TOL:  # see there: rounding must not decide contact
        return 0.0
    rate = -surface.normal @ v
    if surface.model == Kn.KELVIN_VOIGT:
        f = surface.stiffness * depth + surface.damping * rate
    else:
        f = surface.stiffness * depth**surface.exponent * (1.0 + surface.damping * rate)
    return max(f, 0.0)


def plate_friction(surface: Kn.SurfaceData, v: FloatArray, fn: float) -> FloatArray:
    """Coulomb friction against the tangential velocity, smoothed below ``friction_speed``."""
    if surface.friction == 0.0 or fn == 0.0:
        return np.zeros(3)
    v_t = v - (surface.normal @ v) * surface.normal
    return -surface.friction * fn * v_t / np.sqrt(v_t @ v_t + surface.friction_speed**2)


def reference_rollout(
    prepared: Prepared, gains: FloatArray, n_steps: int | None = None
) -> dict[str, FloatArray | float | int]:
    """Simulate ``n_steps`` (default: all) with per-axis ``gains`` (9,).

    Returns the objective, the status code and the recorded series
    (``q, qd, x, f_contact, tau``) with one row per step.
    """
    plan = prepared.plan
    task, surface, ctrl, obj, run = (
        plan.task,
        plan.surface,
        plan.controller,
        plan.objective,
        plan.run,
    )
    robot = prepared.robot
    S = task.x_d.shape[0] if n_steps is None else n_steps
    Kp, Bd, Ki = gains[0:3], gains[3:6], gains[6:9]
    kn = surface.normal @ (Kp * surface.normal)
    q, qd = run.q0.copy(), run.qd0.copy()
    integral = np.zeros(3)
    out = {k: [] for k in ("q", "qd", "x", "f_contact", "tau")}
    objective, status = 0.0, Kn.OK

    def sense(q, qd):
        T = le.world_transforms(robot, q)
        p = (T[-1] @ np.append(robot.tool, 1.0))[:3]
        # J[:, j] = z_j x (p - o_j) (revolute) or z_j (prismatic), z_j joint j's world axis
        J = le.point_jacobian_le(robot, T, p)
        return p, J, J @ qd

    def accelerate(q, qd, tau, p, J, v):
        M, h, g = le.lagrange_euler_terms(robot, q, qd)
        fn = plate_force(surface, p, v)
        f_plate = fn * surface.normal + plate_friction(surface, v, fn)
        rhs = tau - h - g - robot.damping * qd + J.T @ f_plate
        return np.linalg.solve(M, rhs), fn, f_plate

    for s in range(S):
        p, J, v = sense(q, qd)
        offset = 0.0
        force = task.vt_force[s]
        if force > 0.0:
            depth = (force / surface.stiffness) ** (
                1.0 if surface.model == Kn.KELVIN_VOIGT else 1.0 / surface.exponent
            )
            offset = depth + (force / kn if kn > 0 else 0.0)
        e = task.x_d[s] - offset * surface.normal - p
        F = Kp * e + Bd * (task.xd_d[s] - v) + Ki * integral + task.f_ff[s]  # eqs. 12 and 16
        if ctrl.feedforward == Kn.FF_DESIRED:
            tau_id = task.tau_d[s]
        elif ctrl.feedforward == Kn.FF_MEASURED:
            M, h, g = le.lagrange_euler_terms(robot, q, qd)
            tau_id = M @ task.qdd_d[s] + h + g + robot.damping * qd
        elif ctrl.feedforward == Kn.FF_GRAVITY:
            tau_id = le.lagrange_euler_terms(robot, q, np.zeros_like(q))[2]
        else:
            tau_id = np.zeros_like(q)
        null = np.zeros_like(q)
        if ctrl.null_space:  # posture control in the null space of the end-point task
            M = le.lagrange_euler_terms(robot, q, qd)[0]
            null = posture_torque(M, J, q, qd, task.q_d[s], ctrl.null_stiffness, ctrl.null_damping)
        tau = np.clip(tau_id + null + J.T @ F, -ctrl.torque_limit, ctrl.torque_limit)  # eq. 15
        qdd, fn, f_plate = accelerate(q, qd, tau, p, J, v)
        objective += (
            obj.w_pos[s] * np.sum((task.x_d[s] - p) ** 2)
            + obj.w_force[s] * (fn - task.f_des[s]) ** 2
        )
        for key, val in zip(out, (q, qd, p, f_plate, tau)):
            out[key].append(np.array(val))
        if run.integrator == Kn.SEMI_IMPLICIT_EULER:
            qd = qd + run.dt * qdd
            q = q + run.dt * qd
        else:
            kq, kv = [qd], [qdd]
            for a in (0.5 * run.dt, 0.5 * run.dt, run.dt):
                q1, qd1 = q + a * kq[-1], qd + a * kv[-1]
                p1, J1, v1 = sense(q1, qd1)
                kq.append(qd1)
                kv.append(accelerate(q1, qd1, tau, p1, J1, v1)[0])
            q = q + run.dt / 6 * (kq[0] + 2 * kq[1] + 2 * kq[2] + kq[3])
            qd = qd + run.dt / 6 * (kv[0] + 2 * kv[1] + 2 * kv[2] + kv[3])
        integral = integral + run.dt * (task.x_d[s] - p)  # task-path error, see kernel
        finite = np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
        if not finite or np.abs(q).max() >= SINCOS_LIMIT:  # as the kernel: see vecmath
            status = Kn.NON_FINITE
        elif np.abs(qd).max() > run.max_speed:
            status = Kn.TOO_FAST
        if status != Kn.OK:
            objective = run.penalty * (2.0 - (s + 1) / task.x_d.shape[0])
            break
    series = {k: np.array(v) for k, v in out.items()}
    return {"objective": objective, "status": status, **series}
