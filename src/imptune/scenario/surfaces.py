"""The surface's geometry in NumPy: depth, normal and closest point of many points at once.

The kernel evaluates the same geometry per step and rollout
(:func:`imptune.sim.laws.surface_contact`); this side serves the planner:
checking waypoints, laying a contact path onto a curved surface, and the
desired normal along the path (the force feed-forward and the virtual
trajectory act along it).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from imptune.scenario.schema import PlateSpec

FloatArray = NDArray[np.float64]


def _radial(spec: PlateSpec, x: FloatArray) -> FloatArray:
    """``x - c`` (sphere) or its part across the axis (cylinder), one row per point."""
    r = x - np.asarray(spec.center)
    if spec.shape == "cylinder":
        a = np.asarray(spec.axis)
        r = r - (r @ a)[:, None] * a[None, :]
    return r


def depth_normal(spec: PlateSpec, x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Penetration depth (> 0 inside) [m] and outward unit normal at points ``x`` (m, 3)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    if spec.shape == "plane":
        n = np.asarray(spec.normal)
        return (np.asarray(spec.point) - x) @ n, np.tile(n, (len(x), 1))
    r = _radial(spec, x)
    rho = np.linalg.norm(r, axis=1)
    if np.any(rho < 1e-9):
        raise ValueError("a point lies on the surface's centre or axis: no normal there")
    return spec.radius - rho, r / rho[:, None]


def project(
    spec: PlateSpec, x: FloatArray, xd: FloatArray, xdd: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The closest surface points of a path and their velocity and acceleration.

    ``x_s = x + depth * n`` moves each point along the normal onto the surface;
    its velocity is exact (the map's Jacobian times ``xd``: for a sphere
    ``(R / rho) (I - n n^T)``, for a cylinder the same across the axis plus the
    motion along it), its acceleration the central difference of that velocity
    at ``dt`` (one-sided at the ends). Planes need no projection.
    """
    if spec.shape == "plane":
        return x, xd, xdd
    depth, n = depth_normal(spec, x)
    xs = x + depth[:, None] * n
    rho = spec.radius - depth
    u = xd
    if spec.shape == "cylinder":
        a = np.asarray(spec.axis)
        along = (xd @ a)[:, None] * a[None, :]
        u = xd - along
    across = u - np.sum(u * n, axis=1)[:, None] * n
    vs = (spec.radius / rho)[:, None] * across
    if spec.shape == "cylinder":
        vs = vs + along
    acc = np.gradient(vs, dt, axis=0) if len(vs) > 1 else np.zeros_like(vs)
    return xs, vs, acc
