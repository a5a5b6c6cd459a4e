"""Variable impedance: the paper's law with a gain schedule per task segment.

Each segment ``j`` (1-based in names, as ``<metric>_seg<j>``) has its own
scalar ``k_j, b_j, i_j``; the gains the impedance law
(:mod:`imptune.controllers.impedance`) uses at time ``t`` in segment ``j``
are::

    g(t) = g_{j-1} + s((t - T_j) / tau_j) (g_j - g_{j-1})      (j >= 2)
    g(t) = g_1                                                   (j = 1)

with ``T_j`` the segment's start, ``s`` the smoothstep ``3x^2 - 2x^3``
clamped to [0, 1] and ``tau_j = min(controller.transition, duration_j)``:
the blend starts at the boundary and ends ``transition`` seconds into the
new segment (a segment shorter than that blends over its whole length, so
two blends never overlap). ``transition = 0`` switches at the boundary.
During ``task.final_hold`` the last segment's gains hold. The tuned vector
is ``k1 b1 i1 k2 b2 i2 ...`` (3 per segment); 3 values in a file mean the
same gains on every segment.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from imptune.controllers.common import integral_of, smoothstep, store
from imptune.controllers.gains import SCALAR
from imptune.controllers.impedance import shifted_force
from imptune.infra.numba_setup import INLINE

NAME = "variable-impedance"
PER_SEGMENT = SCALAR
DEFAULT_GAINS = (238.84, 49.62, 10.66)  # per segment: the impedance law's
DEFAULT_P_MIN = (0.0, 0.0, 0.0)
DEFAULT_P_MAX = (250.0, 50.0, 20.0)
DEFAULT_TRANSITION = 0.1  # [s]
STATE = 0
READS_FORCE = False
GAINS_PER_SEGMENT = True  # defaults and bounds are one segment's, repeated for each
INTEGRATES_REFERENCE_ERROR = False



def layouts(n_segments: int):
    """The tuned layout (3 per segment) and, for files, one (k, b, i) for all segments."""
    return (PER_SEGMENT.tiled(n_segments), SCALAR) if n_segments > 1 else (SCALAR,)


def expand(gains: list[float], n_segments: int) -> list[float]:
    """3 values (one schedule for all) -> 3 per segment; 3 per segment as given."""
    return list(gains) * n_segments if len(gains) == 3 else list(gains)


@njit(**INLINE)
def blended(ga, gb, beta):
    """The gain ``beta`` of the way from ``ga`` to ``gb``."""
    return ga + beta * (gb - ga)


@njit(**INLINE)
def step_inputs(controller, s, dt):
    """The schedule at step ``s``: the segment blended from, the one blended to, how far."""
    return controller.blend_from[s], controller.blend_to[s], controller.blend[s]


@njit(**INLINE)
def control(g, w, stride, l, rows, xd, vd, ff, vt, normal, f_d, p, v, f_m, inputs):
    """The impedance law with the blend of two segments' ``k, b, i`` (``inputs``); stores
    state, error and force at ``rows`` (:func:`imptune.controllers.common.store`)."""
    a, b, beta = inputs
    k = blended(g[3 * a * stride + l], g[3 * b * stride + l], beta)
    bd = blended(g[(3 * a + 1) * stride + l], g[(3 * b + 1) * stride + l], beta)
    ki = blended(g[(3 * a + 2) * stride + l], g[(3 * b + 2) * stride + l], beta)
    integral = integral_of(w, stride, l, rows)
    e, f = shifted_force(k, bd, ki, 0.0, integral, xd, vd, ff, vt, normal, p, v)
    return store(w, stride, l, rows, (0.0, 0.0), e, f)


def plan(scenario, path, contact):
    """The schedule's per-step arrays (``ControllerData.blend_from, blend_to, blend``)."""
    durations = [s.duration for s in scenario.task.segments]
    a, b, beta = schedule(durations, path.t, path.segment, scenario.controller.transition)
    return dict(
        blend_from=np.ascontiguousarray(a),
        blend_to=np.ascontiguousarray(b),
        blend=np.ascontiguousarray(beta, dtype=float),
    )


def schedule(durations, t, segment, transition):
    """Per step: the segment blended from, the one blended to, and how far (S,) x 3.

    ``segment`` is the step's segment index (``len(durations)`` in the final
    hold), ``t`` the step's time [s].
    """
    durations = np.asarray(durations, dtype=float)
    m = len(durations)
    seg = np.minimum(np.asarray(segment), m - 1)
    start = np.concatenate([[0.0], np.cumsum(durations)])[seg]
    tau = np.minimum(transition, durations[seg])
    x = np.where(tau > 0.0, (np.asarray(t) - start) / np.where(tau > 0.0, tau, 1.0), 1.0)
    x = np.where(np.asarray(segment) >= m, 1.0, x)  # final hold: the last segment's gains
    beta = np.array([smoothstep.py_func(float(v)) for v in x])
    a = np.where(seg > 0, seg - 1, 0).astype(np.int64)
    return a, seg.astype(np.int64), np.where(seg > 0, beta, 1.0)


def reference_gains(gains, durations, t, transition):
    """``(k, b, i)`` at time ``t`` from the definition above (NumPy, for the reference)."""
    g = np.asarray(gains, dtype=float).reshape(-1, 3)
    ends = np.cumsum(durations)
    j = int(np.searchsorted(ends, t + 1e-12, side="right"))  # the segment t is in
    if j >= len(durations):
        return g[-1]
    if j == 0:
        return g[0]
    start = ends[j - 1]
    tau = min(transition, durations[j])
    x = 1.0 if tau <= 0 else min(max((t - start) / tau, 0.0), 1.0)
    s = x * x * (3 - 2 * x)
    return g[j - 1] + s * (g[j] - g[j - 1])
