"""The compiled closed loop: impedance controller + robot + plate, many rollouts in lockstep.

One call advances a *block* of ``LANES`` rollouts (one gain vector each) of
the same scenario step by step together. Every per-rollout quantity lives in
one flat workspace, row ``r`` of lane ``l`` at ``r * LANES + l`` (rows fixed
at compile time, :func:`layout`), so the loops over lanes compile to SIMD
code (see docs/performance.md for what keeps them so); rollouts that diverge
are masked out and parked without stopping the others. :func:`run_block` is the one entry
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
  :mod:`imptune.robot.closed_form_rrr` (the robot's numbers are read from
  the plan at run time); straight-line code, vectorised across lanes;
- :func:`imptune.robot.lane_dynamics.dynamics` for any serial chain:
  world-frame kinematics, recursive Newton-Euler and the composite-rigid-body
  mass matrix, joint by joint, vectorised across lanes too.

Everything else (control law, contact, solve, objective, integrator,
divergence checks) is written once, below and in :mod:`imptune.sim.laws`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import literally, njit, typeof, types
from numba.extending import overload
from numba.np.unsafe.ndarray import to_fixed_tuple

from imptune import controllers as C
from imptune.infra.numba_setup import INLINE, JIT, as_constant, compiling, pick
from imptune.infra.vecmath import SINCOS_LIMIT
from imptune.robot import closed_form_pattern as CFP
from imptune.robot import closed_form_rrr as CF
from imptune.robot import lane_dynamics as LD
from imptune.sim import laws
from imptune.sim import orientation as OR

OK, NON_FINITE, TOO_FAST, SINGULAR = 0, 1, 2, 3
STATUS_TEXT = {
    OK: "ok",
    NON_FINITE: "state became non-finite (or a joint angle passed 1e6 rad)",
    TOO_FAST: "a joint exceeded simulation.max_joint_speed",
    SINGULAR: "the mass matrix became singular",
}
FF_DESIRED, FF_MEASURED, FF_GRAVITY, FF_NONE = 0, 1, 2, 3
KELVIN_VOIGT, HUNT_CROSSLEY = laws.KELVIN_VOIGT, laws.HUNT_CROSSLEY
PLANE, SPHERE, CYLINDER, HEIGHTMAP = laws.PLANE, laws.SPHERE, laws.CYLINDER, laws.HEIGHTMAP
SEMI_IMPLICIT_EULER, RK4 = 0, 1
CLOSED_FORM, GENERIC = 0, 1

#: Rollouts per compiled block (the SIMD batch width).
LANES = LD.LANES
#: Gains per rollout of the impedance law: ``kx ky kz bx by bz ix iy iz`` (each law
#: has its own count: imptune.controllers)
N_GAINS = 9
IMPEDANCE, VARIABLE_IMPEDANCE, ADMITTANCE = C.IMPEDANCE, C.VARIABLE_IMPEDANCE, C.ADMITTANCE
HYBRID, FORCE_TRACKING = C.HYBRID, C.FORCE_TRACKING


class RobotData(NamedTuple):
    """The robot's numbers (shapes in :mod:`imptune.robot.kernels`)."""

    dh: np.ndarray  # (n, 6) packed D-H for the closed form; (0, 6) if the chain has none
    joints: np.ndarray  # (n, 17) packed joint chain, read by the generic path
    base_R: np.ndarray
    base_p: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    gravity: np.ndarray
    tool: np.ndarray
    damping: np.ndarray  # (n,) viscous joint damping, added to h (generic path only)


class TaskData(NamedTuple):
    """The task, one row per step (S steps)."""

    x_d: np.ndarray  # (S, 3) desired end point [m]
    q_d: np.ndarray  # (S, n) desired joint path (the null-space posture target) [rad]
    xd_d: np.ndarray  # (S, 3) desired end-point velocity [m/s]
    qdd_d: np.ndarray  # (S, n) desired joint acceleration (measured feed-forward)
    tau_d: np.ndarray  # (S, n) inverse dynamics along the desired path [N m]
    f_ff: np.ndarray  # (S, 3) eq. 16 force feed-forward [N]
    f_des: np.ndarray  # (S,) desired normal force in the objective [N]
    vt_force: np.ndarray  # (S,) force the virtual trajectory is planned for [N]
    vt_deflection: np.ndarray  # (S,) plate deflection at that force [m]
    n_d: np.ndarray  # (S, 3) outward surface normal at the desired point (planned surface)


class SurfaceData(NamedTuple):
    """The true surface (:func:`imptune.sim.laws.surface_contact`) with its contact law."""

    shape: int  # PLANE, SPHERE, CYLINDER or HEIGHTMAP
    normal: np.ndarray  # (3,) plane: unit, pointing out of the surface
    offset: float  # plane: n . point [m]
    center: np.ndarray  # (3,) sphere: centre; cylinder: a point on the axis [m]
    axis: np.ndarray  # (3,) cylinder: unit axis
    radius: float  # sphere, cylinder [m]
    heights: np.ndarray  # height map: (ny + 2, nx + 2) padded nodes [m]; (0,) otherwise
    grid: np.ndarray  # height map: (x0, y0, z0, dx, dy) [m]
    model: int  # KELVIN_VOIGT or HUNT_CROSSLEY
    stiffness: float
    damping: float
    exponent: float
    friction: float  # Coulomb coefficient (0: frictionless, the paper)
    friction_speed: float  # regularising slip speed [m/s]


class ControllerData(NamedTuple):
    feedforward: int  # FF_DESIRED, FF_MEASURED, FF_GRAVITY or FF_NONE
    torque_limit: np.ndarray  # (n,) [N m], inf for none
    # null-space posture control (generic path): N^T (K (q_d - q) - D qd), see
    # _posture_projector (its scalar twin: imptune.robot.kernels.null_space_torque)
    null_space: bool
    null_stiffness: np.ndarray  # (n,) [N m/rad]
    null_damping: np.ndarray  # (n,) [N m s/rad]
    # orientation impedance of the tool frame (generic path), see imptune.sim.orientation;
    # off: one identity row and zero gains, never read
    orientation: bool
    orientation_target: np.ndarray  # (1 or S, 3, 3) desired tool rotation (world)
    orientation_stiffness: np.ndarray  # (3,) about the tool axes [N m/rad]
    orientation_damping: np.ndarray  # (3,) [N m s/rad]
    # joint-limit spring/damper and velocity damper (generic path), see
    # imptune.sim.orientation.add_limit_torque
    joint_limits: bool
    limit_lo: np.ndarray  # (n,) lower position limits [rad or m], -inf for none
    limit_hi: np.ndarray  # (n,) upper
    limit_margin: float  # [rad or m] band inside each limit where the spring acts
    limit_stiffness: float  # [N m/rad]
    limit_damping: float  # [N m s/rad]
    velocity_limit: np.ndarray  # (n,) [rad/s], inf for none
    velocity_damping: float  # [N m s/rad]
    # the control law (imptune.controllers: IMPEDANCE ... FORCE_TRACKING), a compile-time key:
    # each law's kernel compiles that law's step alone
    law: int = 0
    # variable impedance, per step: the segments whose gains are blended, and how far
    blend_from: np.ndarray = np.zeros(0, dtype=np.int64)  # (S,)
    blend_to: np.ndarray = np.zeros(0, dtype=np.int64)  # (S,)
    blend: np.ndarray = np.zeros(0)  # (S,) in [0, 1]
    # hybrid and force tracking, per step: 1.0 where the normal is under force control
    selection: np.ndarray = np.zeros(0)  # (S,)
    # their integrator's clamp: hybrid [N], force tracking [m]
    force_limit: float = 0.0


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


class SensorData(NamedTuple):
    """What the controller measures: the true end point, velocity and force, late and noisy.

    The reading used at step ``s`` is the true value ``delay`` steps earlier
    (the first reading before that) plus row ``s`` of ``noise``. The same
    noise serves every lane (common random numbers: gains are compared on
    the same sensor record).
    """

    pose_delay: int  # steps, for the end point and its velocity
    force_delay: int  # steps, for the contact force
    noisy: bool  # False: ``noise`` is (0, 9) and never read
    noise: np.ndarray  # (S, 9) added to the end point [m], velocity [m/s], force [N]
    #: the control law reads the force sensor: the contact force at the sampled
    #: state is measured before the law acts (a compile-time constant of the kernel)
    reads_force: bool = False


def ideal_sensor() -> SensorData:
    """An ideal sensor: no delay, no noise (the paper's)."""
    return SensorData(0, 0, False, np.zeros((0, 9)))


class KernelPlan(NamedTuple):
    """Everything the kernel reads; built once per scenario (see plan.py)."""

    robot: RobotData
    task: TaskData
    surface: SurfaceData
    controller: ControllerData
    objective: ObjectiveData
    run: RunData
    sensor: SensorData
    closed_form: np.ndarray  # (N_CONSTANTS,) RRR closed-form coefficients, empty if none
    # CLOSED_FORM when the closed form applies, else GENERIC; GENERIC may be forced
    # (the results agree to rounding; see docs/performance.md)
    dynamics: int = CLOSED_FORM


class Recording(NamedTuple):
    """Per-step series of lane 0 when ``record`` is true (else zero-length arrays)."""

    q: np.ndarray  # (S, n)
    qd: np.ndarray  # (S, n)
    x: np.ndarray  # (S, 3)
    xr: np.ndarray  # (S, 3) reference the controller tracked
    x_measured: np.ndarray  # (S, 3) end point the controller measured [m]
    f_measured: np.ndarray  # (S, 3) contact force it measured [N] (zero unless the law reads it)
    f_contact: np.ndarray  # (S, 3) plate force on the robot [N]
    f_normal: np.ndarray  # (S,) its part along the surface normal at the contact [N]
    f_int: np.ndarray  # (S, 3) eq. 12/16 interaction force [N]
    tau: np.ndarray  # (S, n) actuator torque [N m]


def empty_recording(n: int, steps: int = 0) -> Recording:
    return Recording(
        np.zeros((steps, n)), np.zeros((steps, n)), np.zeros((steps, 3)), np.zeros((steps, 3)),
        np.zeros((steps, 3)), np.zeros((steps, 3)), np.zeros((steps, 3)), np.zeros(steps),
        np.zeros((steps, 3)), np.zeros((steps, n)),
    )  # fmt: skip


@njit(**INLINE)
def dynamics_rows(n):
    """Row offsets of ``p, J, M, h, g`` in a dynamics block and its row count.

    The block holds the end point ``p`` (3), the Jacobian ``J`` row-major
    (3 n), the mass matrix ``M`` row-major (n n), the bias ``h = c + g`` (n)
    and the gravity torques ``g`` (n).
    """
    P0, J0 = 0, 3
    M0 = J0 + 3 * n
    H0 = M0 + n * n
    G0 = H0 + n
    return P0, J0, M0, H0, G0, G0 + n


class Rows(NamedTuple):
    """The lane workspace's rows (:func:`layout`): the first row of each quantity."""

    Q: int  # joint angles (n)
    QD: int  # joint speeds (n)
    Y: int  # the stage's joint angles (n)
    YD: int  # the stage's joint speeds (n)
    DYN: int  # the dynamics block (dynamics_rows)
    VEL: int  # end-point velocity (3)
    E: int  # reference error (3)
    FI: int  # interaction force (3)
    FC: int  # plate force (3) and its normal part
    TAU: int  # torque (n)
    CH: int  # the mass matrix's factor (n n)
    QDD: int  # joint accelerations (n)
    KQ: int  # the integrator's angle slopes (4 n)
    KV: int  # its speed slopes (4 n)
    DX: int  # task-path error (3)
    INTEG: int  # its integral (3)
    OBJ: int  # objective
    OK_: int  # 1.0 while the mass matrix is regular
    ALIVE: int  # 1.0 for a live lane
    SIZE: int  # the workspace's length without the generic path's area (not a row)


@njit(**INLINE)
def layout(n):
    """Rows of the lane workspace (each ``LANES`` wide) and where its per-step area starts.

    Every per-rollout number of a block lives in one flat array, row ``r`` of
    lane ``l`` at ``r * LANES + l``, at offsets fixed at compile time: the
    compiler can then prove that the rows do not overlap and vectorise the
    loop over lanes without run-time alias checks (which it gives up on).
    Rows: state ``q, qd``; stage state ``y, yd``; dynamics (:func:`dynamics_rows`);
    end-point velocity; reference error ``e``; interaction force ``Fi``; plate force ``fc`` (3 and
    its normal part); torque; the mass matrix's factor (the projector's Cholesky, then the
    step's L D L^T); ``qdd``; integrator slopes
    ``kq, kv`` (4 stages); task-path error ``dx``; its integral; objective;
    flags ``ok`` and ``alive`` (1.0 or 0.0); then the sensor's rows
    (:func:`sensor_rows`) and the control law's state (:func:`law_rows`).
    """
    Q = 0
    QD = Q + n
    Y = QD + n
    YD = Y + n
    DYN = YD + n
    VEL = DYN + dynamics_rows(n)[5]
    E = VEL + 3
    FI = E + 3
    FC = FI + 3
    TAU = FC + 4
    CH = TAU + n
    QDD = CH + n * n
    KQ = QDD + n
    KV = KQ + 4 * n
    DX = KV + 4 * n
    INTEG = DX + 3
    OBJ = INTEG + 3
    OK_ = OBJ + 1
    ALIVE = OK_ + 1
    SIZE = (ALIVE + 1 + SENSOR_ROWS + C.STATE_ROWS + 1) * LANES  # + the step's end code
    return Rows(Q, QD, Y, YD, DYN, VEL, E, FI, FC, TAU, CH, QDD, KQ, KV, DX, INTEG, OBJ, OK_,
                ALIVE, SIZE)  # fmt: skip


SENSOR_ROWS = 18


@njit(**INLINE)
def sensor_rows(n):
    """Rows of the measured end point ``MP``, velocity ``MV`` and force ``MF`` (3 each)
    and of the delayed true values ``DP, DV, DF`` copied in from the history."""
    MP = layout(n).ALIVE + 1
    return MP, MP + 3, MP + 6, MP + 9, MP + 12, MP + 15


@njit(**INLINE)
def law_rows(n):
    """First of the control law's ``controllers.STATE_ROWS`` state rows (after the sensor's)."""
    return layout(n).ALIVE + 1 + SENSOR_ROWS


@njit(**INLINE)
def end_code_row(n):
    """The row of each lane's end code of the step just taken (a status, as a float)."""
    return law_rows(n) + C.STATE_ROWS


@njit(**INLINE)
def _dynamics_closed_form(pattern, Kc, w, DYN, Y, YD, l):
    """``p, J, M, h, g`` of lane ``l`` from the RRR closed form (straight-line, SIMD-able)."""
    # the terms compiled for the robot's zero coefficients (imptune.robot.closed_form_pattern)
    t = CFP.terms(pattern, Kc, w[Y * LANES + l], w[(Y + 1) * LANES + l], w[(Y + 2) * LANES + l],
                 w[YD * LANES + l], w[(YD + 1) * LANES + l], w[(YD + 2) * LANES + l])  # fmt: skip
    # constant tuple indices only: a tuple indexed in a loop goes through the
    # stack, which keeps the lane loop from vectorising
    (p0, p1, p2, J00, J01, J02, J10, J11, J12, J20, J21, J22,
     M00, M01, M02, M11, M12, M22, c0, c1, c2, g0, g1, g2) = t  # fmt: skip
    d = DYN * LANES + l
    w[d] = p0
    w[d + 1 * LANES] = p1
    w[d + 2 * LANES] = p2
    w[d + 3 * LANES] = J00
    w[d + 4 * LANES] = J01
    w[d + 5 * LANES] = J02
    w[d + 6 * LANES] = J10
    w[d + 7 * LANES] = J11
    w[d + 8 * LANES] = J12
    w[d + 9 * LANES] = J20
    w[d + 10 * LANES] = J21
    w[d + 11 * LANES] = J22
    w[d + 12 * LANES] = M00
    w[d + 13 * LANES] = M01
    w[d + 14 * LANES] = M02
    w[d + 15 * LANES] = M01
    w[d + 16 * LANES] = M11
    w[d + 17 * LANES] = M12
    w[d + 18 * LANES] = M02
    w[d + 19 * LANES] = M12
    w[d + 20 * LANES] = M22
    w[d + 21 * LANES] = c0 + g0
    w[d + 22 * LANES] = c1 + g1
    w[d + 23 * LANES] = c2 + g2
    w[d + 24 * LANES] = g0
    w[d + 25 * LANES] = g1
    w[d + 26 * LANES] = g2


@njit(**INLINE)
def _posture_projector(m, n, plan, s, w, l, G):
    """Lane ``l``'s null-space posture torque ``N^T (K (q_d - q) - D qd)`` into rows ``N``.

    Straight-line code for a compile-time ``m`` (3 rows of ``J``, the end
    point's, or 6, ``[J_v; J_w]`` with orientation impedance: franka_ros'
    convention) and ``n``, vectorised across lanes: ``N^T tau0 = tau0 - J^T
    Lambda J M^-1 tau0`` with ``Lambda^-1 = J M^-1 J^T = V^T V``, ``V = L^-1
    J^T`` (``M = L L^T``, the Cholesky factor in rows ``CH``, which
    :func:`_accelerate` then overwrites with its own L D L^T factor of
    ``M``). Zero where ``M`` or ``J M^-1 J^T`` is singular (the projector is
    undefined at a kinematic singularity). Never compiled for ``m >= n``: no null space is left and
    :func:`kernel_key` gives the kernel no projector.
    """
    lay = layout(n)
    Y, YD, DYN, CH = lay.Y, lay.YD, lay.DYN, lay.CH
    _, J0, M0, _, _, _ = dynamics_rows(n)
    rows = LD.generic_rows(n)
    Z0, N0, P0 = rows[2], rows[10], rows[11]
    N, U = G + N0, G + P0
    V = U + n
    A = V + 6 * n
    LA = A + 36
    B = LA + 36
    ctrl = plan.controller
    q_d, kq, kd = plan.task.q_d[s], ctrl.null_stiffness, ctrl.null_damping
    joints = plan.robot.joints
    for i in range(n):
        w[(N + i) * LANES + l] = (kq[i] * (q_d[i] - w[(Y + i) * LANES + l])
                                  - kd[i] * w[(YD + i) * LANES + l])  # fmt: skip
    ok = _cholesky_rows(n, w, l, DYN + M0, CH)
    for i in range(n):  # U = L^-1 tau0
        acc = w[(N + i) * LANES + l]
        for k in range(i):
            acc -= w[(CH + i * n + k) * LANES + l] * w[(U + k) * LANES + l]
        w[(U + i) * LANES + l] = acc * w[(CH + i * n + i) * LANES + l]
    for r in range(m):  # V_r = L^-1 (row r of J)
        for i in range(n):
            if r < 3:
                acc = w[(DYN + J0 + r * n + i) * LANES + l]
            else:  # the angular rows: the joint's world axis, zero for a prismatic joint
                acc = pick(joints[i, 0] == 0.0, w[(G + Z0 + 3 * i + r - 3) * LANES + l], 0.0)
            for k in range(i):
                acc -= w[(CH + i * n + k) * LANES + l] * w[(V + r * n + k) * LANES + l]
            w[(V + r * n + i) * LANES + l] = acc * w[(CH + i * n + i) * LANES + l]
    for r in range(m):
        acc = 0.0
        for i in range(n):
            acc += w[(V + r * n + i) * LANES + l] * w[(U + i) * LANES + l]
        w[(B + r) * LANES + l] = acc
        for c in range(r + 1):
            acc = 0.0
            for i in range(n):
                acc += w[(V + r * n + i) * LANES + l] * w[(V + c * n + i) * LANES + l]
            w[(A + r * m + c) * LANES + l] = acc
            w[(A + c * m + r) * LANES + l] = acc
    ok = ok & _cholesky_rows(m, w, l, A, LA)
    _cholesky_solve_rows(m, w, l, LA, B)  # B = Lambda J M^-1 tau0
    for i in range(n):
        acc = 0.0
        for r in range(m):
            if r < 3:
                jr = w[(DYN + J0 + r * n + i) * LANES + l]
            else:
                jr = pick(joints[i, 0] == 0.0, w[(G + Z0 + 3 * i + r - 3) * LANES + l], 0.0)
            acc += jr * w[(B + r) * LANES + l]
        out = w[(N + i) * LANES + l] - acc
        w[(N + i) * LANES + l] = out if ok else 0.0


@njit(**INLINE)
def _cholesky_rows(n, w, l, A, L):
    """Lane ``l``'s lower Cholesky factor of the n x n matrix at rows ``A`` into rows ``L``,
    with the reciprocals of the pivots on its diagonal.

    False if a pivot falls below 1e-12 of its diagonal entry (lost to
    rounding: singular); the factor then holds 1 there, so what follows stays finite.
    """
    ok = True
    for j in range(n):
        ajj = w[(A + j * n + j) * LANES + l]
        acc = ajj
        for k in range(j):
            x = w[(L + j * n + k) * LANES + l]
            acc -= x * x
        good = acc > 1e-12 * ajj
        ok = ok & good
        # abs() lets the compiler prove the root real and use the SIMD square root
        # the diagonal holds the pivot's reciprocal: the solves multiply (a SIMD division
        # costs several multiplications; measured 9 % of the paper arm's step)
        inv = 1.0 / math.sqrt(abs(acc) if good else 1.0)
        w[(L + j * n + j) * LANES + l] = inv
        for i in range(j + 1, n):
            acc = w[(A + i * n + j) * LANES + l]
            for k in range(j):
                acc -= w[(L + i * n + k) * LANES + l] * w[(L + j * n + k) * LANES + l]
            w[(L + i * n + j) * LANES + l] = acc * inv
    return ok


@njit(**INLINE)
def _ldlt_rows(n, w, l, A, L):
    """Lane ``l``'s ``A = L D L^T`` into rows ``L``: the unit lower factor below the
    diagonal, ``1 / D`` on it, ``L D`` (by rows) above it.

    No square roots, unlike Cholesky (a SIMD square root costs as much as a division);
    False if a pivot falls below 1e-12 of its diagonal entry (singular), and the pivot
    is then taken as 1 so that what follows stays finite.
    """
    ok = True
    for j in range(n):
        ajj = w[(A + j * n + j) * LANES + l]
        acc = ajj
        for k in range(j):
            acc -= w[(L + j * n + k) * LANES + l] * w[(L + k * n + j) * LANES + l]
        good = acc > 1e-12 * ajj
        ok = ok & good
        inv = 1.0 / (acc if good else 1.0)
        w[(L + j * n + j) * LANES + l] = inv
        for i in range(j + 1, n):
            acc = w[(A + i * n + j) * LANES + l]
            for k in range(j):
                acc -= w[(L + i * n + k) * LANES + l] * w[(L + k * n + j) * LANES + l]
            w[(L + j * n + i) * LANES + l] = acc
            w[(L + i * n + j) * LANES + l] = acc * inv
    return ok


@njit(**INLINE)
def _ldlt_solve_rows(n, w, l, L, x):
    """Solve ``L D L^T x = b`` in place for lane ``l``: ``b`` in rows ``x``, the factor
    from :func:`_ldlt_rows`."""
    for i in range(n):
        acc = w[(x + i) * LANES + l]
        for k in range(i):
            acc -= w[(L + i * n + k) * LANES + l] * w[(x + k) * LANES + l]
        w[(x + i) * LANES + l] = acc
    for i in range(n - 1, -1, -1):
        acc = w[(x + i) * LANES + l] * w[(L + i * n + i) * LANES + l]
        for k in range(i + 1, n):
            acc -= w[(L + k * n + i) * LANES + l] * w[(x + k) * LANES + l]
        w[(x + i) * LANES + l] = acc


@njit(**INLINE)
def _cholesky_solve_rows(n, w, l, L, x):
    """Solve ``L L^T x = b`` in place for lane ``l``: ``b`` in rows ``x``, ``L`` from
    :func:`_cholesky_rows`."""
    for i in range(n):
        acc = w[(x + i) * LANES + l]
        for k in range(i):
            acc -= w[(L + i * n + k) * LANES + l] * w[(x + k) * LANES + l]
        w[(x + i) * LANES + l] = acc * w[(L + i * n + i) * LANES + l]
    for i in range(n - 1, -1, -1):
        acc = w[(x + i) * LANES + l]
        for k in range(i + 1, n):
            acc -= w[(L + k * n + i) * LANES + l] * w[(x + k) * LANES + l]
        w[(x + i) * LANES + l] = acc * w[(L + i * n + i) * LANES + l]


@njit(**INLINE)
def _pose_torques(from_projector, plan, n, s, w, G):
    """Every lane's orientation and joint-limit torques added to rows ``N``.

    Rows ``N`` hold the posture torque when ``from_projector`` (the projector
    wrote them this step) and start from zero otherwise. Joint-outer and
    lane-inner like :mod:`imptune.robot.lane_dynamics`, the laws of
    :mod:`imptune.sim.orientation` on each lane's scalars; the tool's angular
    velocity and moment use the projector's work rows ``P``, free by now.
    """
    lay = layout(n)
    Y, YD = lay.Y, lay.YD
    rows = LD.generic_rows(n)
    R0, Z0 = rows[0], rows[2]
    N, P = G + rows[10], G + rows[11]
    ct = plan.controller
    if not from_projector:
        for i in range(n):
            for l in range(LANES):
                w[(N + i) * LANES + l] = 0.0
    if ct.orientation:
        joints = plan.robot.joints
        target = ct.orientation_target
        R_d = target[s] if target.shape[0] > 1 else target[0]
        # the lane-invariant numbers as scalars: loads from arrays that might alias
        # the workspace would stay in the loop
        Rd = (R_d[0, 0], R_d[0, 1], R_d[0, 2], R_d[1, 0], R_d[1, 1], R_d[1, 2], R_d[2, 0],
              R_d[2, 1], R_d[2, 2])  # fmt: skip
        k, d = ct.orientation_stiffness, ct.orientation_damping
        stiffness, damping = (k[0], k[1], k[2]), (d[0], d[1], d[2])
        for r in range(3):  # omega = J_w qd: revolute joints turn the tool about their axes
            for l in range(LANES):
                w[(P + r) * LANES + l] = 0.0
        for i in range(n):
            if joints[i, 0] == 0.0:
                for r in range(3):
                    for l in range(LANES):
                        w[(P + r) * LANES + l] += (w[(G + Z0 + 3 * i + r) * LANES + l]
                                                   * w[(YD + i) * LANES + l])  # fmt: skip
        T = G + R0 + 9 * n  # the tool frame's rotation
        for l in range(LANES):
            mx, my, mz = OR.tool_moment(
                (w[T * LANES + l], w[(T + 1) * LANES + l], w[(T + 2) * LANES + l],
                 w[(T + 3) * LANES + l], w[(T + 4) * LANES + l], w[(T + 5) * LANES + l],
                 w[(T + 6) * LANES + l], w[(T + 7) * LANES + l], w[(T + 8) * LANES + l]),
                Rd, w[P * LANES + l], w[(P + 1) * LANES + l], w[(P + 2) * LANES + l],
                stiffness, damping,
            )  # fmt: skip
            w[(P + 3) * LANES + l] = mx
            w[(P + 4) * LANES + l] = my
            w[(P + 5) * LANES + l] = mz
        for i in range(n):  # J_w^T m
            if joints[i, 0] == 0.0:
                for l in range(LANES):
                    u = 0.0
                    for r in range(3):
                        u += w[(G + Z0 + 3 * i + r) * LANES + l] * w[(P + 3 + r) * LANES + l]
                    w[(N + i) * LANES + l] += u
    if ct.joint_limits:
        margin, kl, dl = ct.limit_margin, ct.limit_stiffness, ct.limit_damping
        vd = ct.velocity_damping
        for i in range(n):
            lo, hi, vmax = ct.limit_lo[i], ct.limit_hi[i], ct.velocity_limit[i]
            for l in range(LANES):
                w[(N + i) * LANES + l] += OR.joint_limit_torque(
                    w[(Y + i) * LANES + l], w[(YD + i) * LANES + l], lo, hi, margin, kl, dl,
                    vmax, vd,
                )  # fmt: skip


@njit(**INLINE)
def _torque(n, mode, w, l, f0, f1, f2, tau_d, qdd_d, limit, null, with_null):
    """Eq. 15 for lane ``l``: ``tau = tau_id + J^T F``, clipped, into ``w``."""
    lay = layout(n)
    DYN, TAU = lay.DYN, lay.TAU
    _, J0, M0, H0, G0, _ = dynamics_rows(n)
    for i in range(n):
        # every candidate computed and one selected: branches on the mode (which
        # would need masked loads) keep the lane loop from vectorising
        u_meas = w[(DYN + H0 + i) * LANES + l]
        for j in range(n):
            u_meas += w[(DYN + M0 + i * n + j) * LANES + l] * qdd_d[j]
        # selects, not branches (numba_setup.pick): loads under a branch on the mode
        # would keep the lane loop scalar on most AVX2 CPUs
        u = pick(mode == FF_DESIRED, tau_d[i], 0.0)
        u = pick(mode == FF_MEASURED, u_meas, u)
        u = pick(mode == FF_GRAVITY, w[(DYN + G0 + i) * LANES + l], u)
        if with_null:
            u += w[(null + i) * LANES + l]
        t = u + (w[(DYN + J0 + i) * LANES + l] * f0 + w[(DYN + J0 + n + i) * LANES + l] * f1
                 + w[(DYN + J0 + 2 * n + i) * LANES + l] * f2)  # fmt: skip
        lim = limit[i]
        # a clip written as selects: Numba's min/max keep the loop scalar
        t = -lim if t < -lim else t
        w[(TAU + i) * LANES + l] = lim if t > lim else t


@njit(**INLINE)
def _contact(n, model, shape, surf, w, l, v0, v1, v2):
    """Plate force on lane ``l`` at its stage state into ``fc``: ``(fx, fy, fz)``."""
    DYN, FC = layout(n).DYN, layout(n).FC
    geometry, heights, k, c, expo, mu, v_eps = surf
    depth, nx, ny, nz = laws.surface_contact(
        shape,
        geometry,
        heights,
        w[DYN * LANES + l],
        w[(DYN + 1) * LANES + l],
        w[(DYN + 2) * LANES + l],
    )
    vn = nx * v0 + ny * v1 + nz * v2
    fn = laws.normal_force(model, k, c, expo, depth, -vn)
    t0 = v0 - vn * nx
    t1 = v1 - vn * ny
    t2 = v2 - vn * nz
    s = laws.friction_scale(fn, mu, v_eps, t0, t1, t2)
    fx = fn * nx + s * t0
    fy = fn * ny + s * t1
    fz = fn * nz + s * t2
    w[FC * LANES + l] = fx
    w[(FC + 1) * LANES + l] = fy
    w[(FC + 2) * LANES + l] = fz
    w[(FC + 3) * LANES + l] = fn
    return fx, fy, fz


@njit(**INLINE)
def _accelerate(n, model, shape, surf, w, l, v0, v1, v2):
    """Plate force on lane ``l`` and its joint accelerations ``qdd``; False if M is singular.

    ``qdd = M^-1 (tau - h + J^T f)`` by an L D L^T solve; a pivot below 1e-12
    of its diagonal entry (lost to rounding) means M is singular here, the test
    a Cholesky pivot's square would pass or fail. (For three joints the adjugate,
    one division instead of three in a chain, was 1.02x faster on the paper arm
    and moved the Bees search of docs/reproduction.md onto another path by its
    rounding: taken back.)
    """
    lay = layout(n)
    DYN, TAU, CH, QDD = lay.DYN, lay.TAU, lay.CH, lay.QDD
    _, J0, M0, H0, _, _ = dynamics_rows(n)
    fx, fy, fz = _contact(n, model, shape, surf, w, l, v0, v1, v2)
    ok = _ldlt_rows(n, w, l, DYN + M0, CH)
    for i in range(n):
        w[(QDD + i) * LANES + l] = (w[(TAU + i) * LANES + l] - w[(DYN + H0 + i) * LANES + l]) + (
            w[(DYN + J0 + i) * LANES + l] * fx + w[(DYN + J0 + n + i) * LANES + l] * fy
            + w[(DYN + J0 + 2 * n + i) * LANES + l] * fz
        )  # fmt: skip
    _ldlt_solve_rows(n, w, l, CH, QDD)
    return ok


# -- chosen by the kernel's compile-time key ----------------------------------
# Numba types every branch of a function before the optimiser folds the ones a
# constant rules out, and typing the branches not taken (the other laws in the
# impedance kernel, a second contact for a force sensor nobody reads) tripled
# the first compile. Each is therefore an ``@overload`` chosen by the literal
# type of its key, so a kernel types only its own code (docs/performance.md).
# Not the dynamics: the generic path ran 1.5x slower when inlined as an
# overload (measured on the PUMA 560), and once Numba's inliner copies one
# scope per IR (numba_setup) typing it in the closed-form kernel costs little.


def _read_force(reads_force, n, model, shape, surf, w, l, v0, v1, v2, late, noise):
    """The force sensor's reading of lane ``l`` into rows ``MF`` when the law reads one."""
    raise NotImplementedError("compiled code only (imptune.sim.kernel)")


@overload(_read_force, prefer_literal=True, jit_options=JIT, inline="always")
def _read_force_if_read(reads_force, n, model, shape, surf, w, l, v0, v1, v2, late, noise):
    if not isinstance(reads_force, types.BooleanLiteral):
        return None
    if not reads_force.literal_value:

        def unread(reads_force, n, model, shape, surf, w, l, v0, v1, v2, late, noise):
            return None

        return unread

    def read(reads_force, n, model, shape, surf, w, l, v0, v1, v2, late, noise):
        FC = layout(n).FC
        MF, DF = sensor_rows(n)[2], sensor_rows(n)[5]
        # the force sensor samples with the encoders: the contact at this state
        _contact(n, model, shape, surf, w, l, v0, v1, v2)
        for r in range(3):
            now = w[(FC + r) * LANES + l]
            w[(MF + r) * LANES + l] = pick(late, w[(DF + r) * LANES + l], now) + noise[r]

    return read


def _law_inputs(law, controller, s, dt):
    """What law ``law``'s step reads of the plan at step ``s`` (its module's ``step_inputs``)."""
    raise NotImplementedError("compiled code only (imptune.sim.kernel)")


@overload(_law_inputs, prefer_literal=True, jit_options=JIT, inline="always")
def _law_inputs_of(law, controller, s, dt):
    if not isinstance(law, types.IntegerLiteral):
        return None
    step_inputs = C.BY_ID[law.literal_value].module.step_inputs

    def inputs(law, controller, s, dt):
        return step_inputs(controller, s, dt)

    return inputs


def _law_control(law, g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
    """Law ``law``'s step for lane ``l`` (its module's ``control``): its state, reference
    error and force stored in ``w`` at ``rows``; the force returned."""
    raise NotImplementedError("compiled code only (imptune.sim.kernel)")


@overload(_law_control, prefer_literal=True, jit_options=JIT, inline="always")
def _law_control_of(law, g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m,
                    inputs):  # fmt: skip
    if not isinstance(law, types.IntegerLiteral):
        return None
    control = C.BY_ID[law.literal_value].module.control

    def step(law, g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
        return control(g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs)

    return step


def _integral_row(law, reference_error, path_error):
    """The row the integral integrates: law ``law``'s reference error or the task path's."""
    raise NotImplementedError("compiled code only (imptune.sim.kernel)")


@overload(_integral_row, prefer_literal=True, jit_options=JIT, inline="always")
def _integral_row_of(law, reference_error, path_error):
    if not isinstance(law, types.IntegerLiteral):
        return None
    if C.BY_ID[law.literal_value].integrates_reference_error:

        def reference(law, reference_error, path_error):
            return reference_error

        return reference

    def path(law, reference_error, path_error):
        return path_error

    return path


def _generic_dynamics(dynamics, posture_rows, plan, n, control, s, w, G):
    """The generic path's ``p, J, M, h, g`` and posture torques on every lane; nothing on the
    closed form's. ``posture_rows`` (3 or 6, 0 for none) is the projector's row count."""
    raise NotImplementedError("compiled code only (imptune.sim.kernel)")


@overload(_generic_dynamics, prefer_literal=True, jit_options=JIT, inline="always")
def _generic_dynamics_of_kind(dynamics, posture_rows, plan, n, control, s, w, G):
    # by type: the closed-form kernel never types the chain's dynamics and the
    # projector (typed in a folded branch, they doubled its first compile, measured),
    # and a generic kernel types the projector only for the row count it uses
    if not isinstance(dynamics, types.IntegerLiteral):
        return None
    if not isinstance(posture_rows, types.IntegerLiteral):
        return None
    if dynamics.literal_value != GENERIC:

        def none(dynamics, posture_rows, plan, n, control, s, w, G):
            return None

        return none
    m = posture_rows.literal_value
    if m == 0:  # no posture control, or no null space (m >= n): rows N stay zero

        def without_projector(dynamics, posture_rows, plan, n, control, s, w, G):
            lay = layout(n)
            Y, YD, DYN = lay.Y, lay.YD, lay.DYN
            _, J0, M0, H0, G0, _ = dynamics_rows(n)
            LD.dynamics(plan.robot, n, w, G, Y, YD, DYN, J0, M0, H0, G0)
            ct = plan.controller
            if control and (ct.orientation | ct.joint_limits):
                _pose_torques(False, plan, n, s, w, G)

        return without_projector

    def generic(dynamics, posture_rows, plan, n, control, s, w, G):
        lay = layout(n)
        Y, YD, DYN = lay.Y, lay.YD, lay.DYN
        _, J0, M0, H0, G0, _ = dynamics_rows(n)
        LD.dynamics(plan.robot, n, w, G, Y, YD, DYN, J0, M0, H0, G0)
        ct = plan.controller
        # the posture torque (rows N, zero when posture control is off), then the
        # orientation and joint-limit torques added to it
        if control:
            for l in range(LANES):
                _posture_projector(m, n, plan, s, w, l, G)
        if control and (ct.orientation | ct.joint_limits):
            _pose_torques(True, plan, n, s, w, G)

    return generic


@njit(**INLINE)
def _stage(kind, model, shape, n, reads_force, law, pattern, dynamics, posture_rows, control,
           plan, w, gains, Kc, step):  # fmt: skip
    """One evaluation of the closed loop on every lane at the stage state ``y, yd``.

    With ``control`` (stage 0) the sensor reads (:class:`SensorData`; the
    delayed true values are in rows ``DP, DV, DF``), the controller acts
    (eqs. 12, 15, 16) on what it read and eq. 17's step ``step`` is added to
    live lanes; later RK4 stages only refine the physics under the held
    torque. Writes ``qdd`` and ``ok``.
    """
    task, surface, obj = plan.task, plan.surface, plan.objective
    lay = layout(n)
    Y, YD, DYN, VEL, FC, DX, OBJ, OK_, ALIVE = (
        lay.Y, lay.YD, lay.DYN, lay.VEL, lay.FC, lay.DX, lay.OBJ, lay.OK_, lay.ALIVE
    )  # fmt: skip
    J0 = dynamics_rows(n)[1]
    MP, MV, _, DP, DV, _ = sensor_rows(n)
    s = step
    sensor = plan.sensor
    # the first reading stands in for the ones before it
    late_pose = (sensor.pose_delay > 0) & (s > 0)
    late_force = (sensor.force_delay > 0) & (s > 0)
    if sensor.noisy:
        z = sensor.noise
        ep = (z[s, 0], z[s, 1], z[s, 2])
        ev = (z[s, 3], z[s, 4], z[s, 5])
        ef = (z[s, 6], z[s, 7], z[s, 8])
    else:
        ep = (0.0, 0.0, 0.0)
        ev = (0.0, 0.0, 0.0)
        ef = (0.0, 0.0, 0.0)
    # the planned surface's normal at the desired point: the virtual trajectory aims along it
    normal = (task.n_d[s, 0], task.n_d[s, 1], task.n_d[s, 2])
    geometry = (
        surface.normal[0], surface.normal[1], surface.normal[2], surface.offset,
        surface.center[0], surface.center[1], surface.center[2],
        surface.axis[0], surface.axis[1], surface.axis[2], surface.radius,
        surface.grid[0], surface.grid[1], surface.grid[2], surface.grid[3], surface.grid[4],
    )  # fmt: skip
    surf = (geometry, surface.heights, surface.stiffness, surface.damping, surface.exponent,
            surface.friction, surface.friction_speed)  # fmt: skip
    xd = (task.x_d[s, 0], task.x_d[s, 1], task.x_d[s, 2])
    vd = (task.xd_d[s, 0], task.xd_d[s, 1], task.xd_d[s, 2])
    ff = (task.f_ff[s, 0], task.f_ff[s, 1], task.f_ff[s, 2])
    defl, force = task.vt_deflection[s], task.vt_force[s]
    wp, wf, fd = obj.w_pos[s], obj.w_force[s], task.f_des[s]
    mode = plan.controller.feedforward
    tau_d, qdd_d, limit = task.tau_d[s], task.qdd_d[s], plan.controller.torque_limit
    # the generic path's area of the workspace starts after the rest; its rows N hold the
    # posture, orientation and joint-limit torques (zero when all are off)
    G = layout(n).SIZE // LANES
    null = G + LD.generic_rows(n)[10]
    # what the law's step reads of the plan at this step, and where its state and integral sit
    law_inputs = _law_inputs(law, plan.controller, s, plan.run.dt)
    step_rows = (layout(n).E, layout(n).FI, layout(n).INTEG, law_rows(n))  # the law's rows
    MF = sensor_rows(n)[2]
    vt = (defl, force)
    with_null = kind == GENERIC
    if kind == GENERIC:
        _generic_dynamics(dynamics, posture_rows, plan, n, control, s, w, G)
    for l in range(LANES):
        if kind == CLOSED_FORM:
            _dynamics_closed_form(pattern, Kc, w, DYN, Y, YD, l)
        v0 = 0.0
        v1 = 0.0
        v2 = 0.0
        for i in range(n):
            z = w[(YD + i) * LANES + l]
            v0 += w[(DYN + J0 + i) * LANES + l] * z
            v1 += w[(DYN + J0 + n + i) * LANES + l] * z
            v2 += w[(DYN + J0 + 2 * n + i) * LANES + l] * z
        w[VEL * LANES + l] = v0
        w[(VEL + 1) * LANES + l] = v1
        w[(VEL + 2) * LANES + l] = v2
    # the sensor and the controller in a lane loop of their own, under a branch outside
    # it: inside, their loads sit under a condition and need masked loads or gathers,
    # which LLVM's cost model for most AVX2 CPUs (Zen, Haswell) rejects, and the whole
    # loop then stays scalar (docs/performance.md, "AVX2")
    if control:
        # what the sensor reads: the true value now or ``delay`` steps ago, plus noise
        for l in range(LANES):
            w[MP * LANES + l] = pick(late_pose, w[DP * LANES + l], w[DYN * LANES + l]) + ep[0]
            w[(MP + 1) * LANES + l] = pick(late_pose, w[(DP + 1) * LANES + l],
                                           w[(DYN + 1) * LANES + l]) + ep[1]  # fmt: skip
            w[(MP + 2) * LANES + l] = pick(late_pose, w[(DP + 2) * LANES + l],
                                           w[(DYN + 2) * LANES + l]) + ep[2]  # fmt: skip
            w[MV * LANES + l] = pick(late_pose, w[DV * LANES + l], w[VEL * LANES + l]) + ev[0]
            w[(MV + 1) * LANES + l] = pick(late_pose, w[(DV + 1) * LANES + l],
                                           w[(VEL + 1) * LANES + l]) + ev[1]  # fmt: skip
            w[(MV + 2) * LANES + l] = pick(late_pose, w[(DV + 2) * LANES + l],
                                           w[(VEL + 2) * LANES + l]) + ev[2]  # fmt: skip
        for l in range(LANES):
            v0 = w[VEL * LANES + l]
            v1 = w[(VEL + 1) * LANES + l]
            v2 = w[(VEL + 2) * LANES + l]
            m0 = w[MP * LANES + l]
            m1 = w[(MP + 1) * LANES + l]
            m2 = w[(MP + 2) * LANES + l]
            u0 = w[MV * LANES + l]
            u1 = w[(MV + 1) * LANES + l]
            u2 = w[(MV + 2) * LANES + l]
            # the overloads sit in branches that fold: a call through one costs the
            # generic path 7 % even where it does nothing (measured on the PUMA 560)
            f_m = 0.0
            if as_constant(reads_force):
                _read_force(reads_force, n, model, shape, surf, w, l, v0, v1, v2, late_force, ef)
                # the measured contact force along the planned normal
                f_m = (w[MF * LANES + l] * normal[0] + w[(MF + 1) * LANES + l] * normal[1]
                       + w[(MF + 2) * LANES + l] * normal[2])  # fmt: skip
            # the law's step stores its state, reference error and force in the rows
            f = _law_control(law, gains, w, LANES, l, step_rows, xd, vd, ff, vt, normal, fd,
                             (m0, m1, m2), (u0, u1, u2), f_m, law_inputs)  # fmt: skip
            _torque(n, mode, w, l, f[0], f[1], f[2], tau_d, qdd_d, limit, null, with_null)
    # a loop of its own for the physics: one loop holding the whole step is more than the
    # compiler's vectoriser accepts. The controller's stage starts every lane ok
    for l in range(LANES):
        v0 = w[VEL * LANES + l]
        v1 = w[(VEL + 1) * LANES + l]
        v2 = w[(VEL + 2) * LANES + l]
        good = _accelerate(n, model, shape, surf, w, l, v0, v1, v2)
        was = w[OK_ * LANES + l]
        was = 1.0 if control else was
        w[OK_ * LANES + l] = was if good else 0.0
    if control:
        for l in range(LANES):
            # the integral acts on the measured error, eq. 17 on the true one
            w[DX * LANES + l] = xd[0] - w[MP * LANES + l]
            w[(DX + 1) * LANES + l] = xd[1] - w[(MP + 1) * LANES + l]
            w[(DX + 2) * LANES + l] = xd[2] - w[(MP + 2) * LANES + l]
            d0 = xd[0] - w[DYN * LANES + l]
            d1 = xd[1] - w[(DYN + 1) * LANES + l]
            d2 = xd[2] - w[(DYN + 2) * LANES + l]
            ferr = w[(FC + 3) * LANES + l] - fd
            term = wp * (d0 * d0 + d1 * d1 + d2 * d2) + wf * (ferr * ferr)
            live = (w[ALIVE * LANES + l] > 0.0) & (w[OK_ * LANES + l] > 0.0)
            w[OBJ * LANES + l] += term if live else 0.0


@njit(**INLINE)
def _stage_state(n, w, a, KQ, KV):
    """A stage's state ``y = q + a kq, yd = qd + a kv`` from the slopes in rows ``KQ, KV``
    (compile-time offsets at each call)."""
    Q, QD, Y, YD = layout(n).Q, layout(n).QD, layout(n).Y, layout(n).YD
    for i in range(n):
        for l in range(LANES):
            w[(Y + i) * LANES + l] = w[(Q + i) * LANES + l] + a * w[(KQ + i) * LANES + l]
            w[(YD + i) * LANES + l] = w[(QD + i) * LANES + l] + a * w[(KV + i) * LANES + l]


@njit(**INLINE)
def _keep_slopes(n, w, KQ, KV):
    """The stage's slopes ``yd, qdd`` into rows ``KQ, KV`` (compile-time offsets)."""
    YD, QDD = layout(n).YD, layout(n).QDD
    for i in range(n):
        for l in range(LANES):
            w[(KQ + i) * LANES + l] = w[(YD + i) * LANES + l]
            w[(KV + i) * LANES + l] = w[(QDD + i) * LANES + l]


@njit(**INLINE)
def _coefficients(K):
    """The closed form's ``CF.N_CONSTANTS`` coefficients as a tuple (zeros for a plan
    without a closed form, whose array is empty)."""
    source = K if K.shape[0] >= CF.N_CONSTANTS else np.zeros(CF.N_CONSTANTS)
    return to_fixed_tuple(source, 115)  # a literal length; CF.N_CONSTANTS, checked below


assert CF.N_CONSTANTS == 115, "_coefficients' tuple length must be CF.N_CONSTANTS"


@njit(**INLINE)
def _lockstep(kind, model, shape, n, reads_force, law, pattern, posture_rows, plan, gains,
              active, record, rec, objective, status, steps):  # fmt: skip
    """Advance every lane of ``gains`` (9 LANES, gain-major) through the whole task.

    ``kind`` (CLOSED_FORM or GENERIC), the contact ``model`` and the surface
    ``shape`` are compile-time constants (``literally``), so each
    specialisation compiles only its own dynamics, contact law and surface,
    and the loop over lanes, which holds the
    whole step, compiles to SIMD code on the closed-form path with a
    Kelvin-Voigt plate (Hunt-Crossley's power is a libm call, which keeps its
    loop scalar). See :func:`run_block`.

    Inlined into the entry point, as ``_stage`` is here. Compiled as a
    function of its own it halved the first compile (30 s -> 16 s: Numba
    inlines by copying IR, and the closed form was copied at each level), but
    then a process that compiled the kernel and one that loaded it from the
    cache got results 1e-13 apart (measured; docs/performance.md), and a
    seeded run must give the same numbers in every process.
    """
    # constants from here on: branches on them fold, joint loops unroll
    # (``reads_force`` and ``law`` stay literal: the code they choose is picked
    # by their type, see _read_force and _law_control)
    dynamics = kind  # literal still: picks the generic path's code by type (_generic_dynamics)
    kind, model, shape, n = (
        as_constant(kind),
        as_constant(model),
        as_constant(shape),
        as_constant(n),
    )
    task, run = plan.task, plan.run
    S = task.x_d.shape[0]
    dt = run.dt
    # the closed form's coefficients as values, not loads: read from the plan's array in
    # the step they were reloaded and spilled every step (the compiler cannot tell that
    # the workspace's stores leave them alone), 4 % of the paper arm's step
    Kc = _coefficients(plan.closed_form)
    lay = layout(n)
    Q, QD, DYN, E, FI, FC, TAU = lay.Q, lay.QD, lay.DYN, lay.E, lay.FI, lay.FC, lay.TAU
    KQ, KV, DX, INTEG, OBJ = lay.KQ, lay.KV, lay.DX, lay.INTEG, lay.OBJ
    OK_, ALIVE, SIZE = lay.OK_, lay.ALIVE, lay.SIZE
    # the generic path's rows after the rest (imptune.robot.lane_dynamics.generic_rows)
    w = np.zeros(SIZE + (LD.generic_rows(n)[12] * LANES if kind == GENERIC else 0))
    for i in range(n):
        for l in range(LANES):
            w[(Q + i) * LANES + l] = run.q0[i]
            w[(QD + i) * LANES + l] = run.qd0[i]
    n_stages = 1 if run.integrator == SEMI_IMPLICIT_EULER else 4
    # the sensor's history of true end points, velocities and forces: slot s % H
    # holds step s's, 9 rows of LANES each
    MP, _, MF, DP, _, _ = sensor_rows(n)
    VEL = layout(n).VEL
    pose_delay, force_delay = plan.sensor.pose_delay, plan.sensor.force_delay
    delayed = max(pose_delay, force_delay) > 0
    H = max(pose_delay, force_delay) + 1
    history = np.zeros(H * 9 * LANES if delayed else 0)
    # the integral's error: the task path's, force tracking's the reference's
    ERR = _integral_row(law, E, DX)
    n_alive = 0
    for l in range(LANES):
        w[ALIVE * LANES + l] = 1.0 if active[l] else 0.0
        status[l] = OK
        steps[l] = 0
        n_alive += 1 if active[l] else 0
    for s in range(S):
        if n_alive == 0:
            break
        # one stage for semi-implicit Euler, four for RK4; stage 0 is the sampled
        # controller's step (its torque is held over the whole step)
        if delayed and s > 0:
            # the readings of ``delay`` steps ago (the first reading before that);
            # a loop of its own: its run-time offsets would keep the lane loops scalar
            rp = max(s - pose_delay, 0) % H
            rf = max(s - force_delay, 0) % H
            for r in range(3):
                for l in range(LANES):
                    w[(DP + r) * LANES + l] = history[(rp * 9 + r) * LANES + l]
                    w[(DP + 3 + r) * LANES + l] = history[(rp * 9 + 3 + r) * LANES + l]
                    w[(DP + 6 + r) * LANES + l] = history[(rf * 9 + 6 + r) * LANES + l]
        for stage in range(n_stages):
            a = 0.0 if stage == 0 else (0.5 * dt if stage < 3 else dt)
            # a branch per stage, each loop on rows at fixed offsets: rows chosen by the
            # stage number (a run-time value) keep the loops scalar
            if stage <= 1:
                _stage_state(n, w, a, KQ, KV)
            elif stage == 2:
                _stage_state(n, w, a, KQ + n, KV + n)
            else:
                _stage_state(n, w, a, KQ + 2 * n, KV + 2 * n)
            _stage(kind, model, shape, n, reads_force, law, pattern, dynamics, posture_rows,
                   stage == 0, plan, w, gains, Kc, s)  # fmt: skip
            if stage == 0 and delayed:
                ws = s % H
                for r in range(3):
                    for l in range(LANES):
                        history[(ws * 9 + r) * LANES + l] = w[(DYN + r) * LANES + l]
                        history[(ws * 9 + 3 + r) * LANES + l] = w[(VEL + r) * LANES + l]
                        history[(ws * 9 + 6 + r) * LANES + l] = w[(FC + r) * LANES + l]
            if stage == 0:
                _keep_slopes(n, w, KQ, KV)
            elif stage == 1:
                _keep_slopes(n, w, KQ + n, KV + n)
            elif stage == 2:
                _keep_slopes(n, w, KQ + 2 * n, KV + 2 * n)
            else:
                _keep_slopes(n, w, KQ + 3 * n, KV + 3 * n)
            if stage == 0 and record and w[ALIVE * LANES] > 0.0 and w[OK_ * LANES] > 0.0:
                for i in range(n):
                    rec.q[s, i] = w[(Q + i) * LANES]
                    rec.qd[s, i] = w[(QD + i) * LANES]
                    rec.tau[s, i] = w[(TAU + i) * LANES]
                for r in range(3):
                    rec.x[s, r] = w[(DYN + r) * LANES]
                    rec.xr[s, r] = w[(E + r) * LANES] + w[(MP + r) * LANES]
                    rec.x_measured[s, r] = w[(MP + r) * LANES]
                    rec.f_measured[s, r] = w[(MF + r) * LANES]
                    rec.f_contact[s, r] = w[(FC + r) * LANES]
                    rec.f_int[s, r] = w[(FI + r) * LANES]
                rec.f_normal[s] = w[(FC + 3) * LANES]
        # the step's integration and divergence checks, as selects on floats so that the
        # lane loop vectorises (written with branches it ran scalar: a fifth of the paper
        # arm's step, measured with perf); the end codes go to a row of their own
        CODE = end_code_row(n)
        rk4 = n_stages != 1
        n_ended = 0
        for l in range(LANES):
            code = 0.0
            for i in range(n):
                qi, vi = Q + i, QD + i
                v_euler = w[vi * LANES + l] + dt * w[(KV + i) * LANES + l]
                q_euler = w[qi * LANES + l] + dt * v_euler
                q_rk4 = w[qi * LANES + l] + dt / 6.0 * (
                    w[(KQ + i) * LANES + l] + 2.0 * w[(KQ + n + i) * LANES + l]
                    + 2.0 * w[(KQ + 2 * n + i) * LANES + l] + w[(KQ + 3 * n + i) * LANES + l]
                )  # fmt: skip
                v_rk4 = w[vi * LANES + l] + dt / 6.0 * (
                    w[(KV + i) * LANES + l] + 2.0 * w[(KV + n + i) * LANES + l]
                    + 2.0 * w[(KV + 2 * n + i) * LANES + l] + w[(KV + 3 * n + i) * LANES + l]
                )  # fmt: skip
                x = pick(rk4, q_rk4, q_euler)
                xv = pick(rk4, v_rk4, v_euler)
                w[qi * LANES + l] = x
                w[vi * LANES + l] = xv
                # an angle past the vectorised sine's range counts as diverged
                finite = (x - x == 0.0) & (xv - xv == 0.0) & (abs(x) < SINCOS_LIMIT)
                c = float(TOO_FAST) if abs(xv) > run.max_speed else float(OK)
                c = c if finite else float(NON_FINITE)
                code = c if c > code else code
            # the integral acts on the task-path error (== e without a virtual trajectory);
            # force tracking's on the reference error (imptune.controllers.force_tracking)
            for r in range(3):
                w[(INTEG + r) * LANES + l] += dt * w[(ERR + r) * LANES + l]
            code = code if w[OK_ * LANES + l] > 0.0 else float(SINGULAR)
            w[CODE * LANES + l] = code
            n_ended += 1 if (w[ALIVE * LANES + l] > 0.0) & (code != float(OK)) else 0
        ended = n_ended > 0
        if ended:
            for l in range(LANES):
                if w[ALIVE * LANES + l] > 0.0:
                    status[l] = int(w[CODE * LANES + l])
        # lanes that ended this step: singular (step not completed), non-finite, too fast
        if ended:
            for l in range(LANES):
                if w[ALIVE * LANES + l] == 0.0 or status[l] == OK:
                    continue
                steps[l] = s if status[l] == SINGULAR else s + 1
                w[ALIVE * LANES + l] = 0.0
                n_alive -= 1
                for i in range(n):  # park the lane on a harmless state
                    w[(Q + i) * LANES + l] = run.q0[i]
                    w[(QD + i) * LANES + l] = run.qd0[i]
                for r in range(C.STATE_ROWS):
                    w[(law_rows(n) + r) * LANES + l] = 0.0
    for l in range(LANES):
        objective[l] = w[OBJ * LANES + l]
        if w[ALIVE * LANES + l] > 0.0:
            steps[l] = S
        if status[l] != OK or not math.isfinite(objective[l]):
            if status[l] == OK:
                status[l] = NON_FINITE
            # diverging later is better than diverging sooner, and both worse than any run
            objective[l] = run.penalty * (2.0 - steps[l] / S)


# the one entry point: each (dynamics, contact model, surface shape) it is called
# with compiles (and is cached) on first use, and only that one
@njit(**JIT)
def _block(kind, model, shape, n, reads_force, law, pattern, posture_rows, plan, gains, active,
           record, rec, objective, status, steps):  # fmt: skip
    # the joint count ``n`` is a constant too: the joint loops unroll, and only
    # then does the lane loop vectorise; ``law`` (imptune.controllers' id) compiles that
    # control law's step alone; ``pattern`` the
    # closed form for the robot's zero coefficients (imptune.robot.closed_form_pattern);
    # ``posture_rows`` the posture projector's row count (0, 3 or 6; see kernel_key)
    literally(kind)
    literally(model)
    literally(shape)
    literally(law)
    literally(n)
    literally(reads_force)
    literally(pattern)
    literally(posture_rows)
    _lockstep(kind, model, shape, n, reads_force, law, pattern, posture_rows, plan, gains,
              active, record, rec, objective, status, steps)  # fmt: skip


#: the compiled specialisation of ``_block`` for each :func:`kernel_key` and argument types
_SPECIALISED: dict[tuple, object] = {}


def _call_block(key: tuple[int, int, int, int, bool, int, str, int], args: tuple) -> None:
    """``_block(*key, *args)`` without Numba's literal dispatch after the first call.

    A call whose arguments must be literal goes through the dispatcher's slow
    path every time (about 6 ms here, a fifth of a block's run); once the
    specialisation exists, its machine code is called directly. The cache is
    keyed on the argument types too: machine code compiled for one array
    layout must not be handed another (a strided plan gets its own).
    """
    layout_key = (key, _layouts(args))
    direct = _SPECIALISED.get(layout_key)
    if direct is not None:
        direct(*key, *args)
        return
    # measured (docs/performance.md): the paper's kernel 35-40 s of CPU (the path planner's
    # 5 s more, announced on its own), another law or surface on it 35-45 s, a general
    # chain's 60-95 s (its dynamics and projector are unrolled for its joints)
    if key[0] != CLOSED_FORM:
        estimate = 90.0
    elif key[5] != IMPEDANCE or key[2] != laws.PLANE:  # another law, or surface shape
        estimate = 40.0
    else:
        estimate = 35.0
    # compiled (or loaded from the cache) for the literal signature itself: a call
    # through the dispatcher would first try, and fail, to compile it non-literal
    signature = tuple(types.literal(v) for v in key) + tuple(typeof(a) for a in args)
    with compiling(_block, "the simulation kernel", estimate, signature):
        _block.compile(signature)
    direct = _SPECIALISED.setdefault(layout_key, _block.get_overload(signature))
    direct(*key, *args)


def _layouts(value: object) -> object:
    """What Numba's argument types depend on, cheaply (``typeof`` of a plan takes 0.3 ms)."""
    if isinstance(value, tuple):
        return tuple(_layouts(v) for v in value)
    if isinstance(value, np.ndarray):
        f = value.flags
        return (value.dtype.char, value.ndim, f.c_contiguous, f.f_contiguous, f.writeable)
    return type(value)


def kernel_key(plan: KernelPlan) -> tuple[int, int, int, int, bool, int, str, int]:
    """What a compiled kernel is specialised to: dynamics, contact model, surface shape, joint
    count, whether the law reads force, the control law, the closed form's zero pattern, and
    the posture projector's row count (3, or 6 with orientation impedance; 0 without posture
    control or without a null space, ``rows >= n``, where the posture torque is zero)."""
    law = int(plan.controller.law)
    closed_form = plan.dynamics == CLOSED_FORM
    if closed_form and plan.closed_form.shape != (CF.N_CONSTANTS,):
        raise ValueError(
            f"KernelPlan.closed_form: the closed-form dynamics need {CF.N_CONSTANTS} "
            f"coefficients (imptune.sim.plan.closed_form_constants), got shape "
            f"{plan.closed_form.shape}"
        )
    n = plan.run.q0.shape[0]
    ct = plan.controller
    rows = 6 if ct.orientation else 3
    posture_rows = rows if (not closed_form and ct.null_space and rows < n) else 0
    return (
        plan.dynamics,
        plan.surface.model,
        plan.surface.shape,
        plan.run.q0.shape[0],
        bool(plan.sensor.reads_force),
        law,
        CFP.zero_pattern(plan.closed_form) if closed_form else CFP.NO_ZEROS,
        posture_rows,
    )


def run_block(
    plan: KernelPlan, gains: np.ndarray, record: Recording | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run up to ``LANES`` rollouts of ``plan`` in lockstep.

    Parameters
    ----------
    plan : KernelPlan
    gains : (N, G) the control law's kernel rows (impedance: (N, 9) per-axis
        ``kx ky kz bx by bz ix iy iz``; :func:`imptune.sim.plan.gain_rows`), ``1 <= N <= LANES``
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
    G = gains.shape[1]
    block = np.zeros((G, LANES))
    block[:G, :N] = gains.T
    block[:G, N:] = gains[-1][:, None]  # idle lanes repeat a real row, masked out
    block = block.ravel()  # lanes are the contiguous axis: gain g of lane l at g * LANES + l
    active = np.zeros(LANES, dtype=np.bool_)
    active[:N] = True
    objective = np.zeros(LANES)
    status = np.zeros(LANES, dtype=np.int64)
    steps = np.zeros(LANES, dtype=np.int64)
    rec = record if record is not None else empty_recording(plan.run.q0.shape[0])
    args = (plan, block, active, record is not None, rec, objective, status, steps)
    _call_block(kernel_key(plan), args)
    return objective[:N], status[:N], steps[:N]


def rollout(
    plan: KernelPlan, gains: np.ndarray, record: bool = False, rec: Recording | None = None
) -> tuple[float, int, int]:
    """One rollout: ``(objective, status, steps)``; fills ``rec`` when ``record``."""
    obj, st, ns = run_block(plan, np.asarray(gains, dtype=float)[None, :], rec if record else None)
    return float(obj[0]), int(st[0]), int(ns[0])
