"""Orientation impedance on SO(3): the tool frame's rotation pulled to a desired rotation.

(Also the joint-limit torques of :func:`add_limit_torque`: the other per-joint
term the generic path adds beside the posture torque.)

The law (docs/robots.md, "Full-pose impedance"), with ``R`` the tool frame's
world rotation, ``R_d`` the desired one and ``omega`` the tool's world angular
velocity ``J_w qd``:

- error in the tool frame, the logarithm of the rotation still to go,
  ``e = log(R^T R_d)`` (a rotation vector: ``R_d = R exp([e]x)``, its norm the
  angle in ``[0, pi]``); no Euler angles anywhere;
- moment in the tool frame ``m_t = K e - D (R^T omega)``, with ``K`` and ``D``
  diagonal (three values each, about the tool's x, y and z axes);
- joint torque ``J_w^T R m_t``: column ``i`` of ``J_w`` is the world axis of
  revolute joint ``i`` (zero for a prismatic joint).

The stiffness acts on the rotation vector itself, so a constant external
moment ``m`` (tool frame) is balanced at the rotation vector ``K^-1 m``
exactly, at any angle below pi (tests/test_orientation.py).

:func:`add_orientation_torque` is what the compiled kernel runs (generic
path, one lane at a time); :func:`orientation_torque` is its NumPy twin for
the reference simulation, with the logarithm taken by SciPy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from imptune.numba_setup import JIT
from imptune.robot import kernels as K

FloatArray = NDArray[np.float64]

# as imptune.robot.kernels: cached, called (not inlined) from the generic path
_JIT = {"cache": JIT["cache"], "nogil": True, "error_model": "numpy"}


@njit(**_JIT)
def rotation_log(e00, e01, e02, e10, e11, e12, e20, e21, e22):
    """Rotation vector ``log(E)`` of the rotation matrix ``E`` (row-major scalars).

    Through the unit quaternion (Shepperd's choice of the largest pivot, so no
    division by a small number), taken with ``w >= 0``: the angle
    ``2 atan2(|v|, w)`` is then in ``[0, pi]`` and accurate near 0 and near pi,
    where the trace formula ``acos((tr E - 1) / 2)`` loses half the digits.
    """
    tr = e00 + e11 + e22
    if tr >= e00 and tr >= e11 and tr >= e22:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        x = (e21 - e12) * f
        y = (e02 - e20) * f
        z = (e10 - e01) * f
    elif e00 >= e11 and e00 >= e22:
        x = 0.5 * math.sqrt(1.0 + e00 - e11 - e22)
        f = 0.25 / x
        w = (e21 - e12) * f
        y = (e01 + e10) * f
        z = (e02 + e20) * f
    elif e11 >= e22:
        y = 0.5 * math.sqrt(1.0 - e00 + e11 - e22)
        f = 0.25 / y
        w = (e02 - e20) * f
        x = (e01 + e10) * f
        z = (e12 + e21) * f
    else:
        z = 0.5 * math.sqrt(1.0 - e00 - e11 + e22)
        f = 0.25 / z
        w = (e10 - e01) * f
        x = (e02 + e20) * f
        y = (e12 + e21) * f
    if w < 0.0:  # q and -q are the same rotation: take the short way round
        w, x, y, z = -w, -x, -y, -z
    s = math.sqrt(x * x + y * y + z * z)
    # theta / sin(theta / 2); at s = 0 its limit 2 / w (w = 1 there)
    k = 2.0 * math.atan2(s, w) / s if s > 0.0 else 2.0 / w
    return k * x, k * y, k * z


@njit(**_JIT)
def add_orientation_torque(joints, R, z, qd, R_d, stiffness, damping, accumulate, out):
    """Joint torque of the orientation impedance into ``out`` (n,).

    ``R`` (n+1, 3, 3) world rotations of the frames (the tool frame is the
    last), ``z`` (n, 3) world joint axes, ``qd`` (n,) joint speeds, ``R_d``
    (3, 3) desired tool rotation, ``stiffness``/``damping`` (3,) about the
    tool axes. ``out`` is added to when ``accumulate`` (it holds the
    null-space torque), overwritten otherwise. Returns nothing; see the
    module docstring for the law.
    """
    n = z.shape[0]
    T = R[n]
    # E = T^T R_d: the rotation from the tool frame to the desired one, in the tool frame
    # (scalars: nothing is allocated per step)
    e0, e1, e2 = rotation_log(
        T[0, 0] * R_d[0, 0] + T[1, 0] * R_d[1, 0] + T[2, 0] * R_d[2, 0],
        T[0, 0] * R_d[0, 1] + T[1, 0] * R_d[1, 1] + T[2, 0] * R_d[2, 1],
        T[0, 0] * R_d[0, 2] + T[1, 0] * R_d[1, 2] + T[2, 0] * R_d[2, 2],
        T[0, 1] * R_d[0, 0] + T[1, 1] * R_d[1, 0] + T[2, 1] * R_d[2, 0],
        T[0, 1] * R_d[0, 1] + T[1, 1] * R_d[1, 1] + T[2, 1] * R_d[2, 1],
        T[0, 1] * R_d[0, 2] + T[1, 1] * R_d[1, 2] + T[2, 1] * R_d[2, 2],
        T[0, 2] * R_d[0, 0] + T[1, 2] * R_d[1, 0] + T[2, 2] * R_d[2, 0],
        T[0, 2] * R_d[0, 1] + T[1, 2] * R_d[1, 1] + T[2, 2] * R_d[2, 1],
        T[0, 2] * R_d[0, 2] + T[1, 2] * R_d[1, 2] + T[2, 2] * R_d[2, 2],
    )
    w0 = 0.0
    w1 = 0.0
    w2 = 0.0
    for i in range(n):
        if joints[i, 0] == 0.0:  # revolute: turns the tool about its world axis
            w0 += z[i, 0] * qd[i]
            w1 += z[i, 1] * qd[i]
            w2 += z[i, 2] * qd[i]
    # angular velocity in the tool frame, then the moment there and back to the world
    t0 = T[0, 0] * w0 + T[1, 0] * w1 + T[2, 0] * w2
    t1 = T[0, 1] * w0 + T[1, 1] * w1 + T[2, 1] * w2
    t2 = T[0, 2] * w0 + T[1, 2] * w1 + T[2, 2] * w2
    m0 = stiffness[0] * e0 - damping[0] * t0
    m1 = stiffness[1] * e1 - damping[1] * t1
    m2 = stiffness[2] * e2 - damping[2] * t2
    mx = T[0, 0] * m0 + T[0, 1] * m1 + T[0, 2] * m2
    my = T[1, 0] * m0 + T[1, 1] * m1 + T[1, 2] * m2
    mz = T[2, 0] * m0 + T[2, 1] * m1 + T[2, 2] * m2
    for i in range(n):
        u = 0.0
        if joints[i, 0] == 0.0:
            u = z[i, 0] * mx + z[i, 1] * my + z[i, 2] * mz
        out[i] = out[i] + u if accumulate else u


def rotation_error(R: FloatArray, R_d: FloatArray) -> FloatArray:
    """Rotation vector ``log(R^T R_d)`` in the tool frame [rad], by SciPy; (..., 3)."""
    from scipy.spatial.transform import Rotation

    E = np.swapaxes(np.asarray(R, dtype=float), -1, -2) @ np.asarray(R_d, dtype=float)
    return Rotation.from_matrix(E.reshape(-1, 3, 3)).as_rotvec().reshape(E.shape[:-1])


def orientation_torque(
    R: FloatArray, Jw: FloatArray, qd: FloatArray, R_d: FloatArray, stiffness: FloatArray,
    damping: FloatArray,
) -> FloatArray:  # fmt: skip
    """NumPy twin of :func:`add_orientation_torque`: ``J_w^T R (K e - D R^T J_w qd)``.

    ``R`` (3, 3) tool rotation, ``Jw`` (3, n) world angular Jacobian.
    """
    e = rotation_error(R, R_d)
    omega_tool = R.T @ (Jw @ qd)
    return Jw.T @ (R @ (stiffness * e - damping * omega_tool))


def align_z(R0: FloatArray, direction: FloatArray) -> FloatArray:
    """``R0`` turned by the smallest rotation that takes its z axis onto ``direction``.

    Keeps the rotation about the tool axis of ``R0``; when z points exactly
    away from ``direction``, turns by pi about ``R0``'s x axis.
    """
    from scipy.spatial.transform import Rotation

    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    z0 = R0[:, 2]
    axis = np.cross(z0, d)
    s, c = np.linalg.norm(axis), float(np.clip(z0 @ d, -1.0, 1.0))
    if s < 1e-12:
        if c > 0:
            return R0.copy()
        return Rotation.from_rotvec(np.pi * R0[:, 0]).as_matrix() @ R0
    turn = Rotation.from_rotvec(axis / s * math.atan2(s, c)).as_matrix()
    return turn @ R0


@njit(**_JIT)
def _tool_rotations(joints, base_R, base_p, q, out):
    """World rotation of the tool frame (frame n) at each row of ``q`` into ``out`` (S, 3, 3)."""
    S, n = q.shape
    R = np.zeros((n + 1, 3, 3))
    o = np.zeros((n + 1, 3))
    z = np.zeros((n, 3))
    for k in range(S):
        K.forward_kinematics(joints, base_R, base_p, q[k], R, o, z)
        # element by element: an array assignment compiles Numba's shape-error
        # message machinery, 10 s of a first run
        for a in range(3):
            for b in range(3):
                out[k, a, b] = R[n, a, b]


def orientation_errors(model: object, q: FloatArray, R_d: FloatArray) -> FloatArray:
    """Angle [rad] of the tool frame at each row of ``q`` (S, n) from ``R_d`` (S or 1, 3, 3)."""
    q = np.ascontiguousarray(q, dtype=float).reshape(-1, model.n_joints)
    if q.shape[0] == 0:
        return np.zeros(0)
    R = np.zeros((q.shape[0], 3, 3))
    _tool_rotations(model.packed_joints, model.base_R, model.base_p, q, R)
    targets = R_d[: R.shape[0]] if R_d.shape[0] > 1 else np.broadcast_to(R_d, R.shape)
    return np.linalg.norm(rotation_error(R, targets), axis=-1)


@njit(**_JIT)
def add_limit_torque(q, qd, lo, hi, margin, stiffness, damping, v_limit, v_damping, accumulate,
                     out):  # fmt: skip
    """Joint-limit torques into ``out`` (n,): a spring and damper near each position limit
    and a damper on speed beyond the velocity limit (see :func:`limit_torque`)."""
    n = q.shape[0]
    for i in range(n):
        below = (lo[i] + margin) - q[i]  # > 0 inside the lower band
        above = q[i] - (hi[i] - margin)  # > 0 inside the upper band
        u = 0.0
        if below > 0.0:
            u = stiffness * below - damping * qd[i]
        elif above > 0.0:
            u = -stiffness * above - damping * qd[i]
        excess = qd[i] - v_limit[i] if qd[i] > v_limit[i] else 0.0
        excess = qd[i] + v_limit[i] if qd[i] < -v_limit[i] else excess
        u -= v_damping * excess
        out[i] = out[i] + u if accumulate else u


def limit_torque(
    q: FloatArray, qd: FloatArray, lo: FloatArray, hi: FloatArray, margin: float,
    stiffness: float, damping: float, v_limit: FloatArray, v_damping: float,
) -> FloatArray:  # fmt: skip
    """NumPy twin of :func:`add_limit_torque` [N m].

    Within ``margin`` of a position limit (and past it) a spring
    ``stiffness * depth`` pushes the joint back and a damper ``-damping * qd``
    acts; beyond the velocity limit ``v_limit`` a damper
    ``-v_damping * (qd - clip(qd, -v_limit, v_limit))``. Joints without limits
    (``inf``) never feel them.
    """
    below, above = (lo + margin) - q, q - (hi - margin)
    u = np.where(below > 0, stiffness * below - damping * qd, 0.0)
    u = np.where((below <= 0) & (above > 0), -stiffness * above - damping * qd, u)
    return u - v_damping * (qd - np.clip(qd, -v_limit, v_limit))
