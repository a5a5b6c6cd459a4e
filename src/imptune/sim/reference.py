"""Readable NumPy twin of the compiled kernel (:mod:`imptune.sim.kernel`).

Same step, same order, same numbers, written to be read: forward kinematics
from the homogeneous D-H chain and dynamics from the paper's Lagrange-Euler
trace formulation (:mod:`imptune.robot.lagrange_euler`). It is slow (about a
millisecond per step) and exists to check the kernel and to document it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from imptune.robot import lagrange_euler as le
from imptune.sim import kernel as Kn
from imptune.sim.plan import Prepared

FloatArray = NDArray[np.float64]


def plate_force(P: Kn.KernelPlan, p: FloatArray, v: FloatArray) -> float:
    """Normal force of the plate on the end point [N]; zero out of contact, never pulling."""
    depth = P.plane_offset - P.normal @ p
    if depth <= 0.0:
        return 0.0
    rate = -P.normal @ v
    if P.contact_model == Kn.KELVIN_VOIGT:
        f = P.contact_k * depth + P.contact_c * rate
    else:
        f = P.contact_k * depth**P.contact_exp * (1.0 + P.contact_c * rate)
    return max(f, 0.0)


def plate_friction(P: Kn.KernelPlan, v: FloatArray, fn: float) -> FloatArray:
    """Coulomb friction against the tangential velocity, smoothed below ``friction_v``."""
    if P.friction_mu == 0.0 or fn == 0.0:
        return np.zeros(3)
    v_t = v - (P.normal @ v) * P.normal
    return -P.friction_mu * fn * v_t / np.sqrt(v_t @ v_t + P.friction_v**2)


def reference_rollout(
    prepared: Prepared, gains: FloatArray, n_steps: int | None = None
) -> dict[str, FloatArray | float | int]:
    """Simulate ``n_steps`` (default: all) with per-axis ``gains`` (9,).

    Returns the objective, the status code and the recorded series
    (``q, qd, x, f_contact, tau``) with one row per step.
    """
    P = prepared.plan
    robot = prepared.robot
    S = P.x_d.shape[0] if n_steps is None else n_steps
    Kp, Bd, Ki = gains[0:3], gains[3:6], gains[6:9]
    kn = P.normal @ (Kp * P.normal)
    q, qd = P.q0.copy(), P.qd0.copy()
    integral = np.zeros(3)
    out = {k: [] for k in ("q", "qd", "x", "f_contact", "tau")}
    objective, status = 0.0, Kn.OK

    def sense(q, qd):
        T = le.world_transforms(robot, q)
        p = (T[-1] @ np.append(robot.tool, 1.0))[:3]
        # J[:, j] = z_j x (p - o_j): revolute joint j turns about frame j-1's z-axis
        J = np.column_stack([np.cross(T[j][:3, 2], p - T[j][:3, 3]) for j in range(len(q))])
        return p, J, J @ qd

    def accelerate(q, qd, tau, p, J, v):
        M, h, g = le.lagrange_euler_terms(robot, q, qd)
        fn = plate_force(P, p, v)
        f_plate = fn * P.normal + plate_friction(P, v, fn)
        rhs = tau - h - g + J.T @ f_plate
        return np.linalg.solve(M, rhs), fn, f_plate

    for s in range(S):
        p, J, v = sense(q, qd)
        offset = 0.0
        if P.vt_force[s] > 0.0:
            depth = (P.vt_force[s] / P.contact_k) ** (
                1.0 if P.contact_model == Kn.KELVIN_VOIGT else 1.0 / P.contact_exp
            )
            offset = depth + (P.vt_force[s] / kn if kn > 0 else 0.0)
        e = P.x_d[s] - offset * P.normal - p
        F = Kp * e + Bd * (P.xd_d[s] - v) + Ki * integral + P.f_ff[s]  # eqs. 12 and 16
        if P.ff_mode == Kn.FF_DESIRED:
            tau_id = P.tau_d[s]
        elif P.ff_mode == Kn.FF_MEASURED:
            M, h, g = le.lagrange_euler_terms(robot, q, qd)
            tau_id = M @ P.qdd_d[s] + h + g
        elif P.ff_mode == Kn.FF_GRAVITY:
            tau_id = le.lagrange_euler_terms(robot, q, np.zeros_like(q))[2]
        else:
            tau_id = np.zeros_like(q)
        tau = np.clip(tau_id + J.T @ F, -P.torque_limit, P.torque_limit)  # eq. 15 + Fig. 2
        qdd, fn, f_plate = accelerate(q, qd, tau, p, J, v)
        objective += (
            P.w_pos[s] * np.sum((P.x_d[s] - p) ** 2) + P.w_force[s] * (fn - P.f_des[s]) ** 2
        )
        for key, val in zip(out, (q, qd, p, f_plate, tau)):
            out[key].append(np.array(val))
        if P.integrator == Kn.SEMI_IMPLICIT_EULER:
            qd = qd + P.dt * qdd
            q = q + P.dt * qd
        else:
            kq, kv = [qd], [qdd]
            for a in (0.5 * P.dt, 0.5 * P.dt, P.dt):
                q1, qd1 = q + a * kq[-1], qd + a * kv[-1]
                p1, J1, v1 = sense(q1, qd1)
                kq.append(qd1)
                kv.append(accelerate(q1, qd1, tau, p1, J1, v1)[0])
            q = q + P.dt / 6 * (kq[0] + 2 * kq[1] + 2 * kq[2] + kq[3])
            qd = qd + P.dt / 6 * (kv[0] + 2 * kv[1] + 2 * kv[2] + kv[3])
        integral = integral + P.dt * (P.x_d[s] - p)  # task-path error, see kernel
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            status = Kn.NON_FINITE
        elif np.abs(qd).max() > P.max_speed:
            status = Kn.TOO_FAST
        if status != Kn.OK:
            objective = P.penalty * (2.0 - (s + 1) / P.x_d.shape[0])
            break
    series = {k: np.array(v) for k, v in out.items()}
    return {"objective": objective, "status": status, **series}
