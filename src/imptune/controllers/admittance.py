"""Admittance control: a virtual mass-spring-damper on the normal force error.

The convention of ros2_control's ``admittance_controller``
(https://control.ros.org/rolling/doc/ros2_controllers/admittance_controller/doc/userdoc.html):
the measured force drives a virtual mass-spring-damper whose position offsets
the reference of an inner position loop. Here it acts along the planned
surface normal ``n`` (the task's ``n_d``), driven by the measured normal
force ``f_m`` less the desired one ``f_d``; ``z`` > 0 is away from the surface::

    m_a z'' + d_a z' + k_a z = f_m - f_d

integrated once per control step (``dt``) by semi-implicit Euler, as the
controller would run it (acceleration, then velocity, then position). The
inner loop is a Cartesian PD on the shifted reference, with the task's
force feed-forward (eq. 16) and the virtual trajectory's offset as the
impedance law has them (the offset computed with ``kp``)::

    x_c = x_d - off n + z n,   F = kp (x_c - p) + kd (xd_d + z' n - v) + F_ff

At rest on a Kelvin-Voigt plate of stiffness ``k_s`` the normal force is
``f_d`` exactly with the virtual trajectory, and
``f_d (1 + kp/k_a) / (1 + kp/k_a + kp/k_s)`` with the feed-forward
(``k_a = 0``: ``f_d``).
"""

from __future__ import annotations

from numba import njit

from imptune.controllers.common import state_of, store, virtual_offset
from imptune.controllers.gains import GainLayout
from imptune.infra.numba_setup import INLINE

NAME = "admittance"
LAYOUT = GainLayout(
    ("m_a", "d_a", "k_a", "kp", "kd"),
    ("kg", "N s/m", "N/m", "N/m", "N s/m"),
    per_axis=True,
    positive=("m_a",),
)
LAYOUTS = (LAYOUT,)
DEFAULT_GAINS = (2.0, 400.0, 200.0, 2000.0, 100.0)
DEFAULT_P_MIN = (0.5, 0.0, 0.0, 0.0, 0.0)
DEFAULT_P_MAX = (20.0, 1000.0, 5000.0, 5000.0, 300.0)
STATE = 2  # z [m], z' [m/s]
READS_FORCE = True
INTEGRATES_REFERENCE_ERROR = False



@njit(**INLINE)
def step(m_a, d_a, k_a, z, zd, force_error, dt):
    """The virtual mass one control step on: ``(z, z')`` after it."""
    acc = (force_error - d_a * zd - k_a * z) / m_a
    zd1 = zd + dt * acc
    return z + dt * zd1, zd1


@njit(**INLINE)
def step_inputs(controller, s, dt):
    """The control period [s]: the virtual mass steps once per step."""
    return dt


@njit(**INLINE)
def control(g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
    """Gains ``m_a d_a k_a kp kd``: the virtual mass's step, then the inner PD on its
    reference; stores state, error and force at ``rows``
    (:func:`imptune.controllers.common.store`)."""
    nx, ny, nz = normal
    z0, zd0 = state_of(w, stride, l, rows)
    z, zd = step(g[l], g[stride + l], g[2 * stride + l], z0, zd0, f_m - f_d, inputs)
    kp, kd = g[3 * stride + l], g[4 * stride + l]
    off = virtual_offset(vt[0], vt[1], kp) - z
    e0 = (xd[0] - off * nx) - p[0]
    e1 = (xd[1] - off * ny) - p[1]
    e2 = (xd[2] - off * nz) - p[2]
    f0 = kp * e0 + kd * ((vd[0] + zd * nx) - v[0]) + ff[0]
    f1 = kp * e1 + kd * ((vd[1] + zd * ny) - v[1]) + ff[1]
    f2 = kp * e2 + kd * ((vd[2] + zd * nz) - v[2]) + ff[2]
    return store(w, stride, l, rows, (z, zd), (e0, e1, e2), (f0, f1, f2))
