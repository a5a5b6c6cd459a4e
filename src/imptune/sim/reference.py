"""Readable NumPy twin of the compiled kernel (:mod:`imptune.sim.kernel`).

Same step, same order, same numbers, written to be read. The robot is
computed independently of the kernel: forward kinematics from the
homogeneous chain (D-H or joint placements) and dynamics from the paper's
Lagrange-Euler trace formulation (:mod:`imptune.robot.lagrange_euler`). The
laws written once are the kernel's own, run as Python
(:func:`imptune.infra.numba_setup.python_twin`): the control law's step
(:mod:`imptune.controllers`) and the surface's contact
(:mod:`imptune.sim.laws`: depth and normal, the normal force, friction).
It is slow (about a millisecond per step) and exists to check the kernel
and to document it; the laws it shares with the kernel are checked against
analytic cases and MuJoCo instead (docs/controllers.md, docs/mujoco.md).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from imptune import controllers
from imptune.infra.numba_setup import python_twin
from imptune.infra.vecmath import SINCOS_LIMIT
from imptune.robot import lagrange_euler as le
from imptune.robot.redundancy import posture_torque
from imptune.sim import kernel as Kn
from imptune.sim import laws
from imptune.sim.orientation import limit_torque, orientation_torque
from imptune.sim.plan import Prepared

FloatArray = NDArray[np.float64]


def _geometry(surface: Kn.SurfaceData) -> tuple[float, ...]:
    """The surface's packed geometry, as the kernel's stage packs it for ``surface_contact``."""
    return (*surface.normal, surface.offset, *surface.center, *surface.axis, surface.radius,
            *surface.grid)  # fmt: skip


def surface_depth_normal(surface: Kn.SurfaceData, p: FloatArray) -> tuple[float, FloatArray]:
    """Penetration depth [m] of the end point ``p`` and the outward normal there: the
    kernel's :func:`imptune.sim.laws.surface_contact`, run as Python."""
    depth, nx, ny, nz = python_twin(laws.surface_contact)(
        surface.shape, _geometry(surface), surface.heights, float(p[0]), float(p[1]), float(p[2])
    )
    return float(depth), np.array([nx, ny, nz], dtype=float)


def plate_contact(surface: Kn.SurfaceData, p: FloatArray, v: FloatArray) -> tuple:
    """The surface's force on the end point: ``(f (3,) [N], its normal part fn [N], normal)``.

    The kernel's contact (``kernel._contact``: :func:`imptune.sim.laws.normal_force`,
    zero out of contact and never pulling, and the smoothed Coulomb friction
    :func:`imptune.sim.laws.friction_scale` against the tangential velocity),
    written once and run as Python.
    """
    depth, normal = surface_depth_normal(surface, p)
    nx, ny, nz = normal
    v0, v1, v2 = float(v[0]), float(v[1]), float(v[2])
    vn = nx * v0 + ny * v1 + nz * v2
    fn = python_twin(laws.normal_force)(
        surface.model, surface.stiffness, surface.damping, surface.exponent, depth, -vn
    )
    t0, t1, t2 = v0 - vn * nx, v1 - vn * ny, v2 - vn * nz
    scale = python_twin(laws.friction_scale)(
        fn, surface.friction, surface.friction_speed, t0, t1, t2
    )
    f = np.array([fn * nx + scale * t0, fn * ny + scale * t1, fn * nz + scale * t2])
    return f, float(fn), normal


def angular_jacobian(robot: object, T: FloatArray) -> FloatArray:
    """World angular Jacobian (3, n) of the last link: revolute joints' world axes."""
    cols = [
        np.zeros(3) if robot.chain.kind[j] == le.PRISMATIC else T[j][:3, :3] @ robot.chain.axis[j]
        for j in range(robot.n_joints)
    ]
    return np.column_stack(cols)


class Step(NamedTuple):
    """One step of the closed loop: the next state and what the step saw on its way."""

    q: FloatArray  # (n,) joint angles after the step [rad]
    qd: FloatArray  # (n,) joint speeds after the step [rad/s]
    integral: FloatArray  # (3,) integral of the task-path error after the step [m s]
    p: FloatArray  # (3,) end point at the start of the step [m]
    p_measured: FloatArray  # (3,) what the controller read of it [m]
    f_plate: FloatArray  # (3,) plate force on the end point at the start [N]
    fn: float  # its normal part [N]
    tau: FloatArray  # (n,) actuator torque held over the step [N m]
    #: the control law's own state after the step (imptune.controllers.STATE_ROWS values:
    #: admittance z [m], z' [m/s]; hybrid u [N]; force tracking u [m]; else zeros)
    law_state: FloatArray = np.zeros(controllers.STATE_ROWS)


def control_force(
    prepared: Prepared,
    gains: FloatArray,
    s: int,
    p: FloatArray,
    v: FloatArray,
    f: FloatArray,
    integral: FloatArray,
    state: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The control law's end-point force at step ``s`` (docs/controllers.md).

    ``p, v, f`` are what the controller measured: end point, velocity and the
    contact force on the end point (3,). The law's step is the kernel's own
    (:meth:`imptune.controllers.Law.step`), run as Python.

    Returns the force ``F`` [N], the reference error ``x_r - p`` [m] and the
    law's state after the step.
    """
    plan = prepared.plan
    task = plan.task
    law = controllers.BY_ID[plan.controller.law]
    n_d = task.n_d[s]  # the planned surface's normal at the desired point
    # the force-reading laws' measurement along the normal, summed as the kernel does
    f_m = float(f[0] * n_d[0] + f[1] * n_d[1] + f[2] * n_d[2]) if law.reads_force else 0.0
    inputs = law.step_inputs(plan.controller, s, plan.run.dt)
    e, F, state = law.step(
        np.asarray(gains, dtype=float), state, integral, task.x_d[s], task.xd_d[s],
        task.f_ff[s], (float(task.vt_deflection[s]), float(task.vt_force[s])), n_d,
        float(task.f_des[s]), p, v, f_m, inputs,
    )  # fmt: skip
    return F, e, state


def sensor_reading(
    sensor: Kn.SensorData, s: int, history: list[tuple[FloatArray, FloatArray, FloatArray]]
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """What the controller reads at step ``s``: end point, velocity and contact force.

    ``history[j]`` holds the true values at the start of step ``j`` (up to
    ``s``); a reading is the one ``delay`` steps old (the first one before
    that) plus step ``s``'s noise.
    """
    z = sensor.noise[s] if sensor.noisy else np.zeros(9)
    p, v, _ = history[max(s - sensor.pose_delay, 0)]
    f = history[max(s - sensor.force_delay, 0)][2]
    return p + z[0:3], v + z[3:6], f + z[6:9]


def reference_step(
    prepared: Prepared,
    gains: FloatArray,
    s: int,
    q: FloatArray,
    qd: FloatArray,
    integral: FloatArray,
    history: list | None = None,
    law_state: FloatArray | None = None,
) -> Step:
    """Step ``s`` of the closed loop from the state ``(q, qd, integral, law_state)``.

    The state is everything the step carries with an ideal sensor: the
    control torque is computed from it at the start of the step and held over
    it, so nothing else passes from one step to the next.
    :mod:`imptune.sim.stability` differentiates this map (impedance law). With
    ``history`` (a list, appended to: the true end point, velocity and force
    of every step so far) the controller acts on the plan's sensor reading
    instead (:func:`sensor_reading`). ``law_state`` is the control law's own
    (zeros at the start of a run; None: zeros).
    """
    plan = prepared.plan
    task, surface, ctrl, run = plan.task, plan.surface, plan.controller, plan.run
    robot = prepared.robot
    state = np.zeros(controllers.STATE_ROWS) if law_state is None else np.asarray(law_state)

    def sense(q, qd):
        T = le.world_transforms(robot, q)
        p = (T[-1] @ np.append(robot.tool, 1.0))[:3]
        # J[:, j] = z_j x (p - o_j) (revolute) or z_j (prismatic), z_j joint j's world axis
        J = le.point_jacobian_le(robot, T, p)
        return p, J, J @ qd

    def accelerate(q, qd, tau, p, J, v):
        M, h, g = le.lagrange_euler_terms(robot, q, qd)
        f_plate, fn, _ = plate_contact(surface, p, v)
        rhs = tau - h - g - robot.damping * qd + J.T @ f_plate
        return np.linalg.solve(M, rhs), fn, f_plate

    p, J, v = sense(q, qd)
    f_true = plate_contact(surface, p, v)[0]
    p_m, v_m, f_meas = p, v, f_true
    if history is not None:
        history.append((p, v, f_true))
        p_m, v_m, f_meas = sensor_reading(plan.sensor, s, history)
    F, e, state = control_force(prepared, gains, s, p_m, v_m, f_meas, integral, state)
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
    if ctrl.orientation:  # the tool frame's rotation and world angular Jacobian
        T = le.world_transforms(robot, q)
        R, Jw = T[-1][:3, :3], angular_jacobian(robot, T)
    if ctrl.null_space:  # posture control in the null space of the task
        M = le.lagrange_euler_terms(robot, q, qd)[0]
        # the task is the end point's, and with orientation on the tool's rotation too:
        # then the posture must not turn the tool either (the 6 x n [J_v; J_w])
        J_task = np.vstack([J, Jw]) if ctrl.orientation else J
        null = posture_torque(
            M, J_task, q, qd, task.q_d[s], ctrl.null_stiffness, ctrl.null_damping
        )
    if ctrl.orientation:  # orientation impedance of the tool frame (sim.orientation)
        target = ctrl.orientation_target
        R_d = target[s] if target.shape[0] > 1 else target[0]
        null = null + orientation_torque(
            R, Jw, qd, R_d, ctrl.orientation_stiffness, ctrl.orientation_damping
        )
    if ctrl.joint_limits:  # the description's limits honoured (sim.orientation.limit_torque)
        null = null + limit_torque(
            q, qd, ctrl.limit_lo, ctrl.limit_hi, ctrl.limit_margin, ctrl.limit_stiffness,
            ctrl.limit_damping, ctrl.velocity_limit, ctrl.velocity_damping,
        )  # fmt: skip
    tau = np.clip(tau_id + null + J.T @ F, -ctrl.torque_limit, ctrl.torque_limit)  # eq. 15
    qdd, fn, f_plate = accelerate(q, qd, tau, p, J, v)
    if run.integrator == Kn.SEMI_IMPLICIT_EULER:
        qd1 = qd + run.dt * qdd
        q1 = q + run.dt * qd1
    else:
        kq, kv = [qd], [qdd]
        for a in (0.5 * run.dt, 0.5 * run.dt, run.dt):
            qa, qda = q + a * kq[-1], qd + a * kv[-1]
            pa, Ja, va = sense(qa, qda)
            kq.append(qda)
            kv.append(accelerate(qa, qda, tau, pa, Ja, va)[0])
        q1 = q + run.dt / 6 * (kq[0] + 2 * kq[1] + 2 * kq[2] + kq[3])
        qd1 = qd + run.dt / 6 * (kv[0] + 2 * kv[1] + 2 * kv[2] + kv[3])
    # the task-path error, see kernel; or the reference error (force tracking)
    integrates_e = controllers.BY_ID[ctrl.law].integrates_reference_error
    error = e if integrates_e else task.x_d[s] - p_m
    integral1 = integral + run.dt * error
    return Step(q1, qd1, integral1, p, p_m, f_plate, float(fn), tau, state)


def reference_rollout(
    prepared: Prepared, gains: FloatArray, n_steps: int | None = None
) -> dict[str, FloatArray | float | int]:
    """Simulate ``n_steps`` (default: all) with ``gains``, one row of the law's kernel rows.

    Impedance: the 9 per-axis gains (:func:`imptune.sim.plan.gain_rows`).

    Returns the objective, the status code and the recorded series
    (``q, qd, x, x_measured, f_contact, tau``) with one row per step. The
    controller acts on the plan's sensor readings.
    """
    plan = prepared.plan
    task, obj, run = plan.task, plan.objective, plan.run
    S = task.x_d.shape[0] if n_steps is None else n_steps
    q, qd = run.q0.copy(), run.qd0.copy()
    integral = np.zeros(3)
    state = np.zeros(controllers.STATE_ROWS)
    out = {k: [] for k in ("q", "qd", "x", "x_measured", "f_contact", "tau")}
    objective, status = 0.0, Kn.OK
    history: list = []
    for s in range(S):
        step = reference_step(prepared, gains, s, q, qd, integral, history, state)
        objective += (
            obj.w_pos[s] * np.sum((task.x_d[s] - step.p) ** 2)
            + obj.w_force[s] * (step.fn - task.f_des[s]) ** 2
        )
        for key, val in zip(out, (q, qd, step.p, step.p_measured, step.f_plate, step.tau)):
            out[key].append(np.array(val))
        q, qd, integral, state = step.q, step.qd, step.integral, step.law_state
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
