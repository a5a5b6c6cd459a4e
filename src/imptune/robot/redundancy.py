"""Null space of a redundant arm's task, in plain NumPy (readable twin).

The task Jacobian ``J`` (m, n) is the end point's 3 x n one, or with
orientation impedance the tool's 6 x n ``[J_v; J_w]`` (the posture then
disturbs neither the end point nor the tool's rotation, as in franka_ros'
Cartesian impedance example; docs/robots.md). The compiled kernel uses
:func:`imptune.robot.kernels.null_space_torque`; this is the same projector
written out, for the reference simulation and the tests.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def dynamically_consistent_inverse(M: ArrayLike, J: ArrayLike) -> FloatArray:
    """``Jbar = M^-1 J^T Lambda``, ``Lambda = (J M^-1 J^T)^-1`` (Khatib 1987), shape (n, m)."""
    M, J = np.asarray(M, dtype=float), np.asarray(J, dtype=float)
    MinvJt = np.linalg.solve(M, J.T)
    return MinvJt @ np.linalg.inv(J @ MinvJt)


def null_space_projector(M: ArrayLike, J: ArrayLike) -> FloatArray:
    """Torque projector ``N^T = I - J^T Jbar^T``, shape (n, n).

    A torque ``N^T tau0`` gives no task acceleration from rest
    (``J M^-1 N^T = 0``) and no task-space force. Undefined where ``J`` loses
    rank (``J M^-1 J^T`` singular); zero up to rounding for a square ``J``.
    """
    J = np.asarray(J, dtype=float)
    return np.eye(J.shape[1]) - J.T @ dynamically_consistent_inverse(M, J).T


def posture_torque(
    M: ArrayLike, J: ArrayLike, q: ArrayLike, qd: ArrayLike, q_d: ArrayLike, K: ArrayLike,
    D: ArrayLike,
) -> FloatArray:  # fmt: skip
    """Null-space posture torque ``N^T (K (q_d - q) - D qd)``, shape (n,) [N m].

    ``J`` (m, n) is the task Jacobian (3 rows, or 6 with orientation on). With
    ``m >= n`` the null space is empty and the torque zero, exactly (as the
    kernel's).
    """
    q, qd, q_d = (np.asarray(a, dtype=float) for a in (q, qd, q_d))
    J = np.asarray(J, dtype=float)
    if J.shape[0] >= J.shape[1]:
        return np.zeros_like(q)
    tau0 = np.asarray(K) * (q_d - q) - np.asarray(D) * qd
    return null_space_projector(M, J) @ tau0
