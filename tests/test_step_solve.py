"""The step's solve of ``M qdd = b`` (L D L^T on workspace rows) against NumPy, lane by lane."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from imptune.sim import kernel as Kn

from .messages import field

LANES = Kn.LANES


@njit(cache=False)
def _solve_lanes(A, b):
    """Factor and solve each lane's ``A[l] x = b[l]`` with the kernel's row functions."""
    m, n = A.shape[0], A.shape[1]
    A0, L0, X0 = 0, n * n, 2 * n * n
    w = np.zeros((2 * n * n + n) * LANES)
    for l in range(m):
        for i in range(n):
            w[(X0 + i) * LANES + l] = b[l, i]
            for j in range(n):
                w[(A0 + i * n + j) * LANES + l] = A[l, i, j]
    ok = np.zeros(m, dtype=np.bool_)
    x = np.zeros((m, n))
    for l in range(m):
        ok[l] = Kn._ldlt_rows(n, w, l, A0, L0)
        Kn._ldlt_solve_rows(n, w, l, L0, X0)
        for i in range(n):
            x[l, i] = w[(X0 + i) * LANES + l]
    return ok, x


@pytest.mark.parametrize("n", range(1, 8))
def test_ldlt_solves_like_numpy_on_every_lane(n):
    rng = np.random.default_rng(n)
    B = rng.normal(size=(LANES, n, n))
    # symmetric positive definite, condition numbers up to about 1e4, like arms' M
    A = B @ np.swapaxes(B, 1, 2) + np.logspace(-3, 1, LANES)[:, None, None] * np.eye(n)
    b = rng.normal(size=(LANES, n))
    ok, x = _solve_lanes(A, b)
    assert ok.all()
    expected = np.linalg.solve(A, b[..., None])[..., 0]
    np.testing.assert_allclose(x, expected, rtol=1e-9, atol=1e-12)


def test_a_singular_lane_is_flagged_and_stays_finite():
    n = 3
    rng = np.random.default_rng(7)
    B = rng.normal(size=(LANES, n, n))
    A = B @ np.swapaxes(B, 1, 2) + np.eye(n)
    v = np.array([1.0, 2.0, -1.0])
    A[5] = np.outer(v, v) * 4.0  # rank one: its second pivot is lost to rounding
    A[9] = np.diag([1.0, -2.0, 3.0])  # not positive definite
    ok, x = _solve_lanes(A, rng.normal(size=(LANES, n)))
    assert not ok[5] and not ok[9]
    assert ok.sum() == LANES - 2
    assert np.isfinite(x).all()


def test_a_closed_form_plan_without_its_coefficients_is_refused():
    from imptune.scenario import bundled_scenario
    from imptune.sim.plan import prepare

    plan = prepare(bundled_scenario("paper")).plan
    with pytest.raises(ValueError, match=field("KernelPlan.closed_form", "115", "(100,)")):
        Kn.kernel_key(plan._replace(closed_form=plan.closed_form[:100]))
