"""Each control law on a 1-DOF mass pressing a Kelvin-Voigt wall, against linear-systems oracles.

The robot is one prismatic joint along x carrying a 2 kg carriage
(``tests/data/robots/slider.urdf``): an exact 1-DOF mass, no geometry, no
gravity along the motion. The task holds it at ``x = 0.5``, where the wall
(outward normal ``-x``) was planned; the real wall stands ``D0 = 1 um`` out
(``plate.true_offset``), so the carriage starts at rest just in contact and
presses. In contact the plant is linear::

    m q'' = u - f,   f = k_s (q + D0) + c_s q'      (q = x - 0.5 [m])

(Starting exactly on the surface would put an RK4 stage at zero depth with a
non-zero rate, where the wall pushes nothing: a first-step artefact of the
kernel's integrator, not of the laws.)

Two oracles, written from the definitions in docs/controllers.md and never
from the kernel's code:

- the steady-state force in closed form (the algebra of each law at rest);
- the whole response of the sampled-data loop, exactly: the plant's flow
  over one step under the held control is a matrix exponential
  (``scipy.linalg.expm``), and the controller's update is the law's
  definition in one dimension. Its first-contact peak (the force overshoot
  after the press starts) is compared with the kernel's.

The kernel integrates the plant with RK4 (dt = 1 ms, omega dt <= 0.09), which
agrees with the exact flow to about 1e-6 of the response.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import imptune
from imptune.scenario import scenario_from_dict

SLIDER = Path(__file__).parent / "data" / "robots" / "slider.urdf"
MASS, K_S, C_S = 2.0, 1.0e4, 40.0
D0 = 1e-6  # [m] the wall's offset towards the robot: the start's depth
DT = 1e-3


def press(law, gains, segments, method="feedforward", **controller):
    return scenario_from_dict(
        {
            "name": f"slider-{law}",
            "robot": {"file": str(SLIDER), "gravity": [0.0, 0.0, -9.81]},
            "plate": {
                "point": [0.5, 0.0, 0.0],
                "normal": [-1.0, 0.0, 0.0],
                "stiffness": K_S,
                "damping": C_S,
                "true_offset": D0,
            },
            "task": {
                "waypoints": [[0.5, 0.0, 0.0]] * (len(segments) + 1),
                "segments": [{"duration": t, "contact": True, "force": f} for t, f in segments],
                "force_method": method,
            },
            "controller": {"law": law, "gains": gains, "feedforward": "none", **controller},
            "simulation": {"integrator": "rk4", "dt": DT},
        }
    )


def sampled_loop(control, steps):
    """The exact response of the plant under a control held over each step.

    ``control(k, f, q, qd) -> u`` is the law at step ``k`` given the force it
    measures and the state; returns the force series ``f_k`` at the start of
    each step and the depth series.
    """
    A = np.array([[0.0, 1.0], [-K_S / MASS, -C_S / MASS]])
    B = np.array([0.0, 1.0 / MASS])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2] = A, B
    E = expm(aug * DT)
    Phi, Gamma = E[:2, :2], E[:2, 2]
    x = np.zeros(2)
    f, depth = np.zeros(steps), np.zeros(steps)
    for k in range(steps):
        f[k] = K_S * (x[0] + D0) + C_S * x[1]
        depth[k] = x[0] + D0
        # the wall's constant part k_s D0 acts like a held input
        x = Phi @ x + Gamma * (control(k, f[k], x[0], x[1]) - K_S * D0)
    # the linear plant holds only in contact: the wall never let go
    assert np.all(depth > 0) and np.all(f > 0)
    return f, depth


def clamp(x, limit):
    return min(max(x, -limit), limit)


def check(result, oracle_force, steady, segment_end=None):
    """Kernel against the oracle: series, first-contact peak, steady force."""
    assert not result.diverged
    f = result.normal_force
    np.testing.assert_allclose(f, oracle_force, rtol=0, atol=2e-5 * np.abs(oracle_force).max())
    first = slice(0, segment_end)
    assert f[first].max() == pytest.approx(oracle_force[first].max(), rel=1e-5)
    assert f[first].max() > 1.02 * steady[0]  # a real overshoot, the transient's
    ends = [segment_end - 1, len(f) - 1] if segment_end else [len(f) - 1]
    for k, value in zip(ends, steady, strict=True):
        assert oracle_force[k] == pytest.approx(value, rel=1e-6)  # the oracle settled
        assert f[k] == pytest.approx(value, rel=1e-5)


def test_variable_impedance_gains_per_segment():
    """Two presses (50 N, then 20 N) with their own gains, blended over 0.1 s."""
    g1, g2, tau = (300.0, 40.0, 0.0), (800.0, 60.0, 0.0), 0.1
    sc = press("variable-impedance", [*g1, *g2], [(0.8, 50.0), (0.8, 20.0)], transition=tau)
    steps = 1600

    def control(k, f, y, yd):
        t = k * DT
        x = min(max((t - 0.8) / tau, 0.0), 1.0)
        s = x * x * (3 - 2 * x)
        k_, b_ = g1[0] + s * (g2[0] - g1[0]), g1[1] + s * (g2[1] - g1[1])
        f_d = 50.0 if k < 800 else 20.0
        return f_d - k_ * y - b_ * yd  # eq. 12 with the eq. 16 feed-forward

    oracle, _ = sampled_loop(control, steps)
    # at rest f_d - k q = f = k_s (q + D0): plate and spring share the feed-forward
    steady = [
        f_d - k_ * (f_d - K_S * D0) / (k_ + K_S) for f_d, k_ in ((50.0, g1[0]), (20.0, g2[0]))
    ]
    check(imptune.simulate(sc), oracle, steady, segment_end=800)


@pytest.mark.parametrize("method", ["feedforward", "virtual-trajectory"])
def test_admittance(method):
    m_a, d_a, k_a, kp, kd = 1.0, 100.0, 500.0, 3000.0, 100.0
    f_d = 50.0
    sc = press("admittance", [m_a, d_a, k_a, kp, kd], [(1.0, f_d)], method)
    vt = method == "virtual-trajectory"
    off = f_d / K_S + f_d / kp if vt else 0.0
    ff = 0.0 if vt else f_d
    state = {"z": 0.0, "zd": 0.0}

    def control(k, f, y, yd):
        acc = (f - f_d - d_a * state["zd"] - k_a * state["z"]) / m_a
        state["zd"] += DT * acc
        state["z"] += DT * state["zd"]
        # the reference moves out of the wall by z; along x (into the wall) that is -z
        return kp * (off - state["z"] - y) + kd * (-state["zd"] - yd) + ff

    oracle, _ = sampled_loop(control, 1000)
    # at rest (unknowns z, q, f): k_a z = f - f_d, kp (off - z - q) + ff = f, f = k_s (q + D0)
    rest = np.array([[k_a, 0.0, -1.0], [-kp, -kp, -1.0], [0.0, -K_S, 1.0]])
    steady = np.linalg.solve(rest, [-f_d, -kp * off - ff, K_S * D0])[2]
    if vt:  # the virtual trajectory is planned for exactly f_d (less the 1 um offset's share)
        assert steady == pytest.approx(f_d, rel=1e-4)
    else:
        assert steady == pytest.approx(f_d * (1 + kp / k_a) / (1 + kp / k_a + kp / K_S), rel=1e-4)
    check(imptune.simulate(sc), oracle, [steady])


def test_hybrid():
    kp, kd, kf, ki, dn = 1000.0, 100.0, 0.5, 30.0, 60.0
    f_d, limit = 50.0, 100.0
    sc = press("hybrid", [kp, kd, kf, ki, dn], [(1.0, f_d)], force_integral_limit=limit)
    state = {"u": 0.0}

    def control(k, f, y, yd):
        err = f_d - f
        state["u"] = clamp(state["u"] + DT * ki * err, limit)
        # the normal is the whole motion here: the force command alone, along -n = +x
        return f_d + kf * err + state["u"] - dn * yd

    oracle, _ = sampled_loop(control, 1000)
    check(imptune.simulate(sc), oracle, [f_d])  # the integral leaves no error at rest


@pytest.mark.parametrize("limit", [0.1, 0.002])
def test_force_tracking_and_its_anti_windup(limit):
    """The outer loop reaches the target; clamped below the shift it needs, it stops short."""
    # with the clamp the position integral would take the rest of the shift, slowly
    # (i / k): it is off there, so the run settles within the test
    k, b, i, kf, ki = 300.0, 30.0, (5.0 if limit > 0.01 else 0.0), 1e-3, 0.05
    f_d = 50.0
    sc = press("force-tracking", [k, b, i, kf, ki], [(1.5, f_d)], force_shift_limit=limit)
    state = {"u": 0.0, "I": 0.0}

    def control(k_, f, y, yd):
        err = f_d - f
        state["u"] = clamp(state["u"] + DT * ki * err, limit)
        e_ref = kf * err + state["u"] - y  # the reference shifted into the wall
        u = k * e_ref - b * yd + i * state["I"] + f_d
        state["I"] += DT * e_ref  # the integral of the reference error
        return u

    oracle, _ = sampled_loop(control, 1500)
    needed = f_d / K_S - D0  # the shift at rest: the reference reaches the end point
    if limit > needed:
        steady = f_d
    else:
        # the integral u stays at its clamp L (unknowns q, f):
        # k (kf (f_d - f) + L - q) + f_d = f and f = k_s (q + D0)
        rest = np.array([[-k, -k * kf - 1.0], [-K_S, 1.0]])
        steady = np.linalg.solve(rest, [-k * kf * f_d - k * limit - f_d, K_S * D0])[1]
        assert steady < f_d - 0.5  # short of the target: the shift it needs is 5 mm
    r = imptune.simulate(sc)
    check(r, oracle, [steady])
