"""How close a recorded joint path comes to a kinematic singularity.

Two measures, both computed from the joint series of a run (``SimulationResult.q``):

* the **manipulability** of the end point's translational Jacobian ``J`` (3, n)
  (Yoshikawa): ``w = sqrt(det(J J^T))`` for ``n >= 3`` and ``sqrt(det(J^T J))``
  for ``n < 3`` (the volume spanned by the columns). For the paper's RRR arm
  ``w = |det J| = L2 L3 |sin q3| rho``, with ``rho`` the end point's distance
  from the joint-1 axis: it vanishes with the arm stretched or folded
  (``sin q3 = 0``) and with the end point on the joint-1 axis (``rho = 0``).
  Unit: m^min(n, 3).
* the **elbow flips**: sign changes of ``sin`` of the elbow joint's D-H angle
  ``q_e + theta_offset_e``. The elbow joint is the one between upper arm and
  forearm (:func:`elbow_joint`); its D-H angle is zero with the two in line, so
  every sign change is a pass through the stretched (or folded) pose and swaps
  elbow-up for elbow-down. A run that starts elbow-up and flips is then
  tracked with the other inverse-kinematics branch than the one its
  feed-forward torques were computed for. Counted only where the elbow is
  known (:func:`elbow_joint`): for a chain from a description file that names
  no joint "elbow" (the Panda's joints are ``panda_joint1..7``) there is no
  rule that finds it, and counting another joint's sign changes would warn of
  flips that are not there; the manipulability covers those arms.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.robot.inverse_kinematics import arm_geometry
from imptune.robot.model import RobotModel

FloatArray = NDArray[np.float64]

__all__ = [
    "elbow_flips",
    "elbow_joint",
    "manipulability",
    "max_manipulability",
    "position_jacobians",
]


def position_jacobians(model: RobotModel, q: ArrayLike) -> FloatArray:
    """Translational end-point Jacobians of many poses, shape (S, 3, n).

    Vectorised over the poses (NumPy): the same chain as
    :meth:`RobotModel.jacobian`, which does one pose.

    Parameters
    ----------
    model : RobotModel
    q : (S, n) [rad]
    """
    q = np.asarray(q, dtype=float)
    n = model.n_joints
    if q.ndim != 2 or q.shape[1] != n:
        raise ValueError(f"q: expected shape (S, {n}), got {q.shape}")
    S = q.shape[0]
    if model.dh is None:  # a chain from a description file: the model's own Jacobian, pose by pose
        return np.stack([model.jacobian(qi) for qi in q]) if S else np.zeros((0, 3, n))
    # the columns of the world rotation of the current frame, each (S, 3): the
    # 3x3 products are written out, a batched matmul of 3x3s is several times slower
    x_ax, y_ax, z_ax = (np.broadcast_to(model.base_R[:, c], (S, 3)) for c in range(3))
    o = np.broadcast_to(model.base_p, (S, 3))
    axes, origins = [], []
    for i, (a, alpha, d, offset) in enumerate(model.dh):
        axes.append(z_ax)  # joint i+1 turns about frame i's z-axis
        origins.append(o)
        th = q[:, i : i + 1] + offset
        ct, st = np.cos(th), np.sin(th)
        ca, sa = np.cos(alpha), np.sin(alpha)
        # A_i = Rz(th) Tz(d) Tx(a) Rx(alpha) (paper eqs. 1-2)
        o = o + a * (ct * x_ax + st * y_ax) + d * z_ax
        x_new = ct * x_ax + st * y_ax
        y_new = ca * (ct * y_ax - st * x_ax) + sa * z_ax
        z_new = sa * (st * x_ax - ct * y_ax) + ca * z_ax
        x_ax, y_ax, z_ax = x_new, y_new, z_new
    tool = model.tool
    p = o + tool[0] * x_ax + tool[1] * y_ax + tool[2] * z_ax
    J = np.empty((S, 3, n))
    for j in range(n):
        z, r = axes[j], p - origins[j]
        J[:, 0, j] = z[:, 1] * r[:, 2] - z[:, 2] * r[:, 1]
        J[:, 1, j] = z[:, 2] * r[:, 0] - z[:, 0] * r[:, 2]
        J[:, 2, j] = z[:, 0] * r[:, 1] - z[:, 1] * r[:, 0]
    return J


def manipulability(model: RobotModel, q: ArrayLike) -> FloatArray:
    """Yoshikawa manipulability of the translational Jacobian at each pose, (S,).

    ``sqrt(det(J J^T))`` for ``n >= 3`` joints, ``sqrt(det(J^T J))`` below
    [m^min(n, 3)].
    """
    q = np.asarray(q, dtype=float)
    geometry = arm_geometry(model)
    if geometry is not None and geometry.kind == "rrr" and q.ndim == 2 and q.shape[1] == 3:
        # closed form, |det J| = L2 L3 |sin th3| rho (rho: distance from the joint-1
        # axis): a few vector operations instead of a Jacobian per step
        th2 = q[:, 1] + model.dh[1, 3]
        th3 = q[:, 2] + model.dh[2, 3]
        rho = geometry.upper * np.cos(th2) + geometry.fore * np.cos(th2 + th3)
        return np.abs(geometry.upper * geometry.fore * np.sin(th3) * rho)
    J = position_jacobians(model, q)
    if model.n_joints == 3:  # |det J|, as a triple product (a batched det is slower)
        a, b, c = J[:, :, 0], J[:, :, 1], J[:, :, 2]
        return np.abs(
            a[:, 0] * (b[:, 1] * c[:, 2] - b[:, 2] * c[:, 1])
            + a[:, 1] * (b[:, 2] * c[:, 0] - b[:, 0] * c[:, 2])
            + a[:, 2] * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
        )
    gram = J @ J.transpose(0, 2, 1) if model.n_joints >= 3 else J.transpose(0, 2, 1) @ J
    return np.sqrt(np.clip(np.linalg.det(gram), 0.0, None))


def max_manipulability(model: RobotModel, samples: int = 64) -> float:
    """The largest manipulability over the joint space, from a grid of joints 2..n.

    Joint 1 turns the whole chain about a fixed axis, which rotates ``J`` and
    leaves ``w`` unchanged, so it is held at 0. The grid has ``samples`` points
    per joint (at most about 4e5 poses in all: coarser for long chains).
    """
    n = model.n_joints
    if n == 1:
        return float(manipulability(model, np.zeros((1, 1)))[0])
    if model.dh is None:
        # no vectorised chain for a description file: random poses within the joint
        # limits (a lower bound on the largest; seeded, so reports are reproducible)
        lim = np.asarray(model.position_limits, dtype=float)
        lo = np.where(np.isfinite(lim[:, 0]), lim[:, 0], -np.pi)
        hi = np.where(np.isfinite(lim[:, 1]), lim[:, 1], np.pi)
        q = np.random.default_rng(0).uniform(lo, hi, size=(4 * samples * n, n))
        return float(manipulability(model, q).max())
    per_joint = max(4, min(samples, round(4e5 ** (1.0 / (n - 1)))))
    grid = np.linspace(-np.pi, np.pi, per_joint, endpoint=False)
    mesh = np.meshgrid(*([grid] * (n - 1)), indexing="ij")
    q = np.column_stack([np.zeros(mesh[0].size), *(m.ravel() for m in mesh)])
    return float(manipulability(model, q).max())


def elbow_joint(model: RobotModel) -> int | None:
    """Index (0-based) of the elbow joint, between upper arm and forearm; None if unknown.

    The last joint of the arms the closed-form inverse kinematics knows (joint 3
    of an RRR arm like the paper's, joint 2 of a planar 2R arm); joint 3 of any
    other D-H chain with at least three joints (the PUMA convention), else its
    last; in a chain from a description file, the one joint whose name says
    "elbow" (the UR arms' ``elbow_joint``), else None.
    """
    geometry = arm_geometry(model)
    if geometry is not None:
        return model.n_joints - 1
    if model.dh is None:
        named = [i for i, name in enumerate(model.joint_names or ()) if "elbow" in name.lower()]
        return named[0] if len(named) == 1 else None
    return 2 if model.n_joints >= 3 else model.n_joints - 1


def elbow_flips(model: RobotModel, q: ArrayLike) -> int:
    """Sign changes of ``sin`` of the elbow's D-H angle along ``q`` (S, n).

    A pose exactly at the singularity (``sin = 0``) takes the sign before it, so
    touching the stretched pose and going back is not a flip.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[0] < 2:
        return 0
    e = elbow_joint(model)
    if e is None:
        return 0
    offset = model.dh[e, 3] if model.dh is not None else 0.0  # a file's joint zero
    sign = np.sign(np.sin(q[:, e] + offset))
    nonzero = sign[sign != 0.0]
    return int(np.count_nonzero(nonzero[1:] != nonzero[:-1]))
