"""A control law written outside the package, for tests/test_law_plugin.py.

A Cartesian PD on the reference error, with the task's force feed-forward
and the virtual trajectory's offset: the impedance law without its integral,
``F = kp (x_r - p) + kd (xd_d - v) + F_ff``, the same ``kp, kd`` on every axis.
Registered with :func:`imptune.controllers.register`, it runs in the kernel,
the NumPy reference and the MuJoCo loop.
"""

from __future__ import annotations

from numba import njit

from imptune.controllers.common import store, virtual_offset
from imptune.controllers.gains import GainLayout
from imptune.infra.numba_setup import INLINE

NAME = "pd"
LAYOUTS = (GainLayout(("kp", "kd"), ("N/m", "N s/m"), per_axis=True),)
DEFAULT_GAINS = (238.84, 49.62)
DEFAULT_P_MIN = (0.0, 0.0)
DEFAULT_P_MAX = (250.0, 50.0)
STATE = 0
READS_FORCE = False
INTEGRATES_REFERENCE_ERROR = False


@njit(**INLINE)
def step_inputs(controller, s, dt):
    return 0.0


@njit(**INLINE)
def control(g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
    kp, kd = g[l], g[stride + l]
    off = virtual_offset(vt[0], vt[1], kp)
    e = ((xd[0] - off * normal[0]) - p[0], (xd[1] - off * normal[1]) - p[1],
         (xd[2] - off * normal[2]) - p[2])  # fmt: skip
    f = (kp * e[0] + kd * (vd[0] - v[0]) + ff[0], kp * e[1] + kd * (vd[1] - v[1]) + ff[1],
         kp * e[2] + kd * (vd[2] - v[2]) + ff[2])  # fmt: skip
    return store(w, stride, l, rows, (0.0, 0.0), e, f)
