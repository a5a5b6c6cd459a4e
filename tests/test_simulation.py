"""Closed-loop simulation: kernel against its NumPy twin, batch against single, physics."""

from __future__ import annotations

import numpy as np
import pytest

import imptune
from imptune.scenario import ScenarioError, scenario_to_dict, with_values
from imptune.sim import kernel as Kn
from imptune.sim.plan import gains_to_axes, prepare
from imptune.sim.reference import reference_rollout

from .messages import field, mentions
from .oracles import eq17

PAPER_INITIAL = [238.84, 49.62, 10.66]
PAPER_OPTIMUM = [79.17, 32.41, 6.65]


@pytest.fixture(scope="module")
def paper():
    return imptune.paper_scenario()


def hold_scenario(paper, **changes):
    """Press on one point of the plate for 3 s (a statics experiment)."""
    p = [0.8, 0.8, 0.25]
    values = {
        "task.waypoints": [p, p],
        "task.segments": [{"duration": 3.0, "contact": True, "force": 50.0}],
        "controller.feedforward": "measured",
    }
    values.update(changes)
    return with_values(paper, values)


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"simulation.integrator": "rk4"},
        {
            "controller.feedforward": "measured",
            "plate.model": "hunt-crossley",
            "plate.stiffness": 3e6,
            "plate.damping": 2.0,
        },
        {
            "controller.feedforward": "gravity",
            "task.force_method": "virtual-trajectory",
            "controller.torque_limits": [40.0, 80.0, 30.0],
        },
        {"plate.friction": 0.4, "simulation.integrator": "rk4"},
    ],
    ids=["euler-desired-kv", "rk4", "measured-hc", "gravity-vt-limits", "friction-rk4"],
)
def test_kernel_matches_numpy_reference(paper, changes):
    """The compiled step and the readable Lagrange-Euler step give the same run."""
    short = with_values(paper, {f"task.segments[{k}].duration": 0.05 for k in range(7)})
    sc = with_values(short, changes)
    prepared = prepare(sc)
    g = gains_to_axes(PAPER_INITIAL)[0]
    steps = 120
    ref = reference_rollout(prepared, g, n_steps=steps)
    res = imptune.simulate(sc, PAPER_INITIAL)
    np.testing.assert_allclose(res.q[:steps], ref["q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.qd[:steps], ref["qd"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.contact_force[:steps], ref["f_contact"], atol=1e-6)
    np.testing.assert_allclose(res.tau[:steps], ref["tau"], atol=1e-7)
    assert res.normal_force[:steps].max() > 1.0  # the runs really press on the plate


def test_evaluate_wiring_equals_simulate(paper):
    """Wiring: the batch and the single-run entry points share the kernel (numbers below)."""
    rng = np.random.default_rng(0)
    gains = np.vstack(
        [PAPER_INITIAL, PAPER_OPTIMUM, rng.uniform([0, 0, 0], [250, 50, 20], (4, 3))]
    )
    batch = imptune.evaluate(paper, gains)
    single = [imptune.simulate(paper, g).objective for g in gains]
    np.testing.assert_array_equal(batch, single)
    np.testing.assert_array_equal(imptune.evaluate(paper, gains, workers=1), batch)
    # per-axis gains equal to the scalar ones give the same objective
    per_axis = np.repeat(gains[:2], 3, axis=1)
    np.testing.assert_array_equal(imptune.evaluate(paper, per_axis), batch[:2])


def test_evaluate_numbers_match_eq17_and_the_reference(paper):
    """Numbers: batch objectives equal eq. 17 from the series and the NumPy reference's."""
    sc = with_values(
        paper,
        {"task.waypoints": paper.task.waypoints[:3], "task.segments": paper.task.segments[:2],
         "objective.position_weight": 1.5, "objective.force_weight": 0.4},
    )  # fmt: skip
    sc = with_values(sc, {f"task.segments[{k}].duration": 0.3 for k in range(2)})
    gains = np.array([PAPER_INITIAL, PAPER_OPTIMUM, [120.0, 20.0, 3.0]])
    batch = imptune.evaluate(sc, gains, workers=2)
    prepared = prepare(sc)
    for g, f in zip(gains, batch):
        ref = reference_rollout(prepared, gains_to_axes(g)[0])
        assert ref["status"] == Kn.OK
        assert f == pytest.approx(ref["objective"], rel=1e-9)
        pos, force = eq17(sc, imptune.simulate(sc, g))
        assert f == pytest.approx(pos + force, rel=1e-9)
    assert len(set(batch.tolist())) == 3


def test_paper_gains_run_and_press(paper):
    r = imptune.simulate(paper, PAPER_INITIAL)
    assert not r.diverged and r.steps == 14000
    m = r.metrics
    assert 40.0 < np.median(r.normal_force[r.force_desired > 0]) < 60.0
    assert m["force_peak_max_n"] > 50.0
    assert m["objective_force"] + m["objective_position"] == pytest.approx(r.objective, rel=1e-9)
    assert r.notes and "point 5" in r.notes[0]


def test_static_push_settles_to_statics(paper):
    """Controller spring, feed-forward and plate spring share the load as statics predict."""
    k, kc = 300.0, 1.0e5
    sc = hold_scenario(paper, **{"plate.stiffness": kc})
    r = imptune.simulate(sc, [k, 60.0, 0.0])
    expected = kc * 50.0 / (k + kc)  # F_ff = (k + kc) * depth, plate force = kc * depth
    assert r.normal_force[-1] == pytest.approx(expected, rel=1e-6)
    # the virtual trajectory plans the depth so the plate force is exactly the target
    vt = with_values(sc, {"task.force_method": "virtual-trajectory"})
    assert imptune.simulate(vt, [k, 60.0, 0.0]).normal_force[-1] == pytest.approx(50.0, rel=1e-6)


def test_objective_units_and_reduction(paper):
    base = imptune.simulate(paper, PAPER_OPTIMUM)
    mm = imptune.simulate(with_values(paper, {"objective.position_unit": "mm"}), PAPER_OPTIMUM)
    assert mm.metrics["objective_position"] == pytest.approx(
        1e6 * base.metrics["objective_position"], rel=1e-9
    )
    summed = imptune.simulate(with_values(paper, {"objective.reduction": "sum"}), PAPER_OPTIMUM)
    assert summed.objective == pytest.approx(base.objective / 1e-3, rel=1e-9)
    window = imptune.simulate(
        with_values(paper, {"objective.t_start": 6.0}), PAPER_OPTIMUM
    )  # no contact after 6 s: only the position term is left
    assert window.metrics["objective_force"] == 0.0
    assert 0 < window.objective < base.metrics["objective_position"]


def test_divergence_is_reported_not_raised(paper):
    sc = with_values(paper, {"simulation.dt": 0.02, "plate.stiffness": 1e7})
    r = imptune.simulate(sc, [250.0, 50.0, 20.0])
    assert r.diverged and "t =" in r.status
    assert r.steps < r.planned_steps
    assert np.isfinite(r.objective) and r.objective >= sc.simulation.divergence_penalty
    obj, status = imptune.evaluate(
        sc, [[250.0, 50.0, 20.0], [250.0, 50.0, 20.0]], return_status=True
    )
    assert np.all(status != Kn.OK) and np.all(obj == r.objective)


def test_editing_a_link_length_simulates_that_robot(paper):
    longer = with_values(paper, {"robot.links[2].a": 1.1})
    assert prepare(longer).robot.dh[2, 0] == 1.1
    # point 5 is now reachable: no projection note
    assert not imptune.simulate(longer, PAPER_OPTIMUM).notes
    assert (
        imptune.simulate(longer, PAPER_OPTIMUM).objective
        != imptune.simulate(paper, PAPER_OPTIMUM).objective
    )


def test_unreachable_point_is_an_error_by_default(paper):
    strict = with_values(paper, {"task.unreachable": "error"})
    with pytest.raises(ScenarioError, match=field("task.waypoints[4]", "24.3 mm")):
        imptune.simulate(strict, PAPER_OPTIMUM)


def test_other_presets_simulate(paper):
    """Nothing is tied to 3 DOF: a planar 2R arm and a 6-DOF PUMA press on plates."""
    d = scenario_to_dict(paper)
    planar = dict(
        d,
        robot={"preset": "planar-2r"},
        task=dict(
            d["task"],
            waypoints=[[1.2, 0, 0.25], [0.8, 0, 0.25], [0.8, 0, 0.8]],
            segments=d["task"]["segments"][:2],
            unreachable="error",
        ),
    )
    r2 = imptune.simulate(imptune.scenario.scenario_from_dict(planar), [500.0, 60.0, 5.0])
    assert not r2.diverged and r2.q.shape[1] == 2
    assert 30 < np.median(r2.normal_force[r2.force_desired > 0]) < 70
    puma = dict(
        d,
        robot={"preset": "puma560"},
        plate=dict(d["plate"], point=[0, 0, -0.2]),
        task=dict(
            d["task"],
            waypoints=[[0.5, 0.1, -0.2], [0.4, -0.2, -0.2], [0.4, -0.2, 0.1]],
            segments=d["task"]["segments"][:2],
            unreachable="error",
        ),
    )
    r6 = imptune.simulate(imptune.scenario.scenario_from_dict(puma), [800.0, 80.0, 5.0])
    assert not r6.diverged and r6.q.shape[1] == 6
    pressing = r6.force_desired > 0
    assert 30 < np.median(r6.normal_force[pressing]) < 70
    assert np.abs(r6.x - r6.x_desired)[pressing, :2].max() < 0.02


def test_bad_gains_are_rejected(paper):
    with pytest.raises(ValueError, match=field("gains", ">= 0")):
        imptune.simulate(paper, [-1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=field("gains", "3", "(k, b, i)", "9", "2")):
        imptune.evaluate(paper, np.ones((4, 2)))
    with pytest.raises(ValueError, match=field("gains", "(N, 3)", "(N, 9)", "(2, 3, 3)")):
        imptune.evaluate(paper, np.ones((2, 3, 3)))
    with pytest.raises(ValueError, match=field("gains", "finite")):
        imptune.evaluate(paper, [[np.nan, 1.0, 1.0]])


def test_calibrated_scenario_reproduces_the_papers_figures():
    """paper-calibrated matches Table 4 within 5 % and the force peaks within 15 %."""
    sc = imptune.bundled_scenario("paper-calibrated")
    initial = imptune.simulate(sc, PAPER_INITIAL)
    optimum = imptune.simulate(sc, PAPER_OPTIMUM)
    assert initial.objective == pytest.approx(6602.60, rel=0.05)
    assert optimum.objective == pytest.approx(3374.35, rel=0.05)
    assert optimum.metrics["force_peak_max_n"] == pytest.approx(54.01, rel=0.15)
    assert optimum.metrics["force_peak_min_n"] == pytest.approx(31.21, rel=0.15)


def test_scenario_by_name_or_path(tmp_path):
    """simulate/evaluate take a Scenario, a TOML path or a bundled name."""
    sc = imptune.bundled_scenario("paper")
    path = tmp_path / "copy.toml"
    imptune.save_scenario(sc, path)
    by_obj = imptune.evaluate(sc, [PAPER_OPTIMUM])
    assert imptune.evaluate("paper", [PAPER_OPTIMUM]) == by_obj
    assert imptune.simulate(str(path), PAPER_OPTIMUM).objective == by_obj[0]
    with pytest.raises(TypeError, match=field("scenario", "Scenario", "int")):
        imptune.simulate(3, PAPER_OPTIMUM)
    with pytest.raises(ScenarioError, match=mentions("bundled", "'papr'", "'paper'")):
        imptune.simulate("papr", PAPER_OPTIMUM)


def test_top_level_minimize_is_the_optimizer_family():
    res = imptune.minimize(lambda x: float(np.sum(x**2)), [(-5, 5)] * 3, "bees", seed=1,
                           max_evals=500)  # fmt: skip
    assert res.nfev <= 500 and res.fun < 0.1
    assert "bees" in imptune.available_optimizers()


@pytest.mark.parametrize("closed_form", [True, False])
def test_plate_friction_opposes_sliding(paper, closed_form):
    """Sliding on the plate, the tangential plate force is mu f_n against the velocity."""
    mu = 0.3
    sc = with_values(paper, {"plate.friction": mu})
    prepared = prepare(sc)
    plan = prepared.plan._replace(dynamics=Kn.CLOSED_FORM if closed_form else Kn.GENERIC)
    rec = Kn.empty_recording(3, prepared.n_steps)
    Kn.rollout(plan, gains_to_axes(PAPER_OPTIMUM)[0], True, rec)
    n = np.array(sc.plate.normal)
    k = np.arange(500, 1500)  # mid-segment 1 -> 2, sliding at about 0.7 m/s
    fn = rec.f_contact[k] @ n
    ft = rec.f_contact[k] - fn[:, None] * n
    v = np.gradient(rec.x[:, :2], sc.simulation.dt, axis=0)[k]
    assert np.all(fn > 10.0)
    np.testing.assert_allclose(np.linalg.norm(ft, axis=1) / fn, mu, rtol=0.01)
    cosine = np.sum(ft[:, :2] * v, axis=1) / (
        np.linalg.norm(ft[:, :2], axis=1) * np.linalg.norm(v, axis=1)
    )
    assert np.all(cosine < -0.99)
    frictionless = imptune.simulate(paper, PAPER_OPTIMUM)
    assert np.abs(frictionless.contact_force[:, :2]).max() == 0.0


def test_friction_fast_and_generic_paths_agree(paper):
    sc = with_values(paper, {"plate.friction": 0.5})
    prepared = prepare(sc)
    g = gains_to_axes(PAPER_INITIAL)[0]
    runs = []
    for closed_form in (True, False):
        rec = Kn.empty_recording(3, prepared.n_steps)
        runs.append(
            (
                Kn.rollout(
                    prepared.plan._replace(dynamics=Kn.CLOSED_FORM if closed_form else Kn.GENERIC),
                    g,
                    True,
                    rec,
                ),
                rec,
            )
        )
    (fa, _, _), ra = runs[0]
    (fb, _, _), rb = runs[1]
    assert fa == pytest.approx(fb, rel=1e-9)
    np.testing.assert_allclose(ra.f_contact, rb.f_contact, atol=1e-6)
