"""Compiled rigid-body kernels for serial chains of revolute joints (standard D-H).

Everything is expressed in the world frame, which keeps one pass of forward
kinematics reusable by the Jacobian, the mass matrix and the recursive
Newton-Euler algorithm within one simulation step.

Array conventions (the packed robot, see :class:`imptune.robot.model.RobotModel`):

- ``dh``      : (n, 6)    rows ``[a, alpha, d, theta_offset, cos(alpha), sin(alpha)]``
  [m, rad, m, rad, -, -] (``RobotModel.packed_dh``; the trigonometry of the
  constant twist is done once, not every step)
- ``base_R``  : (3, 3)    world rotation of frame 0
- ``base_p``  : (3,)      world position of frame 0 [m]
- ``mass``    : (n,)      [kg]
- ``com``     : (n, 3)    centre of mass of link i in frame i [m]
- ``inertia`` : (n, 3, 3) inertia of link i about its COM, in frame i [kg m^2]
- ``armature``: (n,)      reflected rotor inertia added to M's diagonal [kg m^2]
- ``gravity`` : (3,)      gravity acceleration in world [m/s^2]
- ``tool``    : (3,)      end point in frame n [m]

Work buffers (preallocated by the caller, never allocated in the hot loop):

- ``R`` : (n+1, 3, 3) world rotation of frames 0..n
- ``o`` : (n+1, 3)    world origin of frames 0..n; joint i turns about
  ``R[i-1][:, 2]`` through ``o[i-1]`` (1-based i)
- ``c`` : (n, 3)      world COM of each link
- ``Iw``: (n, 3, 3)   world inertia of each link about its COM
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from imptune.numba_setup import JIT

# cached (imptune.numba_setup): a second process loads the machine code in
# milliseconds instead of compiling again.
_JIT = {"cache": JIT["cache"], "nogil": True, "error_model": "numpy"}


@njit(**_JIT)
def forward_kinematics(dh, base_R, base_p, q, R, o):
    """Fill world rotations ``R`` and origins ``o`` of frames 0..n for joints ``q``."""
    n = dh.shape[0]
    for r in range(3):
        o[0, r] = base_p[r]
        for s in range(3):
            R[0, r, s] = base_R[r, s]
    for i in range(n):
        a = dh[i, 0]
        d = dh[i, 2]
        th = q[i] + dh[i, 3]
        ct = math.cos(th)
        st = math.sin(th)
        ca = dh[i, 4]
        sa = dh[i, 5]
        # local A_i = Rz(th) Tz(d) Tx(a) Rx(alpha) (paper eqs. 1-2)
        l00 = ct
        l01 = -st * ca
        l02 = st * sa
        l10 = st
        l11 = ct * ca
        l12 = -ct * sa
        l21 = sa
        l22 = ca
        px = a * ct
        py = a * st
        for r in range(3):
            r0 = R[i, r, 0]
            r1 = R[i, r, 1]
            r2 = R[i, r, 2]
            R[i + 1, r, 0] = r0 * l00 + r1 * l10
            R[i + 1, r, 1] = r0 * l01 + r1 * l11 + r2 * l21
            R[i + 1, r, 2] = r0 * l02 + r1 * l12 + r2 * l22
            o[i + 1, r] = o[i, r] + r0 * px + r1 * py + r2 * d


@njit(**_JIT)
def end_point(R, o, tool, p):
    """World end point ``p`` = origin of frame n plus the tool offset."""
    n = R.shape[0] - 1
    for r in range(3):
        p[r] = o[n, r] + R[n, r, 0] * tool[0] + R[n, r, 1] * tool[1] + R[n, r, 2] * tool[2]


@njit(**_JIT)
def point_jacobian(R, o, p, J):
    """Translational Jacobian ``J`` (3, n) of world point ``p`` carried by the last link."""
    n = R.shape[0] - 1
    for j in range(n):
        zx = R[j, 0, 2]
        zy = R[j, 1, 2]
        zz = R[j, 2, 2]
        dx = p[0] - o[j, 0]
        dy = p[1] - o[j, 1]
        dz = p[2] - o[j, 2]
        J[0, j] = zy * dz - zz * dy
        J[1, j] = zz * dx - zx * dz
        J[2, j] = zx * dy - zy * dx


@njit(**_JIT)
def link_inertias(R, o, com, inertia, c, Iw):
    """World COM ``c`` = o_i + R_i com_i and world inertia ``Iw`` = R_i I_i R_i^T."""
    n = R.shape[0] - 1
    for i in range(n):
        Ri = R[i + 1]
        for r in range(3):
            c[i, r] = o[i + 1, r] + (
                Ri[r, 0] * com[i, 0] + Ri[r, 1] * com[i, 1] + Ri[r, 2] * com[i, 2]
            )
        # Iw = R (I R^T): the columns of T = I R^T, then the symmetric product
        I = inertia[i]
        for s in range(3):
            t0 = I[0, 0] * Ri[s, 0] + I[0, 1] * Ri[s, 1] + I[0, 2] * Ri[s, 2]
            t1 = I[1, 0] * Ri[s, 0] + I[1, 1] * Ri[s, 1] + I[1, 2] * Ri[s, 2]
            t2 = I[2, 0] * Ri[s, 0] + I[2, 1] * Ri[s, 1] + I[2, 2] * Ri[s, 2]
            for r in range(s, 3):
                v = Ri[r, 0] * t0 + Ri[r, 1] * t1 + Ri[r, 2] * t2
                Iw[i, r, s] = v
                Iw[i, s, r] = v


@njit(**_JIT)
def kinematics_for_dynamics(dh, base_R, base_p, com, inertia, q, R, o, c, Iw):
    """Forward kinematics plus world COMs and inertias: all a dynamics pass needs."""
    forward_kinematics(dh, base_R, base_p, q, R, o)
    link_inertias(R, o, com, inertia, c, Iw)


@njit(**_JIT)
def rnea(R, o, c, Iw, mass, armature, gravity, qd, qdd, gravity_scale, tau, work):
    """Recursive Newton-Euler inverse dynamics in the world frame.

    ``tau = M(q) qdd + C(q, qd) qd + gravity_scale * g(q)``; kinematics must
    already be filled by :func:`kinematics_for_dynamics`. ``work`` is an
    (n, 12) buffer holding per-link [omega, alpha, a_c, a_origin].
    """
    n = mass.shape[0]
    # base: omega = alpha = 0, a_origin = -g (the usual way to add gravity)
    wx = 0.0
    wy = 0.0
    wz = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    lx = -gravity_scale * gravity[0]
    ly = -gravity_scale * gravity[1]
    lz = -gravity_scale * gravity[2]
    for i in range(n):
        zx = R[i, 0, 2]
        zy = R[i, 1, 2]
        zz = R[i, 2, 2]
        # alpha_i = alpha_{i-1} + z qdd + omega_{i-1} x (z qd)
        ux = zx * qd[i]
        uy = zy * qd[i]
        uz = zz * qd[i]
        ax = ax + zx * qdd[i] + (wy * uz - wz * uy)
        ay = ay + zy * qdd[i] + (wz * ux - wx * uz)
        az = az + zz * qdd[i] + (wx * uy - wy * ux)
        wx += ux
        wy += uy
        wz += uz
        # acceleration of the COM and of the next origin, both from o_{i-1}
        rx = c[i, 0] - o[i, 0]
        ry = c[i, 1] - o[i, 1]
        rz = c[i, 2] - o[i, 2]
        wrx = wy * rz - wz * ry
        wry = wz * rx - wx * rz
        wrz = wx * ry - wy * rx
        work[i, 6] = lx + (ay * rz - az * ry) + (wy * wrz - wz * wry)
        work[i, 7] = ly + (az * rx - ax * rz) + (wz * wrx - wx * wrz)
        work[i, 8] = lz + (ax * ry - ay * rx) + (wx * wry - wy * wrx)
        px = o[i + 1, 0] - o[i, 0]
        py = o[i + 1, 1] - o[i, 1]
        pz = o[i + 1, 2] - o[i, 2]
        wpx = wy * pz - wz * py
        wpy = wz * px - wx * pz
        wpz = wx * py - wy * px
        lx = lx + (ay * pz - az * py) + (wy * wpz - wz * wpy)
        ly = ly + (az * px - ax * pz) + (wz * wpx - wx * wpz)
        lz = lz + (ax * py - ay * px) + (wx * wpy - wy * wpx)
        work[i, 0] = wx
        work[i, 1] = wy
        work[i, 2] = wz
        work[i, 3] = ax
        work[i, 4] = ay
        work[i, 5] = az
    # backward pass: force f and moment m (about o_{i-1}) that link i-1 exerts on link i
    fx = 0.0
    fy = 0.0
    fz = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(n - 1, -1, -1):
        # moment of the child's force about o_{i-1}: shift from o_i
        px = o[i + 1, 0] - o[i, 0]
        py = o[i + 1, 1] - o[i, 1]
        pz = o[i + 1, 2] - o[i, 2]
        mx += py * fz - pz * fy
        my += pz * fx - px * fz
        mz += px * fy - py * fx
        m = mass[i]
        Fx = m * work[i, 6]
        Fy = m * work[i, 7]
        Fz = m * work[i, 8]
        wx = work[i, 0]
        wy = work[i, 1]
        wz = work[i, 2]
        ax = work[i, 3]
        ay = work[i, 4]
        az = work[i, 5]
        I = Iw[i]
        Iwx = I[0, 0] * wx + I[0, 1] * wy + I[0, 2] * wz
        Iwy = I[1, 0] * wx + I[1, 1] * wy + I[1, 2] * wz
        Iwz = I[2, 0] * wx + I[2, 1] * wy + I[2, 2] * wz
        Nx = I[0, 0] * ax + I[0, 1] * ay + I[0, 2] * az + (wy * Iwz - wz * Iwy)
        Ny = I[1, 0] * ax + I[1, 1] * ay + I[1, 2] * az + (wz * Iwx - wx * Iwz)
        Nz = I[2, 0] * ax + I[2, 1] * ay + I[2, 2] * az + (wx * Iwy - wy * Iwx)
        rx = c[i, 0] - o[i, 0]
        ry = c[i, 1] - o[i, 1]
        rz = c[i, 2] - o[i, 2]
        mx += Nx + (ry * Fz - rz * Fy)
        my += Ny + (rz * Fx - rx * Fz)
        mz += Nz + (rx * Fy - ry * Fx)
        fx += Fx
        fy += Fy
        fz += Fz
        tau[i] = R[i, 0, 2] * mx + R[i, 1, 2] * my + R[i, 2, 2] * mz + armature[i] * qdd[i]


@njit(**_JIT)
def mass_matrix(R, o, c, Iw, mass, armature, M):
    """Joint-space mass matrix from the link Jacobians.

    ``M = sum_i m_i Jv_i^T Jv_i + Jw_i^T Iw_i Jw_i + diag(armature)``, with
    ``Jv_i[:, j] = z_j x (c_i - o_j)`` and ``Jw_i[:, j] = z_j`` for ``j <= i``.
    """
    n = mass.shape[0]
    for j in range(n):
        for k in range(n):
            M[j, k] = 0.0
    for i in range(n):
        m = mass[i]
        I = Iw[i]
        for j in range(i + 1):
            zjx = R[j, 0, 2]
            zjy = R[j, 1, 2]
            zjz = R[j, 2, 2]
            djx = c[i, 0] - o[j, 0]
            djy = c[i, 1] - o[j, 1]
            djz = c[i, 2] - o[j, 2]
            vjx = zjy * djz - zjz * djy
            vjy = zjz * djx - zjx * djz
            vjz = zjx * djy - zjy * djx
            Izx = I[0, 0] * zjx + I[0, 1] * zjy + I[0, 2] * zjz
            Izy = I[1, 0] * zjx + I[1, 1] * zjy + I[1, 2] * zjz
            Izz = I[2, 0] * zjx + I[2, 1] * zjy + I[2, 2] * zjz
            for k in range(j + 1):
                zkx = R[k, 0, 2]
                zky = R[k, 1, 2]
                zkz = R[k, 2, 2]
                dkx = c[i, 0] - o[k, 0]
                dky = c[i, 1] - o[k, 1]
                dkz = c[i, 2] - o[k, 2]
                vkx = zky * dkz - zkz * dky
                vky = zkz * dkx - zkx * dkz
                vkz = zkx * dky - zky * dkx
                M[j, k] += m * (vjx * vkx + vjy * vky + vjz * vkz) + (
                    Izx * zkx + Izy * zky + Izz * zkz
                )
    for j in range(n):
        M[j, j] += armature[j]
        for k in range(j):
            M[k, j] = M[j, k]


@njit(**_JIT)
def cholesky_solve(M, b, L, x):
    """Solve ``M x = b`` for symmetric positive definite ``M``.

    Returns False (leaving ``x`` undefined) when ``M`` is not positive definite,
    so a simulation can report divergence instead of producing garbage.
    """
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        # relative test: a pivot lost to rounding means M is singular here
        if not s > 1e-12 * M[j, j]:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return True


@njit(**_JIT)
def end_point_bias_acceleration(R, o, p, qd, out):
    """End-point acceleration at zero joint acceleration, ``Jdot(q, qd) qd``.

    Used to turn a Cartesian acceleration into joint accelerations along a
    planned path: ``qdd = J^+ (xdd - Jdot qd)``.
    """
    n = qd.shape[0]
    wx = 0.0
    wy = 0.0
    wz = 0.0
    ax = 0.0
    ay = 0.0
    az = 0.0
    lx = 0.0
    ly = 0.0
    lz = 0.0
    for i in range(n):
        zx = R[i, 0, 2] * qd[i]
        zy = R[i, 1, 2] * qd[i]
        zz = R[i, 2, 2] * qd[i]
        ax += wy * zz - wz * zy
        ay += wz * zx - wx * zz
        az += wx * zy - wy * zx
        wx += zx
        wy += zy
        wz += zz
        if i < n - 1:
            px = o[i + 1, 0] - o[i, 0]
            py = o[i + 1, 1] - o[i, 1]
            pz = o[i + 1, 2] - o[i, 2]
        else:
            px = p[0] - o[i, 0]
            py = p[1] - o[i, 1]
            pz = p[2] - o[i, 2]
        wpx = wy * pz - wz * py
        wpy = wz * px - wx * pz
        wpz = wx * py - wy * px
        lx += (ay * pz - az * py) + (wy * wpz - wz * wpy)
        ly += (az * px - ax * pz) + (wz * wpx - wx * wpz)
        lz += (ax * py - ay * px) + (wx * wpy - wy * wpx)
    out[0] = lx
    out[1] = ly
    out[2] = lz


class Workspace:
    """Preallocated buffers for one robot of ``n`` joints (one per thread)."""

    __slots__ = ("Iw", "L", "M", "R", "c", "o", "rnea_work")

    def __init__(self, n: int) -> None:
        self.R = np.zeros((n + 1, 3, 3))
        self.o = np.zeros((n + 1, 3))
        self.c = np.zeros((n, 3))
        self.Iw = np.zeros((n, 3, 3))
        self.M = np.zeros((n, n))
        self.L = np.zeros((n, n))
        self.rnea_work = np.zeros((n, 12))
