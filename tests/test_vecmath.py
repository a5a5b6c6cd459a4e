"""The kernels' vectorisable elementary functions against libm (imptune.vecmath)."""

from __future__ import annotations

import math

import numpy as np

from imptune.vecmath import atan2_nonnegative, sincos


def test_atan2_of_nonnegative_arguments_is_within_one_ulp_of_libm():
    rng = np.random.default_rng(0)
    # ratios from 1e-300 to 1e300, and the ends and the reduction's seams exactly
    yx = rng.uniform(0.0, 1.0, (20000, 2)) ** rng.uniform(0.05, 40.0, (20000, 1))
    seams = [(0.66, 1.0), (1.0, 0.66), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0), (1e-300, 1.0),
             (math.nextafter(0.66, 1.0), 1.0), (2.0, 3.0)]  # fmt: skip
    for y, x in list(yx) + seams:
        expected = math.atan2(y, x)
        assert abs(atan2_nonnegative(y, x) - expected) <= math.ulp(expected), (y, x)
    assert atan2_nonnegative(0.0, 0.0) == 0.0


def test_sincos_is_within_two_ulp_of_libm_and_nan_past_its_limit():
    for x in np.concatenate([np.linspace(-50.0, 50.0, 20001), [1e5, -9.9e5]]):
        s, c = sincos(x)
        assert abs(s - math.sin(x)) <= 2 * math.ulp(1.0) * max(abs(math.sin(x)), 1e-300) + 1e-300
        assert abs(c - math.cos(x)) <= 2 * math.ulp(1.0) * max(abs(math.cos(x)), 1e-300) + 1e-300
    assert all(math.isnan(v) for v in sincos(2e6))
