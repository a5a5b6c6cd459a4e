"""Mass properties of simple link shapes, expressed in the link's D-H frame."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def previous_origin_in_frame(a: float, alpha: float, d: float) -> NDArray[np.float64]:
    """Origin of D-H frame ``i-1`` seen from frame ``i``, ``-(R^T t)``.

    Independent of the joint angle: ``[-a, -d sin(alpha), -d cos(alpha)]``.
    """
    return np.array([-a, -d * np.sin(alpha), -d * np.cos(alpha)])


def rod(
    a: float, alpha: float, d: float, mass: float, radius: float = 0.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """COM and inertia (about the COM, in frame ``i``) of a uniform rod link.

    The rod joins the origins of D-H frames ``i-1`` and ``i``; this is the
    paper's eq. 3 (centre of mass at mid-link). ``radius = 0`` is a slender rod
    (no inertia about its own axis); ``radius > 0`` a solid cylinder.

    Returns
    -------
    com : (3,) [m]
    inertia : (3, 3) [kg m^2]
    """
    start = previous_origin_in_frame(a, alpha, d)
    length = float(np.linalg.norm(start))
    com = start / 2.0
    if length == 0.0:
        u = np.array([0.0, 0.0, 1.0])
    else:
        u = -start / length
    transverse = mass * (length**2 / 12.0 + radius**2 / 4.0)
    axial = mass * radius**2 / 2.0
    P = np.outer(u, u)
    inertia = transverse * (np.eye(3) - P) + axial * P
    return com, inertia


def add_point_mass(
    mass: float,
    com: NDArray[np.float64],
    inertia: NDArray[np.float64],
    point_mass: float,
    point: NDArray[np.float64],
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """A body with a point mass ``point_mass`` at ``point`` rigidly attached.

    Everything in one frame: ``com`` and ``point`` [m], ``inertia`` about ``com``
    [kg m^2]. The new inertia is about the new centre of mass (parallel axes).

    Returns
    -------
    mass : [kg]
    com : (3,) [m]
    inertia : (3, 3) [kg m^2]
    """
    total = mass + point_mass
    if total == 0.0:
        return 0.0, np.array(com, dtype=float), np.array(inertia, dtype=float)
    com = np.asarray(com, dtype=float)
    point = np.asarray(point, dtype=float)
    new_com = (mass * com + point_mass * point) / total

    def shift(m: float, r: NDArray[np.float64]) -> NDArray[np.float64]:
        return m * (float(r @ r) * np.eye(3) - np.outer(r, r))

    new_inertia = (
        np.asarray(inertia, dtype=float)
        + shift(mass, com - new_com)
        + shift(point_mass, point - new_com)
    )
    return total, new_com, new_inertia
