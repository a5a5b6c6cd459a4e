"""The general serial chain: joint placements, axes and rigid-body merging.

Convention (the D-H one, generalised). Frame ``F_0`` is the base; joint
``i`` (0-based) moves about (revolute) or along (prismatic) the unit
``axis[i]``, expressed in ``F_i``, through ``F_i``'s origin, and the next
frame is

    F_{i+1} = F_i  M_i(q_i + offset_i)  P_i

where ``M_i`` is the joint motion (a rotation about or a translation along
the axis) and ``P_i`` a constant placement (rotation ``placement_R[i]``,
translation ``placement_p[i]``). Link ``i`` is the body moved by joint ``i``;
its centre of mass and inertia are given in ``F_{i+1}``, the frame at its far
end (as D-H puts link ``i``'s data in frame ``i``), and the end point ``tool``
in the last frame ``F_n``.

A D-H row ``[a, alpha, d, theta_offset]`` is the special case axis ``z``,
``offset = theta_offset``, ``P = Tz(d) Tx(a) Rx(alpha)``; in Pinocchio's
terms ``P_i`` is the placement of joint ``i+1`` in joint ``i``'s moving frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

REVOLUTE, PRISMATIC = 0, 1
JOINT_KINDS = {"revolute": REVOLUTE, "prismatic": PRISMATIC}

#: Columns of the packed joint table the kernels read (one row per joint).
KIND, AXIS, OFFSET, PLACEMENT_R, PLACEMENT_P, PACKED_WIDTH = 0, 1, 4, 5, 14, 17


@dataclass(frozen=True, eq=False)
class JointChain:
    """Joint kinds, axes, offsets and placements of an ``n``-joint serial chain.

    Parameters
    ----------
    kind : (n,) int, ``REVOLUTE`` (0) or ``PRISMATIC`` (1)
    axis : (n, 3) unit vectors in ``F_i``
    offset : (n,) added to ``q`` [rad or m]
    placement_R : (n, 3, 3) rotation of ``P_i``
    placement_p : (n, 3) translation of ``P_i`` [m]
    """

    kind: NDArray[np.int64]
    axis: FloatArray
    offset: FloatArray
    placement_R: FloatArray
    placement_p: FloatArray

    def __post_init__(self) -> None:
        kind = np.array(self.kind, dtype=np.int64)
        n = kind.shape[0]
        if kind.ndim != 1 or n < 1:
            raise ValueError(f"kind: expected shape (n,) with n >= 1, got {kind.shape}")
        if not np.all(np.isin(kind, (REVOLUTE, PRISMATIC))):
            raise ValueError("kind: each joint must be 0 (revolute) or 1 (prismatic)")
        arrays = {
            "axis": (self.axis, (n, 3)),
            "offset": (self.offset, (n,)),
            "placement_R": (self.placement_R, (n, 3, 3)),
            "placement_p": (self.placement_p, (n, 3)),
        }
        kind.setflags(write=False)
        object.__setattr__(self, "kind", kind)
        for name, (value, shape) in arrays.items():
            arr = np.array(value, dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}: must be finite")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        norms = np.linalg.norm(self.axis, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-9):
            raise ValueError(f"axis: each joint axis must be a unit vector, norms {norms}")
        for i, R in enumerate(self.placement_R):
            if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
                raise ValueError(f"placement_R[{i}]: must be a proper rotation matrix")

    @property
    def n_joints(self) -> int:
        return int(self.kind.shape[0])

    def packed(self) -> FloatArray:
        """One row per joint ``[kind, axis(3), offset, P_R (9, row-major), P_p(3)]``, (n, 17)."""
        n = self.n_joints
        out = np.zeros((n, PACKED_WIDTH))
        out[:, KIND] = self.kind
        out[:, AXIS : AXIS + 3] = self.axis
        out[:, OFFSET] = self.offset
        out[:, PLACEMENT_R:PLACEMENT_P] = self.placement_R.reshape(n, 9)
        out[:, PLACEMENT_P:PACKED_WIDTH] = self.placement_p
        return out

    @classmethod
    def from_dh(cls, dh: ArrayLike) -> JointChain:
        """The chain of a standard D-H table (n, 4) ``[a, alpha, d, theta_offset]``.

        ``P_i = Tz(d) Tx(a) Rx(alpha)``: rotation ``Rx(alpha)``, translation
        ``(a, 0, d)``; every joint is revolute about ``z``.
        """
        dh = np.asarray(dh, dtype=float)
        n = dh.shape[0]
        ca, sa = np.cos(dh[:, 1]), np.sin(dh[:, 1])
        R = np.zeros((n, 3, 3))
        R[:, 0, 0] = 1.0
        R[:, 1, 1] = ca
        R[:, 1, 2] = -sa
        R[:, 2, 1] = sa
        R[:, 2, 2] = ca
        p = np.column_stack([dh[:, 0], np.zeros(n), dh[:, 2]])
        axis = np.tile([0.0, 0.0, 1.0], (n, 1))
        return cls(np.zeros(n, dtype=np.int64), axis, dh[:, 3].copy(), R, p)


def joint_motion(kind: int, axis: FloatArray, value: float) -> FloatArray:
    """4x4 motion ``M_i``: rotation by ``value`` about ``axis`` or translation along it."""
    T = np.eye(4)
    if kind == PRISMATIC:
        T[:3, 3] = axis * value
        return T
    c, s = np.cos(value), np.sin(value)
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    T[:3, :3] = c * np.eye(3) + s * K + (1.0 - c) * np.outer(axis, axis)
    return T


def placement(chain: JointChain, i: int) -> FloatArray:
    """4x4 placement ``P_i``."""
    T = np.eye(4)
    T[:3, :3] = chain.placement_R[i]
    T[:3, 3] = chain.placement_p[i]
    return T


def merge_bodies(
    masses: ArrayLike, coms: ArrayLike, inertias: ArrayLike
) -> tuple[float, FloatArray, FloatArray]:
    """One rigid body from several, all expressed in the same frame.

    Parameters
    ----------
    masses : (k,) [kg]
    coms : (k, 3) centres of mass [m]
    inertias : (k, 3, 3) inertias about each body's own centre of mass [kg m^2]

    Returns
    -------
    mass, com (3,), inertia (3, 3) about the combined centre of mass, by the
    parallel-axis theorem ``I = sum_k I_k + m_k (|r_k|^2 E - r_k r_k^T)``,
    ``r_k = c_k - c``. A massless result has its COM at the origin.
    """
    m = np.asarray(masses, dtype=float)
    c = np.asarray(coms, dtype=float).reshape(-1, 3)
    inertia = np.asarray(inertias, dtype=float).reshape(-1, 3, 3)
    total = float(m.sum())
    com = (m[:, None] * c).sum(axis=0) / total if total > 0.0 else np.zeros(3)
    out = inertia.sum(axis=0)
    for mk, ck in zip(m, c, strict=True):
        r = ck - com
        out = out + mk * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return total, com, 0.5 * (out + out.T)


def move_body(
    com: ArrayLike, inertia: ArrayLike, R: ArrayLike, p: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """A body's COM and central inertia seen from a frame ``A``, given them in ``B``.

    ``R, p`` are ``B``'s rotation and origin in ``A`` (``x_A = R x_B + p``).
    """
    R = np.asarray(R, dtype=float)
    return R @ np.asarray(com, dtype=float) + np.asarray(p, dtype=float), (
        R @ np.asarray(inertia, dtype=float) @ R.T
    )
