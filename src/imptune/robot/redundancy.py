"""Null space of a redundant arm's end-point task, in plain NumPy (readable twin).

The compiled kernel uses :func:`imptune.robot.kernels.null_space_torque`;
this is the same projector written out, for the reference simulation and
the tests.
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

    A torque ``N^T tau0`` gives no end-point acceleration from rest
    (``J M^-1 N^T = 0``) and no end-point force in the task space.
    """
    J = np.asarray(J, dtype=float)
    return np.eye(J.shape[1]) - J.T @ dynamically_consistent_inverse(M, J).T


def posture_torque(
    M: ArrayLike, J: ArrayLike, q: ArrayLike, qd: ArrayLike, q_d: ArrayLike, K: ArrayLike,
    D: ArrayLike,
) -> FloatArray:  # fmt: skip
    """Null-space posture torque ``N^T (K (q_d - q) - D qd)``, shape (n,) [N m]."""
    q, qd, q_d = (np.asarray(a, dtype=float) for a in (q, qd, q_d))
    tau0 = np.asarray(K) * (q_d - q) - np.asarray(D) * qd
    return null_space_projector(M, J) @ tau0
