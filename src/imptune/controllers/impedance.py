"""The paper's PID impedance law (eqs. 12, 16), the default ``controller.law``.

Per axis ``F = k e + b ed + i int(x_d - p) dt + F_ff`` with the reference
error ``e = x_r - p`` (``x_r`` is the virtual trajectory's reference, else
``x_d``), ``ed = xd_d - v`` and the eq. 16 force feed-forward ``F_ff``; the
gains ``k, b, i`` are the same on every axis (3 values) or per axis (9).
Its step (:func:`control`) is the one the kernel inlines, the NumPy
reference and the MuJoCo loop call (docs/controllers.md, "A law's step").
"""

from __future__ import annotations

import numpy as np
from numba import njit

from imptune.controllers.common import virtual_offset
from imptune.controllers.gains import PER_AXIS, SCALAR
from imptune.infra.numba_setup import INLINE

NAME = "impedance"
LAYOUTS = (SCALAR, PER_AXIS)
DEFAULT_GAINS = (238.84, 49.62, 10.66)  # the paper's Table 4 initial gains
DEFAULT_P_MIN = (0.0, 0.0, 0.0)  # the paper's Table 3 box
DEFAULT_P_MAX = (250.0, 50.0, 20.0)
STATE = 0  # no state beyond the integral every law has
READS_FORCE = False
INTEGRATES_REFERENCE_ERROR = False  # the integral is of the task path's error



@njit(**INLINE)
def axis_force(k, b, i, e, ed, integral, ff):
    """One axis of eq. 12 + eq. 16 [N] (the kernel's order of operations)."""
    return k * e + b * ed + i * integral + ff


@njit(**INLINE)
def step_inputs(controller, s, dt):
    """What the step reads of the plan's ``ControllerData`` at step ``s``: nothing."""
    return 0.0


@njit(**INLINE)
def control(g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
    """Eqs. 12, 16 with per-axis gains ``kx ky kz bx by bz ix iy iz`` (gain ``j`` at
    ``g[j * stride + l]``): the reference error into rows ``E``, the force into ``FI``,
    of ``rows = (E, FI, INTEG, LS)`` (row ``r`` of lane ``l`` at ``w[r * stride + l]``);
    returns the force. (The error is stored before the force is summed: the order
    the kernel has always had, which its fused multiply-adds depend on.)"""
    E, FI, INTEG, _ = rows
    nx, ny, nz = normal
    kn = g[l] * nx * nx + g[stride + l] * ny * ny + g[2 * stride + l] * nz * nz
    off = virtual_offset(vt[0], vt[1], kn)
    e0 = (xd[0] - off * nx) - p[0]
    e1 = (xd[1] - off * ny) - p[1]
    e2 = (xd[2] - off * nz) - p[2]
    w[E * stride + l] = e0
    w[(E + 1) * stride + l] = e1
    w[(E + 2) * stride + l] = e2
    f0 = (g[l] * e0 + g[3 * stride + l] * (vd[0] - v[0])
          + g[6 * stride + l] * w[INTEG * stride + l] + ff[0])  # fmt: skip
    f1 = (g[stride + l] * e1 + g[4 * stride + l] * (vd[1] - v[1])
          + g[7 * stride + l] * w[(INTEG + 1) * stride + l] + ff[1])  # fmt: skip
    f2 = (g[2 * stride + l] * e2 + g[5 * stride + l] * (vd[2] - v[2])
          + g[8 * stride + l] * w[(INTEG + 2) * stride + l] + ff[2])  # fmt: skip
    w[FI * stride + l] = f0
    w[(FI + 1) * stride + l] = f1
    w[(FI + 2) * stride + l] = f2
    return f0, f1, f2


@njit(**INLINE)
def shifted_force(k, b, i, shift, integral, xd, vd, ff, vt, normal, p, v):
    """One ``k, b, i`` on every axis, the reference moved ``shift`` further along
    ``-normal``: the reference error and the force (variable impedance, force tracking)."""
    nx, ny, nz = normal
    off = virtual_offset(vt[0], vt[1], k) + shift
    e0 = (xd[0] - off * nx) - p[0]
    e1 = (xd[1] - off * ny) - p[1]
    e2 = (xd[2] - off * nz) - p[2]
    f0 = axis_force(k, b, i, e0, vd[0] - v[0], integral[0], ff[0])
    f1 = axis_force(k, b, i, e1, vd[1] - v[1], integral[1], ff[1])
    f2 = axis_force(k, b, i, e2, vd[2] - v[2], integral[2], ff[2])
    return (e0, e1, e2), (f0, f1, f2)


def normal_stiffness(k: np.ndarray, normal: np.ndarray) -> float:
    """The controller's spring along ``normal`` [N/m] (``n^T K n``), for the virtual trajectory."""
    return float(normal @ (k * normal))
