"""A 1-DOF push on a wall, against its analytic response and an independent ODE solve.

One revolute joint about the vertical axis carries a slender rod of length
L = 1 m and mass m; at q = 90 deg its tip moves along x, against a wall with
normal -x at x = 0. For the millimetre depths here the tip is a point mass
``m_eff = m / 3`` (rod inertia about its end, m L^2 / 3, over L^2) on a line,
pushed by the controller's spring and damper and by the plate (second-order
geometric terms are ~1e-5 of the response). Gravity acts along the joint
axis and does no work. The oracles below are written from that picture only:
the closed-form damped response (Kelvin-Voigt, feed-forward) and
``scipy.integrate.solve_ivp`` of the same 1-DOF equation (Hunt-Crossley,
virtual trajectory), never from the kernel's code.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import imptune
from imptune.scenario import scenario_from_dict, with_values

MASS = 3.0
M_EFF = MASS / 3.0
FORCE = 50.0


def wall_push(**changes):
    data = {
        "name": "one-dof-wall",
        "robot": {"links": [{"a": 1.0, "mass": MASS}], "gravity": [0.0, 0.0, -9.81]},
        "plate": {
            "point": [0.0, 1.0, 0.0],
            "normal": [-1.0, 0.0, 0.0],
            "stiffness": 1.0e4,
            "damping": 40.0,
        },
        "task": {
            "waypoints": [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            "segments": [{"duration": 0.4, "contact": True, "force": FORCE}],
        },
        "controller": {"gains": [300.0, 20.0, 0.0], "feedforward": "none"},
        "simulation": {"integrator": "rk4", "dt": 2e-4},
    }
    return with_values(scenario_from_dict(data), changes)


def depth(r):
    """Penetration into the wall along -normal = +x [m]."""
    return r.x[:, 0]


def test_kelvin_voigt_push_follows_the_damped_oscillator():
    """m y'' + (B + c) y' + (K + k) y = F from rest at the surface, solved in closed form."""
    K, B, k, c = 300.0, 20.0, 1.0e4, 40.0
    r = imptune.simulate(wall_push())
    assert not r.diverged
    wn = np.sqrt((K + k) / M_EFF)
    zeta = (B + c) / (2 * np.sqrt((K + k) * M_EFF))
    wd, sigma = wn * np.sqrt(1 - zeta**2), zeta * wn
    y_ss = FORCE / (K + k)
    t = r.t
    y = y_ss * (1 - np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t)))
    yd = y_ss * np.exp(-sigma * t) * wn**2 / wd * np.sin(wd * t)
    np.testing.assert_allclose(depth(r), y, rtol=0, atol=2e-3 * y_ss)
    np.testing.assert_allclose(r.normal_force, np.maximum(k * y + c * yd, 0), rtol=0, atol=0.1)
    # the overshoot of the force is the oscillator's, not a numerical artefact
    assert r.metrics["force_peak_max_n"] == pytest.approx(np.max(k * y + c * yd), rel=2e-3)
    # statics: the plate takes k / (K + k) of the feed-forward force
    assert r.normal_force[-1] == pytest.approx(k * FORCE / (K + k), rel=1e-4)
    # cos(90 deg) in floating point puts the tip 6e-17 m into the wall at t = 0,
    # below sim.laws.CONTACT_DEPTH_TOL: contact starts with the first step's push
    dt = r.t[1] - r.t[0]
    assert r.metrics["time_in_contact_s"] == pytest.approx(0.4 - dt, abs=1e-9)


def one_dof_ode(K, B, k, c, p, reference, feedforward):
    """The 1-DOF equation of motion, with the plate force as its own function."""

    def plate(y, yd):
        if y <= 0:
            return 0.0
        return max(k * y**p * (1 + c * yd), 0.0)

    def rhs(_t, s):
        y, yd = s
        return [yd, (feedforward + K * (reference - y) - B * yd - plate(y, yd)) / M_EFF]

    return rhs, plate


@pytest.mark.parametrize("method", ["feedforward", "virtual-trajectory"])
def test_hunt_crossley_push_matches_an_ode_solve(method):
    K, B, k, c, p = 300.0, 30.0, 3.0e6, 2.0, 1.5
    sc = wall_push(
        **{
            "plate.model": "hunt-crossley",
            "plate.stiffness": k,
            "plate.damping": c,
            "plate.exponent": p,
            "task.force_method": method,
            "controller.gains": [K, B, 0.0],
        }
    )
    r = imptune.simulate(sc)
    assert not r.diverged
    if method == "feedforward":
        reference, ff = 0.0, FORCE
    else:  # the plan aims below the surface so that the steady push is FORCE
        reference, ff = (FORCE / k) ** (1 / p) + FORCE / K, 0.0
    rhs, plate = one_dof_ode(K, B, k, c, p, reference, ff)
    sol = solve_ivp(rhs, (0, r.t[-1]), [0.0, 0.0], t_eval=r.t, rtol=1e-10, atol=1e-13,
                    max_step=1e-4)  # fmt: skip
    y, yd = sol.y
    scale = np.max(np.abs(y))
    np.testing.assert_allclose(depth(r), y, rtol=0, atol=3e-3 * scale)
    f = np.array([plate(a, b) for a, b in zip(y, yd)])
    np.testing.assert_allclose(r.normal_force, f, rtol=0, atol=0.01 * FORCE)


@pytest.mark.parametrize("model", ["kelvin-voigt", "hunt-crossley"])
def test_virtual_trajectory_offset_is_the_independent_formula(model):
    """Offset = plate depth at the target force + controller deflection F / k_n.

    Kelvin-Voigt depth F / k; Hunt-Crossley depth (F / k)^(1/p). The settled
    push is the target and the settled depth the plate's own depth for it.
    """
    K = 400.0
    k, p = (1.0e4, 1.0) if model == "kelvin-voigt" else (3.0e6, 1.7)
    sc = wall_push(
        **{
            "plate.model": model,
            "plate.stiffness": k,
            "plate.exponent": 1.7,
            "plate.damping": 40.0 if model == "kelvin-voigt" else 2.0,
            "task.force_method": "virtual-trajectory",
            "controller.gains": [K, 40.0, 0.0],
            "task.segments[0].duration": 1.0,
        }
    )
    r = imptune.simulate(sc)
    plate_depth = (FORCE / k) ** (1.0 / p)
    offset = plate_depth + FORCE / K
    # reference = x_d - n * offset with n = -x: offset metres beyond the wall
    np.testing.assert_allclose(r.x_reference[:, 0] - r.x_desired[:, 0], offset, rtol=1e-12)
    np.testing.assert_allclose(r.x_reference[:, 1:], r.x_desired[:, 1:], atol=1e-15)
    assert r.normal_force[-1] == pytest.approx(FORCE, rel=1e-4)
    assert depth(r)[-1] == pytest.approx(plate_depth, rel=1e-4)
    # per-axis gains: only the gain along the normal sets k_n
    per_axis = imptune.simulate(sc, [K, 7.0, 900.0, 40.0, 40.0, 40.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(per_axis.x_reference[:, 0] - per_axis.x_desired[:, 0], offset,
                               rtol=1e-12)  # fmt: skip
