"""Explicit force tracking: impedance plus an outer PI loop on the normal force error.

The outer loop moves the impedance law's reference along the planned normal
``n`` (the task's ``n_d``) into the surface while the measured normal force
``f_m`` is below the desired ``f_d``, on contact segments only (``s = 1``)::

    u     = s clamp(u + dt ki (f_d - f_m), +-controller.force_shift_limit)
    delta = s (kf (f_d - f_m) + u)
    x_r   = x_d - (off + delta) n
    F     = k (x_r - p) + b (xd_d - v) + i int(x_r - p) dt + F_ff

with the scalar impedance ``k, b, i`` (:mod:`imptune.controllers.impedance`),
the virtual trajectory's ``off`` and the eq. 16 feed-forward ``F_ff``. The
integral part ``u`` [m] is clamped (anti-windup: it stops growing at the
limit and comes back as soon as the error changes sign) and restarts from
zero on each contact stretch. Unlike the impedance law, the position
integral acts on the reference error ``x_r - p``: on the task-path error it
would fight the force loop along the normal (both integrating, neither at
rest). At rest in contact the normal force is ``f_d`` (``ki > 0``).
"""

from __future__ import annotations

from numba import njit

from imptune.controllers.common import clamp, force_loop_inputs, integral_of, state_of, store
from imptune.controllers.gains import GainLayout
from imptune.controllers.impedance import shifted_force
from imptune.infra.numba_setup import INLINE

NAME = "force-tracking"
LAYOUT = GainLayout(
    ("k", "b", "i", "kf", "ki"),
    ("N/m", "N s/m", "N/(m s)", "m/N", "m/(N s)"),
    per_axis=True,
)
LAYOUTS = (LAYOUT,)
DEFAULT_GAINS = (238.84, 49.62, 10.66, 2.0e-3, 2.0e-2)
DEFAULT_P_MIN = (0.0, 0.0, 0.0, 0.0, 0.0)
DEFAULT_P_MAX = (250.0, 50.0, 20.0, 0.01, 0.1)
DEFAULT_SHIFT_LIMIT = 0.1  # [m]
STATE = 1  # u [m]
READS_FORCE = True
INTEGRATES_REFERENCE_ERROR = True  # the position integral acts on x_r - p



@njit(**INLINE)
def shift(kf, ki, u, f_d, f_m, select, limit, dt):
    """``(u, delta)`` after this step: the clamped integral and the reference's shift [m]."""
    err = f_d - f_m
    u1 = select * clamp(u + dt * ki * err, limit)
    return u1, select * (kf * err + u1)


def plan(scenario, path, contact):
    """The shift's clamp the step reads: ``controller.force_shift_limit`` [m]."""
    return dict(force_limit=float(scenario.controller.force_shift_limit))


#: the selection at a step (1 on contact segments), the shift's clamp [m], ``dt``
step_inputs = force_loop_inputs


@njit(**INLINE)
def control(g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
    """Gains ``k b i kf ki``: the impedance law on the reference shifted by the force loop;
    stores state, error and force at ``rows`` (:func:`imptune.controllers.common.store`)."""
    select, limit, dt = inputs
    u0 = state_of(w, stride, l, rows)[0]
    u, delta = shift(g[3 * stride + l], g[4 * stride + l], u0, f_d, f_m, select, limit, dt)
    integral = integral_of(w, stride, l, rows)
    e, f = shifted_force(g[l], g[stride + l], g[2 * stride + l], delta, integral, xd, vd, ff,
                         vt, normal, p, v)  # fmt: skip
    return store(w, stride, l, rows, (u, 0.0), e, f)
