"""Readable reference dynamics: the paper's Lagrange-Euler trace formulation.

This follows paper eqs. 4-8 (and Fu, Gonzalez and Lee, ch. 3) with 4x4
homogeneous matrices. It is slow on purpose and exists to be read and to
check the compiled kernels. One correction to the paper: eq. 6 lost its
trailing factor; the derivative of ``0A_i`` with respect to joint ``j`` is
``U_ij = 0A_{j-1} Q {j-1}A_i`` for ``j <= i`` (0 otherwise).

Writing ``D_j = 0A_{j-1} Q (0A_{j-1})^-1`` gives ``U_ij = D_j 0A_i`` and the
second derivative ``U_ijk = D_min(j,k) D_max(j,k) 0A_i``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.robot.chain import PRISMATIC, joint_motion, placement
from imptune.robot.model import RobotModel

FloatArray = NDArray[np.float64]

#: Paper eq. 7: derivative generator of a revolute joint about its z-axis.
Q = np.array(
    [[0.0, -1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
)


def dh_transform(a: float, alpha: float, d: float, theta: float) -> FloatArray:
    """Paper eq. 2: ``{i-1}A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -ca * st, sa * st, a * ct],
            [st, ca * ct, -sa * ct, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def world_transforms(model: RobotModel, q: ArrayLike) -> FloatArray:
    """``0A_i`` for i = 0..n (frame 0 is the base), shape (n+1, 4, 4).

    A D-H model multiplies eq. 2's matrices; any other chain
    ``F_{i+1} = F_i M_i(q_i + offset_i) P_i`` (:mod:`imptune.robot.chain`).
    """
    q = np.asarray(q, dtype=float)
    T = [model.base.copy()]
    if model.dh is not None:
        for (a, alpha, d, off), qi in zip(model.dh, q, strict=True):
            T.append(T[-1] @ dh_transform(a, alpha, d, qi + off))
        return np.array(T)
    ch = model.chain
    for i, qi in enumerate(q):
        motion = joint_motion(int(ch.kind[i]), ch.axis[i], qi + ch.offset[i])
        T.append(T[-1] @ motion @ placement(ch, i))
    return np.array(T)


def joint_generator(model: RobotModel, j: int) -> FloatArray:
    """Derivative generator of joint ``j`` in its own frame (eq. 7's ``Q`` for z-revolute)."""
    ch = model.chain
    x, y, z = ch.axis[j]
    G = np.zeros((4, 4))
    if ch.kind[j] == PRISMATIC:
        G[:3, 3] = ch.axis[j]
    else:
        G[:3, :3] = [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]
    return G


def point_jacobian_le(model: RobotModel, T: FloatArray, p: FloatArray) -> FloatArray:
    """Translational Jacobian (3, n) of world point ``p`` on the last link, from ``T``."""
    cols = []
    for j in range(model.n_joints):
        axis = T[j][:3, :3] @ model.chain.axis[j]
        prismatic = model.chain.kind[j] == PRISMATIC
        cols.append(axis if prismatic else np.cross(axis, p - T[j][:3, 3]))
    return np.column_stack(cols)


def pseudo_inertia(model: RobotModel, i: int) -> FloatArray:
    """4x4 pseudo-inertia ``J_i = int r r^T dm`` of link i about frame i's origin."""
    m = model.mass[i]
    c = model.com[i]
    Ic = model.inertia[i]
    second_moment = np.trace(Ic) / 2.0 * np.eye(3) - Ic + m * np.outer(c, c)
    J = np.zeros((4, 4))
    J[:3, :3] = second_moment
    J[:3, 3] = m * c
    J[3, :3] = m * c
    J[3, 3] = m
    return J


def _generators(T: FloatArray, generators: list[FloatArray]) -> list[FloatArray]:
    """``D_j`` for joints j = 1..n (index 0..n-1)."""
    return [T[j] @ Q_j @ np.linalg.inv(T[j]) for j, Q_j in enumerate(generators)]


def lagrange_euler_terms(
    model: RobotModel, q: ArrayLike, qd: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mass matrix (eq. 5), velocity terms and gravity terms of eq. 4.

    Returns
    -------
    M : (n, n) [kg m^2]
    h : (n,) [N m]   Coriolis and centrifugal torques ``C(q, qd)``
    g : (n,) [N m]   gravity torques ``G(q)``
    """
    qd = np.asarray(qd, dtype=float)
    n = model.n_joints
    T = world_transforms(model, q)
    D = _generators(T, [joint_generator(model, j) for j in range(n)])
    Jp = [pseudo_inertia(model, i) for i in range(n)]
    # U[i][j] = d(0A_{i+1}) / dq_{j+1} (0-based link i, joint j)
    U = [[D[j] @ T[i + 1] if j <= i else np.zeros((4, 4)) for j in range(n)] for i in range(n)]
    M = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            M[i, k] = sum(np.trace(U[j][k] @ Jp[j] @ U[j][i].T) for j in range(max(i, k), n))
    M += np.diag(model.armature)
    h = np.zeros(n)
    for i in range(n):
        for k in range(n):
            for m in range(n):
                hikm = 0.0
                for j in range(max(i, k, m), n):
                    Ujkm = D[min(k, m)] @ D[max(k, m)] @ T[j + 1]
                    hikm += np.trace(Ujkm @ Jp[j] @ U[j][i].T)
                h[i] += hikm * qd[k] * qd[m]
    g_h = np.append(model.gravity_vector, 0.0)
    g = np.zeros(n)
    for i in range(n):
        for j in range(i, n):
            rbar = np.append(model.com[j], 1.0)
            g[i] -= model.mass[j] * g_h @ U[j][i] @ rbar
    return M, h, g


def inverse_dynamics_le(
    model: RobotModel, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike
) -> FloatArray:
    """``tau = M qdd + h + g`` from the trace formulation, shape (n,) [N m]."""
    M, h, g = lagrange_euler_terms(model, q, qd)
    return M @ np.asarray(qdd, dtype=float) + h + g


def forward_dynamics_le(
    model: RobotModel, q: ArrayLike, qd: ArrayLike, tau: ArrayLike
) -> FloatArray:
    """``qdd = M^-1 (tau - h - g)`` from the trace formulation, shape (n,)."""
    M, h, g = lagrange_euler_terms(model, q, qd)
    return np.linalg.solve(M, np.asarray(tau, dtype=float) - h - g)


def end_point_le(model: RobotModel, q: ArrayLike) -> FloatArray:
    """End point from the homogeneous chain (eq. 13 for the paper robot)."""
    T = world_transforms(model, q)
    return (T[-1] @ np.append(model.tool, 1.0))[:3]
