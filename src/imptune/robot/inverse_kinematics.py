"""Inverse kinematics of the end point, reachability and workspace projection.

Closed form for the paper's RRR structure (a1 = 0, alpha1 = +90 deg,
d2 = d3 = 0, alpha2 = alpha3 = 0, tool on x3) and for planar 2R arms; a
damped least-squares solver for every other chain.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.robot.model import RobotModel

FloatArray = NDArray[np.float64]
Elbow = Literal["up", "down"]


@dataclass(frozen=True)
class ArmGeometry:
    """What the closed-form solvers need, in the base frame."""

    kind: Literal["rrr", "planar-2r"]
    shoulder: FloatArray  # (3,) shoulder centre in world [m]
    upper: float  # [m]
    fore: float  # [m]


def _angle_is(x: float, target: float) -> bool:
    return bool(abs(np.angle(np.exp(1j * (x - target)))) < 1e-12)


def arm_geometry(model: RobotModel) -> ArmGeometry | None:
    """Detect a chain the closed-form solvers handle; None otherwise."""
    dh, tool = model.dh, model.tool
    if dh is None:  # the closed forms are written for D-H chains
        return None
    if tool[1] != 0.0 or tool[2] != 0.0:
        return None
    if model.n_joints == 3:
        (a1, al1, d1, _), (a2, al2, d2, _), (a3, al3, d3, _) = dh
        if (
            a1 == 0.0
            and _angle_is(al1, np.pi / 2)
            and d2 == 0.0
            and d3 == 0.0
            and _angle_is(al2, 0.0)
            and _angle_is(al3, 0.0)
        ):
            shoulder = model.base[:3, :3] @ np.array([0.0, 0.0, d1]) + model.base[:3, 3]
            return ArmGeometry("rrr", shoulder, float(a2), float(a3 + tool[0]))
    if model.n_joints == 2:
        (a1, al1, d1, _), (a2, al2, d2, _) = dh
        if _angle_is(al1, 0.0) and _angle_is(al2, 0.0) and d1 == 0.0 and d2 == 0.0:
            return ArmGeometry(
                "planar-2r", model.base[:3, 3].copy(), float(a1), float(a2 + tool[0])
            )
    return None


def _planar(r: FloatArray, s: FloatArray, L1: float, L2: float, elbow: Elbow):
    """Angles of a 2-link planar arm reaching (r, s); elbow up means q_elbow < 0."""
    D = (r**2 + s**2 - L1**2 - L2**2) / (2.0 * L1 * L2)
    D = np.clip(D, -1.0, 1.0)
    t2 = np.arccos(D) * (-1.0 if elbow == "up" else 1.0)
    t1 = np.arctan2(s, r) - np.arctan2(L2 * np.sin(t2), L1 + L2 * np.cos(t2))
    return t1, t2


def ik_closed_form(model: RobotModel, geo: ArmGeometry, x: FloatArray, elbow: Elbow) -> FloatArray:
    """Closed-form IK for points ``x`` (N, 3) -> joint angles (N, n)."""
    xb = (x - model.base[:3, 3]) @ model.base[:3, :3]  # base-frame coordinates
    off = model.dh[:, 3]
    if geo.kind == "rrr":
        d1 = model.dh[0, 2]
        t1 = np.unwrap(np.arctan2(xb[:, 1], xb[:, 0]))
        r = np.hypot(xb[:, 0], xb[:, 1])
        t2, t3 = _planar(r, xb[:, 2] - d1, geo.upper, geo.fore, elbow)
        q = np.stack([t1, t2, t3], axis=1)
    else:
        t1, t2 = _planar(xb[:, 0], xb[:, 1], geo.upper, geo.fore, elbow)
        q = np.stack([t1, t2], axis=1)
    return q - off


def nominal_posture(model: RobotModel) -> FloatArray:
    """A start for numerical IK: mid-range of each joint with finite limits, else 0.1 rad.

    For arms from description files (the Panda's mid-range is close to its
    "ready" pose) this keeps the solution inside the limits and away from
    the stretched-out singularity; D-H arms have no limits and keep 0.1.
    """
    lo, hi = model.position_limits[:, 0], model.position_limits[:, 1]
    finite = np.isfinite(lo) & np.isfinite(hi)
    return np.where(finite, 0.5 * (np.where(finite, lo, 0.0) + np.where(finite, hi, 0.0)), 0.1)


def ik_numeric(
    model: RobotModel, x: ArrayLike, q_guess: ArrayLike, tol: float = 1e-10, max_iter: int = 200
) -> tuple[FloatArray, float]:
    """Damped least-squares IK from ``q_guess``; returns (q, residual [m])."""
    x = np.asarray(x, dtype=float)
    q = np.array(q_guess, dtype=float)
    lam = 1e-3
    err = x - model.fk(q)
    for _ in range(max_iter):
        if np.linalg.norm(err) < tol:
            break
        J = model.jacobian(q)
        step = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(3), err)
        q_new = q + step
        err_new = x - model.fk(q_new)
        if np.linalg.norm(err_new) < np.linalg.norm(err):
            q, err, lam = q_new, err_new, max(lam / 3.0, 1e-9)
        else:
            lam *= 10.0
            if lam > 1e6:
                break
    return q, float(np.linalg.norm(err))


def inverse_kinematics(
    model: RobotModel, x: ArrayLike, elbow: Elbow = "up", q_guess: ArrayLike | None = None
) -> FloatArray:
    """Joint angles placing the end point at ``x`` (3,), shape (n,) [rad].

    Raises ValueError if the point cannot be reached.
    """
    x = np.asarray(x, dtype=float)
    check = reachability(model, x[None, :])
    if not check.reachable[0]:
        raise ValueError(f"point {x.tolist()} is out of reach by {check.excess[0] * 1000:.1f} mm")
    geo = arm_geometry(model)
    if geo is not None:
        return ik_closed_form(model, geo, x[None, :], elbow)[0]
    q, res = ik_numeric(model, x, np.zeros(model.n_joints) if q_guess is None else q_guess)
    if res > 1e-8:
        raise ValueError(f"point {x.tolist()}: IK did not converge (residual {res:.2e} m)")
    return q


@dataclass(frozen=True)
class Reachability:
    reachable: NDArray[np.bool_]  # (N,)
    excess: FloatArray  # (N,) distance beyond the workspace [m] (<= 0 inside)


def reachability(model: RobotModel, x: ArrayLike) -> Reachability:
    """Which points (N, 3) the end point can reach, and by how much the others miss."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    geo = arm_geometry(model)
    if geo is not None:
        outer = geo.upper + geo.fore
        inner = abs(geo.upper - geo.fore)
        if geo.kind == "rrr":
            dist = np.linalg.norm(x - geo.shoulder, axis=1)
            off_plane = np.zeros(len(x))
        else:
            xb = (x - model.base[:3, 3]) @ model.base[:3, :3]
            dist = np.hypot(xb[:, 0], xb[:, 1])
            off_plane = np.abs(xb[:, 2])
        excess = np.maximum(dist - outer, inner - dist)
        excess = np.where(off_plane > 1e-9, np.maximum(excess, off_plane), excess)
        return Reachability(excess <= 1e-12, excess)
    excess = np.empty(len(x))
    q = np.zeros(model.n_joints)
    for k, xk in enumerate(x):
        best = np.inf
        for guess in (q, *np.random.default_rng(k).uniform(-np.pi, np.pi, (8, model.n_joints))):
            qk, res = ik_numeric(model, xk, guess)
            if res < best:
                best, q = res, qk
            if best < 1e-8:
                break
        excess[k] = best
    return Reachability(excess <= 1e-8, excess)


def project_to_workspace(model: RobotModel, x: ArrayLike, margin: float) -> FloatArray:
    """Pull a point (3,) radially onto the workspace boundary, ``margin`` inside it.

    Only for the closed-form arms, where the boundary is a sphere (or circle)
    about the shoulder; staying ``margin`` inside avoids the stretched-arm
    singularity.
    """
    x = np.asarray(x, dtype=float)
    geo = arm_geometry(model)
    if geo is None or geo.kind != "rrr":
        raise ValueError(
            "task.unreachable = 'project' is only available for RRR arms "
            "(a sphere-shaped workspace); move the waypoint instead"
        )
    v = x - geo.shoulder
    dist = np.linalg.norm(v)
    outer = geo.upper + geo.fore - margin
    if dist <= outer:
        return x.copy()
    return geo.shoulder + v * (outer / dist)
