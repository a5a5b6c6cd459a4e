"""Hybrid force/motion control: force along the surface normal, motion along the surface.

On contact segments the planned normal ``n`` (the task's ``n_d``) is under
force control and the tangent plane under motion control (the selection
``S = n n^T``, Raibert and Craig's hybrid scheme); elsewhere every direction
is under motion control::

    F_m = kp (x_d - p) + kd (xd_d - v)                          (motion, PD)
    u   = clamp(u + dt ki (f_d - f_m), +-controller.force_integral_limit)
    F_n = -(f_d + kf (f_d - f_m) + u) - dn n.v                  (force, PI + feed-forward)
    F   = (I - s n n^T) F_m + s n F_n                           (s = 1 on contact segments)

``f_m`` is the measured normal force (the surface pushes along ``+n``, so
the robot presses with ``-n``), ``f_d`` the desired one, ``dn`` damping
along the normal (active damping of the impact). The integral ``u`` [N] is
clamped (anti-windup) and restarts from zero on each contact stretch. At
rest in contact the normal force is ``f_d`` (``ki > 0``), or
``f_d (1 + kf) / (1 + kf)`` = ``f_d`` too with ``ki = 0``: the feed-forward
alone balances the plate.
"""

from __future__ import annotations

from numba import njit

from imptune.controllers.common import clamp, force_loop_inputs, state_of, store
from imptune.controllers.gains import GainLayout
from imptune.infra.numba_setup import INLINE

NAME = "hybrid"
LAYOUT = GainLayout(
    ("kp", "kd", "kf", "ki", "dn"),
    ("N/m", "N s/m", "-", "1/s", "N s/m"),
    per_axis=True,
)
LAYOUTS = (LAYOUT,)
DEFAULT_GAINS = (1000.0, 100.0, 0.5, 5.0, 100.0)
DEFAULT_P_MIN = (0.0, 0.0, 0.0, 0.0, 0.0)
DEFAULT_P_MAX = (5000.0, 300.0, 5.0, 50.0, 500.0)
DEFAULT_INTEGRAL_LIMIT = 100.0  # [N]
STATE = 1  # u [N]
READS_FORCE = True
INTEGRATES_REFERENCE_ERROR = False



@njit(**INLINE)
def normal_command(kf, ki, dn, u, f_d, f_m, vn, select, limit, dt):
    """``(u, F_n)`` after this step: the clamped integral and the force along ``n``."""
    err = f_d - f_m
    u1 = select * clamp(u + dt * ki * err, limit)
    return u1, -(f_d + kf * err + u1) - dn * vn


def plan(scenario, path, contact):
    """The integral's clamp the step reads: ``controller.force_integral_limit`` [N]."""
    return dict(force_limit=float(scenario.controller.force_integral_limit))


#: the selection at a step (1 on contact segments), the integral's clamp [N], ``dt``
step_inputs = force_loop_inputs


@njit(**INLINE)
def control(g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
    """Gains ``kp kd kf ki dn``: the motion PD, its normal part the force command where
    selected (the reference error is the task path's: no virtual trajectory); stores
    state, error and force at ``rows`` (:func:`imptune.controllers.common.store`)."""
    select, limit, dt = inputs
    nx, ny, nz = normal
    u0 = state_of(w, stride, l, rows)[0]
    kp, kd = g[l], g[stride + l]
    e0 = xd[0] - p[0]
    e1 = xd[1] - p[1]
    e2 = xd[2] - p[2]
    m0 = kp * e0 + kd * (vd[0] - v[0])
    m1 = kp * e1 + kd * (vd[1] - v[1])
    m2 = kp * e2 + kd * (vd[2] - v[2])
    vn = nx * v[0] + ny * v[1] + nz * v[2]
    u, fn_cmd = normal_command(g[2 * stride + l], g[3 * stride + l], g[4 * stride + l],
                               u0, f_d, f_m, vn, select, limit, dt)  # fmt: skip
    swap = select * (fn_cmd - (nx * m0 + ny * m1 + nz * m2))
    f = (m0 + swap * nx, m1 + swap * ny, m2 + swap * nz)
    return store(w, stride, l, rows, (u, 0.0), (e0, e1, e2), f)
