"""Vectorisable elementary functions for the compiled kernels.

libm's ``sin`` and ``cos`` are calls, which stop the compiler from turning a
loop over rollouts into SIMD code; :func:`sincos` is the same function as
straight-line arithmetic that it can vectorise.
"""

from __future__ import annotations

import math

from numba import njit

from imptune.numba_setup import JIT

_INLINE = {**JIT, "inline": "always"}

# sine and cosine without libm calls (which do not vectorise): Cody-Waite
# reduction by pi/2 in three parts, then fdlibm's minimax polynomials on
# [-pi/4, pi/4]; within 2 ulp of libm for |x| < SINCOS_LIMIT, NaN beyond it
SINCOS_LIMIT = 1.0e6
_TWO_OVER_PI = 0.63661977236758134308
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_S1, _S2, _S3 = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
)
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = (
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)


@njit(**_INLINE)
def sincos(x):
    """``(sin x, cos x)``, vectorisable; NaN for ``|x| >= SINCOS_LIMIT`` (a diverged angle)."""
    n = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - n * _PIO2_1) - n * _PIO2_2) - n * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (
        ((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    )
    quadrant = n - 4.0 * math.floor(0.25 * n)  # 0, 1, 2 or 3
    swap = (quadrant == 1.0) | (quadrant == 3.0)
    sin_x = c if swap else s
    cos_x = s if swap else c
    if quadrant >= 2.0:
        sin_x = -sin_x
    if (quadrant == 1.0) | (quadrant == 2.0):
        cos_x = -cos_x
    if not abs(x) < SINCOS_LIMIT:
        sin_x = math.nan
        cos_x = math.nan
    return sin_x, cos_x
