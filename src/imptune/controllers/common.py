"""Scalar helpers the control laws share, compiled inline into each law's step."""

from __future__ import annotations

from numba import njit

from imptune.infra.numba_setup import INLINE


@njit(**INLINE)
def clamp(x, limit):
    """``x`` held within ``[-limit, limit]`` (written as selects: the lane loop stays SIMD)."""
    x = -limit if x < -limit else x
    return limit if x > limit else x


@njit(**INLINE)
def smoothstep(x):
    """``3 x^2 - 2 x^3`` on [0, 1], 0 below and 1 above (C1: no jump in the gains' rate)."""
    x = 0.0 if x < 0.0 else x
    x = 1.0 if x > 1.0 else x
    return x * x * (3.0 - 2.0 * x)


@njit(**INLINE)
def virtual_offset(deflection, force, kn):
    """How far below the surface to aim so the steady push equals ``force`` [m].

    The plate's own ``deflection`` at that force
    (:func:`imptune.sim.laws.plate_deflection`, planned) plus the controller's
    spring along the normal, ``F / k_n``; zero for no force (written without
    an early return, so the lane loop stays SIMD).
    """
    return deflection + (force / kn if kn > 0.0 else 0.0)


@njit(**INLINE)
def store(w, stride, l, rows, state, e, f):
    """A law's state (two rows), reference error and force into ``w`` at
    ``rows = (E, FI, INTEG, LS)`` (row ``r`` of lane ``l`` at ``w[r * stride + l]``);
    returns the force."""
    E, FI, _, LS = rows
    w[LS * stride + l] = state[0]
    w[(LS + 1) * stride + l] = state[1]
    w[E * stride + l] = e[0]
    w[(E + 1) * stride + l] = e[1]
    w[(E + 2) * stride + l] = e[2]
    w[FI * stride + l] = f[0]
    w[(FI + 1) * stride + l] = f[1]
    w[(FI + 2) * stride + l] = f[2]
    return f


@njit(**INLINE)
def integral_of(w, stride, l, rows):
    """The lane's integral of the error, rows ``INTEG`` of ``rows = (E, FI, INTEG, LS)``."""
    INTEG = rows[2]
    return (w[INTEG * stride + l], w[(INTEG + 1) * stride + l], w[(INTEG + 2) * stride + l])


@njit(**INLINE)
def state_of(w, stride, l, rows):
    """The lane's law state, the two rows ``LS`` of ``rows = (E, FI, INTEG, LS)``."""
    LS = rows[3]
    return w[LS * stride + l], w[(LS + 1) * stride + l]


@njit(**INLINE)
def force_loop_inputs(controller, s, dt):
    """A force loop's step inputs at step ``s``: the selection (1 on contact segments),
    its integrator's clamp (``ControllerData.force_limit``) and ``dt``."""
    return controller.selection[s], controller.force_limit, dt
