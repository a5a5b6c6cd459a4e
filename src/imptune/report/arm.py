"""The arm and the surface as 3-D geometry: joint-frame origins per instant, surface meshes.

The arm is drawn as its kinematic skeleton: the origins of the chain's frames
``F_0 .. F_n`` (:mod:`imptune.robot.chain`; for a D-H arm the D-H frames)
and the end point, joined by straight links. The frames are computed here in
NumPy for many instants at once, by the chain's own recursion
``F_{i+1} = F_i M_i(q_i + offset_i) P_i`` (no kernel to load or compile).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from imptune.robot.chain import PRISMATIC
from imptune.robot.model import RobotModel
from imptune.scenario.schema import PlateSpec

FloatArray = NDArray[np.float64]


def _motions(kind: int, axis: FloatArray, value: FloatArray) -> FloatArray:
    """(m, 4, 4) joint motions of one joint at ``m`` values (Rodrigues' formula)."""
    m = value.size
    T = np.tile(np.eye(4), (m, 1, 1))
    if kind == PRISMATIC:
        T[:, :3, 3] = value[:, None] * axis
        return T
    c, s = np.cos(value)[:, None, None], np.sin(value)[:, None, None]
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    T[:, :3, :3] = c * np.eye(3) + s * K + (1.0 - c) * np.outer(axis, axis)
    return T


def skeleton(robot: RobotModel, q: FloatArray) -> FloatArray:
    """World points of the arm at each row of ``q``: frame origins 0..n, then the end point.

    ``q`` is (m, n); the result is (m, n + 2, 3) [m].
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    chain, m = robot.chain, q.shape[0]
    T = np.tile(robot.base, (m, 1, 1))
    points = [T[:, :3, 3].copy()]
    for i in range(chain.n_joints):
        P = np.eye(4)
        P[:3, :3], P[:3, 3] = chain.placement_R[i], chain.placement_p[i]
        T = T @ _motions(int(chain.kind[i]), chain.axis[i], q[:, i] + chain.offset[i]) @ P
        points.append(T[:, :3, 3].copy())
    points.append(np.einsum("mij,j->mi", T[:, :3, :3], robot.tool) + T[:, :3, 3])
    return np.stack(points, axis=1)


def _frame_of(normal: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors spanning the plane normal to ``normal``."""
    n = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def surface_mesh(plate: PlateSpec, around: FloatArray, margin: float = 0.1) -> dict:
    """The true surface (``true_offset`` applied) as grids ``x, y, z`` (each (a, b)) [m].

    ``around``: (k, 3) points the patch must cover (the path, the arm): a plane
    or a height map is drawn under them with ``margin`` beyond, a cylinder over
    their extent along its axis, a sphere whole.
    """
    around = np.asarray(around, dtype=float).reshape(-1, 3)
    d = float(plate.true_offset)
    if plate.shape == "plane":
        n = np.asarray(plate.normal, float)
        p0 = np.asarray(plate.point, float) + d * n
        u, v = _frame_of(n)
        rel = around - p0
        a = np.linspace((rel @ u).min() - margin, (rel @ u).max() + margin, 2)
        b = np.linspace((rel @ v).min() - margin, (rel @ v).max() + margin, 2)
        A, B = np.meshgrid(a, b)
        P = p0 + A[..., None] * u + B[..., None] * v
    elif plate.shape == "sphere":
        c, r = np.asarray(plate.center, float), float(plate.radius) + d
        th, ph = np.meshgrid(np.linspace(0, 2 * np.pi, 41), np.linspace(0, np.pi, 21))
        dirs = np.stack([np.sin(ph) * np.cos(th), np.sin(ph) * np.sin(th), np.cos(ph)], -1)
        P = c + r * dirs
    elif plate.shape == "cylinder":
        c, r = np.asarray(plate.center, float), float(plate.radius) + d
        ax = np.asarray(plate.axis, float)
        u, v = _frame_of(ax)
        s = (around - c) @ ax
        S, TH = np.meshgrid(
            np.linspace(s.min() - margin, s.max() + margin, 2), np.linspace(0, 2 * np.pi, 41)
        )
        P = c + S[..., None] * ax + r * (np.cos(TH)[..., None] * u + np.sin(TH)[..., None] * v)
    else:  # height map: its nodes, raised by true_offset
        h = np.asarray(plate.heights, float)
        x0, y0, z0 = plate.point
        dx, dy = plate.spacing
        X, Y = np.meshgrid(x0 + dx * np.arange(h.shape[1]), y0 + dy * np.arange(h.shape[0]))
        P = np.stack([X, Y, z0 + d + h], -1)
    return {"x": P[..., 0], "y": P[..., 1], "z": P[..., 2]}
