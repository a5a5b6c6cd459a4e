"""The step laws of the closed loop, each written once, on scalars.

Contact, friction and the virtual-trajectory offset. They are compiled inline into the lockstep
kernel (:mod:`imptune.sim.kernel`), where they run inside loops over the
rollouts of a batch; written branch-light on scalars, the compiler turns
those loops into SIMD code. :mod:`imptune.sim.reference` is their readable
NumPy twin, and the tests hold the two together.
"""

from __future__ import annotations

import math

from numba import njit, types
from numba.extending import overload

from imptune.infra.numba_setup import INLINE, JIT

KELVIN_VOIGT, HUNT_CROSSLEY = 0, 1
#: surface shapes (:func:`surface_contact`)
PLANE, SPHERE, CYLINDER, HEIGHTMAP = 0, 1, 2, 3
#: Newton steps of the closest point on a height map from the vertical
#: projection: the error squares at each; 5 take depths of 4 mm on slopes of
#: up to 67 deg to rounding (4 leave 1e-11 m; tests/test_heightmap.py)
HEIGHTMAP_NEWTON_STEPS = 5
#: Penetration [m] below which the plate does not push. A task that starts on
#: the surface has a depth of +-1e-16 m from rounding alone, and Kelvin-Voigt
#: damping turns that sign into a force step of ``c * rate``; 1 pm is far
#: above rounding and far below any physical deflection (k = 1e6 N/m: 1 uN).
CONTACT_DEPTH_TOL = 1e-12



@njit(**INLINE)
def catmull_rom(t):
    """Weights of the nodes ``-1, 0, 1, 2`` at ``t`` in [0, 1], and their first and second
    derivatives in ``t``: the cubic Catmull-Rom spline, C1, exact on straight lines."""
    t2 = t * t
    t3 = t2 * t
    w = (0.5 * (-t3 + 2.0 * t2 - t), 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
         0.5 * (-3.0 * t3 + 4.0 * t2 + t), 0.5 * (t3 - t2))  # fmt: skip
    d = (0.5 * (-3.0 * t2 + 4.0 * t - 1.0), 0.5 * (9.0 * t2 - 10.0 * t),
         0.5 * (-9.0 * t2 + 8.0 * t + 1.0), 0.5 * (3.0 * t2 - 2.0 * t))  # fmt: skip
    s = (0.5 * (-6.0 * t + 4.0), 0.5 * (18.0 * t - 10.0), 0.5 * (-18.0 * t + 8.0),
         0.5 * (6.0 * t - 2.0))  # fmt: skip
    return w, d, s


@njit(**INLINE)
def _cell(g, nodes):
    """Cell index and local coordinate of grid coordinate ``g``; 0 outside (level there)."""
    # selects that send NaN (a diverged lane) to the edge: no index from garbage
    g = g if g > -1.0 else -1.0
    g = g if g < nodes else float(nodes)
    i = min(max(math.floor(g), 0), nodes - 2)
    t = g - i
    inside = (t >= 0.0) & (t <= 1.0)
    return i, min(max(t, 0.0), 1.0), 1.0 if inside else 0.0


@njit(**INLINE)
def heightmap_height(heights, grid, x, y):
    """Height ``h`` of the map at ``(x, y)`` and ``h_x, h_y, h_xx, h_xy, h_yy``.

    ``heights`` is the (ny + 2, nx + 2) grid padded with one node of linear
    extrapolation on every side; ``grid`` is ``(x0, y0, z0, dx, dy)``, node
    ``(j, i)`` standing at ``(x0 + i dx, y0 + j dy)``. Bicubic Catmull-Rom
    between the nodes; beyond the grid the surface continues level with its
    edge (zero slope across it).
    """
    x0, y0, z0, dx, dy = grid
    ny, nx = heights.shape[0] - 2, heights.shape[1] - 2
    i, tx, inx = _cell((x - x0) / dx, nx)
    j, ty, iny = _cell((y - y0) / dy, ny)
    wx, dwx, swx = catmull_rom(tx)
    wy, dwy, swy = catmull_rom(ty)
    h = hx = hy = hxx = hxy = hyy = 0.0
    for b in range(4):
        for a in range(4):
            f = heights[j + b, i + a]
            h += wy[b] * wx[a] * f
            hx += wy[b] * dwx[a] * f
            hy += dwy[b] * wx[a] * f
            hxx += wy[b] * swx[a] * f
            hxy += dwy[b] * dwx[a] * f
            hyy += swy[b] * wx[a] * f
    hx *= inx / dx
    hy *= iny / dy
    return (z0 + h, hx, hy, hxx * inx / (dx * dx), hxy * inx * iny / (dx * dy),
            hyy * iny / (dy * dy))  # fmt: skip


@njit(**INLINE)
def heightmap_contact(heights, grid, p0, p1, p2):
    """Depth [m] below the height map (its closest point) and the outward normal there.

    Inside means below the map, ``p2 < h(p0, p1)``, decided exactly. The
    closest surface point ``(u, v, h(u, v))`` is found by Newton's method on
    ``|p - s(u, v)|^2`` from the vertical projection; the depth is
    ``n . (s - p)``, never more than the vertical depth (a safeguard should
    Newton stray). Outside, the depth is the vertical one (negative).
    """
    h, hx, hy, _, _, _ = heightmap_height(heights, grid, p0, p1)
    vertical = h - p2
    u = p0
    v = p1
    for _ in range(HEIGHTMAP_NEWTON_STEPS):
        h, hx, hy, hxx, hxy, hyy = heightmap_height(heights, grid, u, v)
        r = h - p2
        g0 = (u - p0) + r * hx
        g1 = (v - p1) + r * hy
        a = 1.0 + hx * hx + r * hxx
        b = hx * hy + r * hxy
        c = 1.0 + hy * hy + r * hyy
        det = a * c - b * b
        det = det if det != 0.0 else 1.0
        u -= (c * g0 - b * g1) / det
        v -= (a * g1 - b * g0) / det
    h, hx, hy, _, _, _ = heightmap_height(heights, grid, u, v)
    inv = 1.0 / math.sqrt(1.0 + hx * hx + hy * hy)
    nx, ny, nz = -hx * inv, -hy * inv, inv
    depth = nx * (u - p0) + ny * (v - p1) + nz * (h - p2)
    depth = min(depth, vertical) if vertical > 0.0 else vertical
    return depth, nx, ny, nz


def map_contact(heights, grid, p0, p1, p2):
    """:func:`heightmap_contact` where ``heights`` is a map (2-D), a stub otherwise.

    Chosen by the type of ``heights`` when the kernel is typed: a plan without a
    height map holds a 1-D placeholder, so its kernel never types or compiles the
    map's Newton iteration (which doubled every kernel's first compile when it
    was only a branch folded away later).
    """
    # as plain Python (numba_setup.python_twin of surface_contact): the map's own function
    return heightmap_contact(heights, grid, p0, p1, p2)


@overload(map_contact, jit_options=JIT, inline="always")
def _map_contact(heights, grid, p0, p1, p2):
    if isinstance(heights, types.Array) and heights.ndim == 2:

        def on_the_map(heights, grid, p0, p1, p2):
            return heightmap_contact(heights, grid, p0, p1, p2)

        return on_the_map

    def no_map(heights, grid, p0, p1, p2):
        return -1.0, 0.0, 0.0, 1.0

    return no_map


@njit(**INLINE)
def surface_contact(shape, geometry, heights, p0, p1, p2):
    """Penetration depth [m] and outward unit normal of the surface at the end point.

    ``geometry`` is ``(nx, ny, nz, offset, cx, cy, cz, ax, ay, az, radius,
    x0, y0, z0, dx, dy)``:

    - PLANE ``n . x = offset``: depth ``offset - n . p``, normal ``n``;
    - SPHERE of centre ``c``: the closest surface point lies along ``p - c``,
      depth ``radius - |p - c|``, normal ``(p - c) / |p - c|``;
    - CYLINDER of axis ``c + s a`` (``a`` unit): the same with ``p - c``
      less its part along ``a``;
    - HEIGHTMAP ``z = h(x, y)`` on the grid ``(x0, y0, z0, dx, dy)`` of
      ``heights`` (:func:`heightmap_contact`; 1-D for the other shapes, see
      :func:`map_contact`), pushed on from above.

    Exact for all four (the closest point of a sphere or cylinder is on the
    radial line; a height map's is Newton's to rounding). Sphere and cylinder
    are pushed on from outside. ``shape`` is a compile-time constant in the
    kernel, so only one branch is compiled.
    """
    nx, ny, nz, offset, cx, cy, cz, ax, ay, az, radius, x0, y0, z0, dx, dy = geometry
    if shape == PLANE:
        return offset - (nx * p0 + ny * p1 + nz * p2), nx, ny, nz
    if shape == HEIGHTMAP:
        return map_contact(heights, (x0, y0, z0, dx, dy), p0, p1, p2)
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


@njit(**INLINE)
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


@njit(**INLINE)
def normal_slope(model, k, c, expo, depth, rate):
    """``d f / d depth`` of :func:`normal_force` in contact [N/m]: ``k`` (Kelvin-Voigt)
    or ``p k d^(p-1) (1 + c dd)`` (Hunt-Crossley)."""
    if model == KELVIN_VOIGT:
        return k
    return expo * k * depth ** (expo - 1.0) * (1.0 + c * rate)


@njit(**INLINE)
def friction_scale(fn, mu, v_eps, t0, t1, t2):
    """Factor ``s`` of the friction force ``s v_t`` against the tangential velocity.

    Coulomb friction ``-mu f_n v_t / sqrt(|v_t|^2 + v_eps^2)``, smoothed below
    ``v_eps`` so the explicit step does not chatter; zero when ``mu = 0``.
    """
    return -mu * fn / math.sqrt(t0 * t0 + t1 * t1 + t2 * t2 + v_eps * v_eps)


@njit(**INLINE)
def plate_deflection(model, k, expo, force):
    """Penetration [m] at which the plate pushes back with a steady ``force`` [N].

    ``F / k`` (Kelvin-Voigt) or ``(F / k)^(1/p)`` (Hunt-Crossley); zero for no force.
    """
    if force <= 0.0:
        return 0.0
    if model == KELVIN_VOIGT:
        return force / k
    return (force / k) ** (1.0 / expo)
