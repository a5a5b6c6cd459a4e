"""The step laws of the closed loop, each written once, on scalars.

Contact, friction and the virtual-trajectory offset. They are compiled inline into the lockstep
kernel (:mod:`imptune.sim.kernel`), where they run inside loops over the
rollouts of a batch; written branch-light on scalars, the compiler turns
those loops into SIMD code. :mod:`imptune.sim.reference` is their readable
NumPy twin, and the tests hold the two together.
"""

from __future__ import annotations

import math

from numba import njit

from imptune.numba_setup import JIT

KELVIN_VOIGT, HUNT_CROSSLEY = 0, 1
#: surface shapes (:func:`surface_contact`)
PLANE, SPHERE, CYLINDER = 0, 1, 2
#: Penetration [m] below which the plate does not push. A task that starts on
#: the surface has a depth of +-1e-16 m from rounding alone, and Kelvin-Voigt
#: damping turns that sign into a force step of ``c * rate``; 1 pm is far
#: above rounding and far below any physical deflection (k = 1e6 N/m: 1 uN).
CONTACT_DEPTH_TOL = 1e-12

_INLINE = {**JIT, "inline": "always"}


@njit(**_INLINE)
def surface_contact(shape, geometry, p0, p1, p2):
    """Penetration depth [m] and outward unit normal of the surface at the end point.

    ``geometry`` is ``(nx, ny, nz, offset, cx, cy, cz, ax, ay, az, radius)``:

    - PLANE ``n . x = offset``: depth ``offset - n . p``, normal ``n``;
    - SPHERE of centre ``c``: the closest surface point lies along ``p - c``,
      depth ``radius - |p - c|``, normal ``(p - c) / |p - c|``;
    - CYLINDER of axis ``c + s a`` (``a`` unit): the same with ``p - c``
      less its part along ``a``.

    Exact for all three (the closest point of a sphere or cylinder is on the
    radial line). Sphere and cylinder are pushed on from outside. ``shape``
    is a compile-time constant in the kernel, so only one branch is compiled.
    """
    nx, ny, nz, offset, cx, cy, cz, ax, ay, az, radius = geometry
    if shape == PLANE:
        return offset - (nx * p0 + ny * p1 + nz * p2), nx, ny, nz
    r0 = p0 - cx
    r1 = p1 - cy
    r2 = p2 - cz
    if shape == CYLINDER:
        along = r0 * ax + r1 * ay + r2 * az
        r0 = r0 - along * ax
        r1 = r1 - along * ay
        r2 = r2 - along * az
    # abs() lets the compiler use the SIMD square root (a sum of squares is >= 0)
    rho = math.sqrt(abs(r0 * r0 + r1 * r1 + r2 * r2))
    inv = 1.0 / rho if rho > 0.0 else 0.0
    return radius - rho, r0 * inv, r1 * inv, r2 * inv


@njit(**_INLINE)
def normal_force(model, k, c, expo, depth, rate):
    """Plate force along the normal [N] at penetration ``depth`` [m] and its rate [m/s].

    Kelvin-Voigt ``k d + c dd`` or Hunt-Crossley ``k d^p (1 + c dd)``, zero out
    of contact (``d <= CONTACT_DEPTH_TOL``) and never pulling.
    """
    if model == KELVIN_VOIGT:
        f = k * depth + c * rate
    else:
        f = k * max(depth, 0.0) ** expo * (1.0 + c * rate)
    return f if ((depth > CONTACT_DEPTH_TOL) & (f > 0.0)) else 0.0


@njit(**_INLINE)
def friction_scale(fn, mu, v_eps, t0, t1, t2):
    """Factor ``s`` of the friction force ``s v_t`` against the tangential velocity.

    Coulomb friction ``-mu f_n v_t / sqrt(|v_t|^2 + v_eps^2)``, smoothed below
    ``v_eps`` so the explicit step does not chatter; zero when ``mu = 0``.
    """
    return -mu * fn / math.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + v_eps * v_eps)


@njit(**_INLINE)
def plate_deflection(model, k, expo, force):
    """Penetration [m] at which the plate pushes back with a steady ``force`` [N].

    ``F / k`` (Kelvin-Voigt) or ``(F / k)^(1/p)`` (Hunt-Crossley); zero for no force.
    """
    if force <= 0.0:
        return 0.0
    if model == KELVIN_VOIGT:
        return force / k
    return (force / k) ** (1.0 / expo)


@njit(**_INLINE)
def virtual_offset(deflection, force, kn):
    """How far below the surface to aim so the steady push equals ``force`` [m].

    The plate's own ``deflection`` at that force (:func:`plate_deflection`)
    plus the controller's spring along the normal, ``F / k_n``; zero for no
    force (written without an early return, so the lane loop stays SIMD).
    """
    return deflection + (force / kn if kn > 0.0 else 0.0)
