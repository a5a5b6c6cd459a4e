"""The stability certificate (imptune.sim.stability) against closed forms and simulation.

Two oracles that do not share the module's code: the exact discrete map of a
1-DOF mass on a spring-damper written by hand for each integrator, and
simulations of the 3-DOF paper arm pressing on plates just below and just
above the predicted stiffness limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import imptune
from imptune.scenario import scenario_from_dict, with_values
from imptune.sim.plan import gains_to_axes, prepare
from imptune.sim.reference import reference_step
from imptune.sim.stability import integral_series, modes_of, stability

from .messages import field

# the 1-DOF wall push of test_one_dof: a rod of mass 3 kg and length 1 m turning
# about z, its tip (effective mass m / 3 = 1 kg) pressing along +x into a wall
M_EFF = 1.0
K, B, KI = 300.0, 20.0, 50.0
PLATE_K, PLATE_C = 1.0e4, 40.0


def wall(integrator: str, dt: float):
    data = {
        "name": "one-dof-wall",
        "robot": {"links": [{"a": 1.0, "mass": 3.0 * M_EFF}], "gravity": [0.0, 0.0, -9.81]},
        "plate": {
            "point": [0.0, 1.0, 0.0],
            "normal": [-1.0, 0.0, 0.0],
            "stiffness": PLATE_K,
            "damping": PLATE_C,
        },
        "task": {
            "waypoints": [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            "segments": [{"duration": 0.4, "contact": True, "force": 50.0}],
        },
        "controller": {"gains": [K, B, 0.0], "feedforward": "none"},
        "simulation": {"integrator": integrator, "dt": dt},
    }
    return scenario_from_dict(data)


def hand_map(integrator: str, dt: float, k: float, c: float, ki: float = KI) -> np.ndarray:
    """One step of ``m y'' = -K y - B y' + Ki I - k y - c y'``, ``I' = I - dt y``, in (y, v, I).

    The controller's force is computed at the start of the step and held; RK4
    re-evaluates the plate at its stages: for constant input, RK4 of
    ``x' = P x + b u`` is ``R(hP) x + h S(hP) b u`` with the Taylor polynomials
    ``R = 1 + Z + Z^2/2 + Z^3/6 + Z^4/24`` and ``S = 1 + Z/2 + Z^2/6 + Z^3/24``.
    """
    m = M_EFF
    u_row = np.array([-K, -B, ki])  # held control force per unit state
    if integrator == "semi-implicit-euler":
        acc = (u_row + np.array([-k, -c, 0.0])) / m
        v1 = np.array([0.0, 1.0, 0.0]) + dt * acc
        y1 = np.array([1.0, 0.0, 0.0]) + dt * v1
    else:
        P = np.array([[0.0, 1.0], [-k / m, -c / m]])
        Z = dt * P
        eye = np.eye(2)
        R = eye + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24
        S = eye + Z / 2 + Z @ Z / 6 + Z @ Z @ Z / 24
        top = np.hstack([R, np.zeros((2, 1))]) + dt * np.outer(S @ [0.0, 1.0 / m], u_row)
        y1, v1 = top
    return np.array([y1, v1, [-dt, 0.0, 1.0]])


@pytest.mark.parametrize(
    "integrator, dt", [("semi-implicit-euler", 1e-3), ("rk4", 2e-3)], ids=["sie", "rk4"]
)
def test_one_dof_eigenvalues_match_the_exact_discrete_map(integrator, dt):
    """Integral on x only: the state is (q, qd, integral_x), a similarity of (y, v, I)."""
    sc = wall(integrator, dt)
    cert = stability(sc, [K, K, K, B, B, B, KI, 0.0, 0.0], per_segment=2, stiffness_limit=False)
    assert cert.state == ["q1", "qd1", "integral_x"]
    assert len(cert.points) == 2
    want = np.sort_complex(np.linalg.eigvals(hand_map(integrator, dt, PLATE_K, PLATE_C)))
    for p in cert.points:
        got = np.sort_complex(
            np.array(
                [m.z for m in p.modes] + [m.z.conjugate() for m in p.modes if m.z.imag > 1e-12]
            )
        )
        # the informative part is z - 1 (of order w dt); the geometry of the rod
        # (a few mm of push) changes it by ~1e-5 of itself
        np.testing.assert_allclose(got - 1.0, want - 1.0, rtol=1e-4)
        assert p.spectral_radius == pytest.approx(np.max(np.abs(want)), abs=1e-9)
        assert p.smooth and p.fd_change < 1e-7


def test_one_dof_stiffness_limit_is_the_closed_form_of_semi_implicit_euler():
    """``z^2 - (2 - a - b) z + 1 - b``: stable while ``a + 2 b < 4``, ``a = (K+k) dt^2 / m``,
    ``b = (B+c) dt / m`` (the root leaves through z = -1)."""
    dt = 1e-3
    cert = stability(wall("semi-implicit-euler", dt), [K, B, 0.0], per_segment=1)
    k_max = (4.0 - 2.0 * (B + PLATE_C) * dt / M_EFF) * M_EFF / dt**2 - K
    assert cert.max_stable_plate_stiffness == pytest.approx(k_max, rel=2e-3)
    assert cert.stable_stiffness_ratio == pytest.approx(k_max / PLATE_K, rel=2e-3)
    below, above = cert.points[0].limit_check
    assert below <= 1.0 + 1e-7 < above
    # one complex pair with |z|^2 = det = 1 - b: decay rate -ln(1 - b) / (2 dt); the rod's
    # geometry (J = L cos(5 mrad)) moves it by ~2e-5
    (mode,) = cert.points[0].modes
    b = (B + PLATE_C) * dt / M_EFF
    assert mode.zeta * mode.wn == pytest.approx(-math.log(1.0 - b) / (2 * dt), rel=1e-4)


def test_one_dof_stiffness_limit_under_rk4_matches_the_exact_map():
    """RK4 re-evaluates the plate at its stages: the module differentiates it afresh at
    every trial stiffness; the oracle bisects the hand-written map's spectral radius."""
    from scipy.optimize import brentq

    dt = 2e-3
    cert = stability(wall("rk4", dt), [K, B, 0.0], per_segment=1)

    def excess(k: float) -> float:
        return np.max(np.abs(np.linalg.eigvals(hand_map("rk4", dt, k, PLATE_C, 0.0)[:2, :2]))) - 1

    k_max = brentq(excess, PLATE_K, 1e8, xtol=1.0)
    assert cert.max_stable_plate_stiffness == pytest.approx(k_max, rel=2e-3)
    assert k_max * dt**2 / M_EFF > 2.0  # RK4 reaches further than w dt = 2 would


def test_one_dof_hunt_crossley_limit_is_the_closed_form_in_the_local_slope():
    """Hunt-Crossley ``f = k d^p (1 + c d')``: linearised, a spring of slope
    ``p f / d`` and a damper of ``f c``; with the static force held, the slope
    at stiffness ``k'`` is ``p k'^(1/p) f^((p-1)/p)``, put into ``a + 2b < 4``."""
    dt, p, c = 1e-3, 1.5, 0.2
    sc = with_values(
        wall("semi-implicit-euler", dt),
        {"plate.model": "hunt-crossley", "plate.stiffness": 1e7, "plate.exponent": p,
         "plate.damping": c},
    )  # fmt: skip
    cert = stability(sc, [K, B, 0.0], per_segment=1)
    f = cert.points[0].point.normal_force
    b = (B + f * c) * dt / M_EFF
    slope_max = (4.0 - 2.0 * b) * M_EFF / dt**2 - K
    k_max = (slope_max / (p * f ** ((p - 1.0) / p))) ** p
    assert cert.max_stable_plate_stiffness == pytest.approx(k_max, rel=5e-3)


def test_modes_read_log_z_over_dt():
    dt = 0.01
    s = complex(-2.0, 6.0)  # wn = sqrt(40), zeta = 2 / sqrt(40)
    (m,) = modes_of([np.exp(s * dt), np.exp(s.conjugate() * dt)], dt)
    assert m.wn == pytest.approx(math.sqrt(40.0))
    assert m.zeta == pytest.approx(2.0 / math.sqrt(40.0))
    (neg,) = modes_of([-0.5], dt)  # a real negative z: a mode at the Nyquist frequency
    assert neg.z == -0.5 and neg.wn == pytest.approx(abs(complex(math.log(0.5), math.pi)) / dt)


def test_operating_states_continue_the_kernels_run():
    """The state rebuilt from a recorded run (with its integral) steps to the next recorded one."""
    sc = wall("semi-implicit-euler", 1e-3)
    g = gains_to_axes([K, B, KI])[0]
    r = imptune.simulate(sc, g)
    integral = integral_series(r)
    for s in (10, 200, 350):
        st = reference_step(prepare(sc), g, s, r.q[s], r.qd[s], integral[s])
        np.testing.assert_allclose(st.q, r.q[s + 1], rtol=0, atol=1e-14)
        np.testing.assert_allclose(st.qd, r.qd[s + 1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(st.integral, integral[s + 1], rtol=0, atol=1e-16)


def press(**changes):
    """The calibrated paper arm pressing with 50 N at one point of its first leg."""
    base = imptune.bundled_scenario("paper-calibrated")
    wp = [0.3, 1.3, 0.25]
    sc = with_values(
        base,
        {
            "task.waypoints": [wp, wp],
            "task.segments": [{"duration": 1.5, "contact": True, "force": 50.0}],
        },
    )
    return with_values(sc, changes) if changes else sc


def late_alternation(r) -> float:
    """Largest step-to-step change of the plate force over the last quarter of the run [N]."""
    f = r.normal_force
    return float(np.abs(np.diff(f[3 * len(f) // 4 :])).max())


def test_paper_arm_just_below_the_predicted_stiffness_settles_just_above_it_chatters():
    """The sampled-loop limit: semi-implicit Euler at dt = 1 ms on a stiff plate.

    Above the limit the contact mode leaves the unit circle through z = -1: the
    force alternates from step to step and the end point bounces on the plate
    (the unilateral contact caps the growth). Below it the alternation decays.
    """
    cert = stability(press(), per_segment=1)
    assert cert.stable
    k_max = cert.max_stable_plate_stiffness
    assert 1e6 < k_max < 1e8  # a* dt^2 / m of a few kg: about 1e7 N/m at 1 ms
    below = imptune.simulate(press(**{"plate.stiffness": 0.95 * k_max}))
    above = imptune.simulate(press(**{"plate.stiffness": 1.05 * k_max}))
    assert late_alternation(below) < 1e-3
    assert late_alternation(above) > 10.0
    assert above.metrics["loss_of_contact_s"] > 0.1 > below.metrics["loss_of_contact_s"]
    # the unstable mode is the fast one, at the Nyquist frequency (z < 0)
    stiff = stability(
        press(**{"plate.stiffness": 1.05 * k_max}), per_segment=1, stiffness_limit=False
    )
    assert not stiff.stable
    assert stiff.points[0].dominant.z.real < -1.0


def test_certificate_is_plain_data():
    cert = stability(press(), per_segment=1, stiffness_limit=False, check_steps=False)
    d = cert.to_dict()
    assert d["stable"] is True and d["plate"]["damping_in_sweep"] == "held fixed"
    assert math.isnan(d["max_stable_plate_stiffness"])
    assert "rho" in cert.table()
    assert cert.metrics["stability_margin"] == pytest.approx(1.0 - cert.spectral_radius)


# ------------------------------------------------------------------ the margin as a limit
def near_limit_wall(constraints):
    """The 1-DOF wall at k = 3.87e6 N/m: semi-implicit Euler keeps it stable only while
    ``2 (B + c) dt / m + (K + k) dt^2 / m < 4``, i.e. ``B + K / 2000 < 25`` here."""
    sc = with_values(wall("semi-implicit-euler", 1e-3), {"plate.stiffness": 3.87e6})
    return with_values(sc, {"objective.constraints": constraints})


def closed_form_ratio(K_: float, B_: float) -> float:
    dt = 1e-3
    return ((4.0 - 2.0 * (B_ + PLATE_C) * dt / M_EFF) * M_EFF / dt**2 - K_) / 3.87e6


def test_stability_metrics_are_computed_only_when_a_limit_names_them():
    from imptune.tuning.evaluators import evaluate_constrained, evaluate_metrics

    X = np.array([[100.0, 10.0, 0.0], [100.0, 45.0, 0.0]])
    plain = near_limit_wall([{"metric": "rms_position_error_m", "max": 1.0}])
    _, metrics, _ = evaluate_metrics(plain, X)
    assert "stable_stiffness_ratio" not in metrics[0]
    limited = near_limit_wall([{"metric": "stable_stiffness_ratio", "min": 1.0}])
    _, metrics, _ = evaluate_metrics(limited, X)
    for (k, b, _), m in zip(X, metrics, strict=True):
        assert m["stable_stiffness_ratio"] == pytest.approx(closed_form_ratio(k, b), rel=2e-3)
    violation = evaluate_constrained(limited, X).violation
    assert violation[0] == 0.0 < violation[1]  # B = 10 meets the limit, B = 45 does not


def test_constrained_tuning_keeps_the_loop_stable_on_the_stiff_plate(tmp_path):
    from imptune.tuning import TuningSettings, tune

    sc = near_limit_wall([{"metric": "stable_stiffness_ratio", "min": 1.0}])
    res = tune(
        sc,
        TuningSettings.from_scenario(sc, optimizer="random", evals=24, seed=1),
        out_dir=tmp_path,
        progress=False,
        figures=False,
        certificate=True,
    )
    assert res.feasible
    k, b, _ = res.x
    assert b + k / 2000.0 < 25.0 * (1 + 1e-3)  # the closed-form stability boundary
    import json

    data = json.loads((tmp_path / "results.json").read_text())
    [row] = data["constraints"]
    assert row["value"] == pytest.approx(closed_form_ratio(k, b), rel=2e-3)
    assert data["stability"]["stable"] is True
    assert data["stability"]["stable_stiffness_ratio"] == pytest.approx(row["value"], rel=2e-3)


def test_a_stability_limit_reads_from_the_scenario_and_unknown_names_are_refused():
    from imptune.scenario import ScenarioError

    sc = near_limit_wall([{"metric": "stability_margin", "min": 0.0}])
    assert sc.objective.constraints[0].metric == "stability_margin"
    metric = "objective.constraints[0].metric"
    unknown = field(metric, "'stiffness_ratio'", "stable_stiffness_ratio")
    with pytest.raises(ScenarioError, match=unknown):
        near_limit_wall([{"metric": "stiffness_ratio", "min": 1.0}])


# ------------------------------------------------------------------ command line
def test_cli_prints_the_certificate_from_gains_or_a_run_folder(tmp_path, capsys):
    from imptune.cli import main
    from imptune.scenario import save_scenario
    from imptune.scenario.loader import scenario_to_dict

    path = tmp_path / "wall.toml"
    save_scenario(wall("semi-implicit-euler", 1e-3), path)
    out = tmp_path / "cert.json"
    assert main(["stability", "-s", str(path), "--gains", "300,20,0", "--points", "1",
                 "--out", str(out)]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "largest stable plate stiffness 3.8" in text  # 3.8797e6, the closed form
    import json

    saved = json.loads(out.read_text())
    assert saved["max_stable_plate_stiffness"] == pytest.approx(3.8797e6, rel=2e-3)
    run = tmp_path / "run"
    run.mkdir()
    results = {"best_gains": [300.0, 20.0, 0.0],
               "scenario": scenario_to_dict(near_limit_wall([]))}  # fmt: skip
    (run / "results.json").write_text(json.dumps(results))
    assert main(["stability", "--from", str(run), "--points", "1"]) == 0
    assert "k = 3.87e+06" in capsys.readouterr().out
    # gains beyond the boundary: the certificate says so and the command fails
    assert main(["stability", "-s", str(path), "-g", "300,20,0", "--points", "1",
                 "--no-limit"]) == 0  # fmt: skip
    capsys.readouterr()
    stiff = tmp_path / "stiff.toml"
    save_scenario(near_limit_wall([]), stiff)
    assert main(["stability", "-s", str(stiff), "-g", "300,45,0", "--no-limit"]) == 1
    assert "UNSTABLE" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--points", "0"], "error: --points: must be >= 1"),
        (["--from", "nowhere"], "error: --from: no such file nowhere (give a run folder"),
        (["--from", ".", "--gains", "1,2,3"], "error: give --from RUN or --gains K,B,I"),
        (["--gains", "1,2"], "error: --gains"),
    ],
)
def test_cli_errors_name_the_flag(argv, message, capsys, tmp_path, monkeypatch):
    from imptune.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["stability", *argv]) == 2
    assert capsys.readouterr().err.startswith(message)


def test_the_kernels_step_differentiates_like_the_reference():
    """backend="kernel" (what the constraint metrics use) is the same map to rounding."""
    ref = stability(press(), per_segment=2, check_steps=False)
    fast = stability(press(), per_segment=2, check_steps=False, backend="kernel")
    for a, b in zip(ref.points, fast.points, strict=True):
        assert a.spectral_radius == pytest.approx(b.spectral_radius, abs=1e-12)
        assert a.max_stable_stiffness == pytest.approx(b.max_stable_stiffness, rel=2e-3)
        za = np.sort_complex(np.array([m.z for m in a.modes]))
        zb = np.sort_complex(np.array([m.z for m in b.modes]))
        np.testing.assert_allclose(za, zb, rtol=0, atol=1e-8)
