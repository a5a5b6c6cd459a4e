"""The control laws of ``controller.law``: scenario input, kernel against the NumPy reference.

Each law compiles a kernel of its own (docs/performance.md, "Control laws"), so
the kernel-vs-reference cases below cost one compile of the closed-form path
per law. They run a short press on the paper arm's plate (closed form,
Kelvin-Voigt plane) with random gains around each law's defaults; the
reference (:mod:`imptune.sim.reference`) runs the law's own step as Python
inside its own kinematics, dynamics, sensor and loop, so these cases check
how the kernel wires a law in (its rows, state, plan arrays, integral, sensor);
the laws themselves are checked against analytic cases
(tests/test_controllers_analytic.py) and MuJoCo (tests/test_mujoco_run.py)."""

from __future__ import annotations

import numpy as np
import pytest

import imptune
from imptune import controllers
from imptune.scenario import ScenarioError, scenario_from_dict, scenario_to_dict
from imptune.sim.plan import gain_rows, prepare
from imptune.sim.reference import reference_rollout

from .messages import field

OTHER_LAWS = ["variable-impedance", "admittance", "hybrid", "force-tracking"]


def paper_dict(**controller):
    d = scenario_to_dict(imptune.paper_scenario())
    d["controller"] = {k: v for k, v in d["controller"].items() if k != "gains"} | controller
    d.pop("tuning")
    return d


def short_press(law, method="feedforward", **controller):
    """The paper arm presses 50 N on its plate along 10 cm, then lifts 10 cm (0.25 s)."""
    d = paper_dict(law=law, **controller)
    d["task"] = dict(
        d["task"],
        waypoints=[[0.8, 0.8, 0.25], [0.9, 0.8, 0.25], [0.9, 0.8, 0.35]],
        segments=[{"duration": 0.15, "contact": True, "force": 50.0}, {"duration": 0.1}],
        unreachable="error",
        force_method=method,
    )
    return scenario_from_dict(d)


# ---------------------------------------------------------------- scenario input


def test_impedance_is_the_default_and_its_dump_is_unchanged():
    paper = imptune.paper_scenario()
    assert paper.controller.law == "impedance"
    again = scenario_from_dict(scenario_to_dict(paper))
    assert again == paper
    assert again.tuning.p_min == [0.0, 0.0, 0.0] and again.controller.gains == [
        238.84,
        49.62,
        10.66,
    ]


@pytest.mark.parametrize("law", OTHER_LAWS)
def test_a_file_naming_only_the_law_gets_its_defaults(law):
    sc = scenario_from_dict(paper_dict(law=law))
    entry = controllers.law(law)
    m = len(sc.task.segments)
    assert sc.controller.gains == entry.default_gains(m)
    assert (sc.tuning.p_min, sc.tuning.p_max) == entry.default_bounds(m)
    assert len(sc.controller.gains) == entry.tuned(m).count == len(sc.tuning.p_min)
    # spelled out in the validated scenario: it saves and reloads as itself
    assert scenario_from_dict(scenario_to_dict(sc)) == sc
    # and the defaults lie inside the default box
    assert np.all(np.array(sc.tuning.p_min) <= sc.controller.gains)
    assert np.all(np.array(sc.controller.gains) <= sc.tuning.p_max)


def test_variable_impedance_three_gains_mean_every_segment():
    sc = scenario_from_dict(
        paper_dict(law="variable-impedance", gains=[100.0, 20.0, 1.0])
        | {"tuning": {"p_min": [1.0, 1.0, 0.0], "p_max": [300.0, 60.0, 5.0]}}
    )
    assert sc.controller.gains == [100.0, 20.0, 1.0] * 7
    assert sc.tuning.p_max == [300.0, 60.0, 5.0] * 7
    assert controllers.law("variable-impedance").tuned(7).names[:4] == ("k1", "b1", "i1", "k2")


@pytest.mark.parametrize(
    ("controller", "tuning", "message"),
    [
        ({"law": "pid"}, None, field("controller.law", "'pid'", "'impedance'")),
        (
            {"law": "admittance", "gains": [1.0, 2.0, 3.0]},
            None,
            field("controller.gains", "5", "m_a, d_a, k_a, kp, kd", "3"),
        ),
        (
            {"law": "hybrid", "gains": [1.0, 2.0, -3.0, 4.0, 5.0]},
            None,
            field("controller.gains[2]", ">= 0"),
        ),
        (
            {"law": "admittance", "gains": [0.0, 1, 1, 1, 1]},
            None,
            field("controller.gains", "m_a", "> 0"),
        ),
        (
            {"law": "variable-impedance", "gains": [1.0] * 6},
            None,
            field("controller.gains", "21", "k1, b1", "6"),
        ),
        (
            {"law": "hybrid"},
            {"p_min": [0, 0, 0], "p_max": [1, 1, 1]},
            field("tuning.p_min and p_max", "5", "3"),
        ),
        (
            {"law": "admittance"},
            {"p_min": [0.0] * 5, "p_max": [1.0] * 5},
            field("tuning.p_min[0]", "m_a", "> 0"),
        ),
    ],
)
def test_bad_controller_input_names_the_field(controller, tuning, message):
    d = paper_dict(**controller)
    if tuning is not None:
        d["tuning"] = tuning
    with pytest.raises(ScenarioError, match=message):
        scenario_from_dict(d)


def test_run_time_gains_are_checked_against_the_law():
    sc = short_press("hybrid")
    with pytest.raises(ValueError, match=field("gains", "5", "kp, kd, kf, ki, dn", "3")):
        gain_rows(sc, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=field("gains", ">= 0", "kd")):
        imptune.evaluate(sc, [[1.0, -2.0, 3.0, 4.0, 5.0]])
    with pytest.raises(ValueError, match=field("gains", "m_a", "> 0")):
        imptune.simulate(short_press("admittance"), [0.0, 1.0, 1.0, 1.0, 1.0])


# ---------------------------------------------------------------- kernel = reference


def random_gains(sc, seed):
    """Gains drawn around the law's defaults (0.5x to 1.5x each)."""
    g = np.array(sc.controller.gains)
    return g * np.random.default_rng(seed).uniform(0.5, 1.5, g.size)


@pytest.mark.parametrize("method", ["feedforward", "virtual-trajectory"])
@pytest.mark.parametrize("law", OTHER_LAWS)
def test_kernel_matches_reference(law, method):
    sc = short_press(law, method)
    g = random_gains(sc, hash((law, method)) % 1000)
    res = imptune.simulate(sc, g)
    ref = reference_rollout(prepare(sc), gain_rows(sc, g)[0])
    assert not res.diverged and ref["status"] == 0
    assert res.objective == pytest.approx(ref["objective"], rel=1e-9)
    scale = np.abs(ref["f_contact"]).max()
    assert scale > 20.0  # it pressed
    np.testing.assert_allclose(res.contact_force, ref["f_contact"], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(res.q, ref["q"], rtol=0, atol=1e-11)
    np.testing.assert_allclose(res.tau, ref["tau"], rtol=0, atol=1e-9 * np.abs(ref["tau"]).max())


def test_lanes_are_independent_for_the_other_laws():
    """A batch through evaluate gives each rollout's simulate objective, bit for bit."""
    for law in OTHER_LAWS:
        sc = short_press(law)
        G = np.array([random_gains(sc, s) for s in range(5)])
        batch = imptune.evaluate(sc, G, workers=1)
        single = [imptune.simulate(sc, g).objective for g in G[[0, 4]]]
        assert batch[[0, 4]].tolist() == single


def test_equal_gains_on_every_segment_are_the_impedance_law():
    """Variable impedance with one schedule for all segments runs the impedance law.

    To rounding: the two laws are different compiled kernels, whose fused
    multiply-adds may differ in the last bit.
    """
    gains = [180.0, 35.0, 4.0]
    for method in ("feedforward", "virtual-trajectory"):
        imp = imptune.simulate(short_press("impedance", method), gains)
        var = imptune.simulate(short_press("variable-impedance", method, gains=gains))
        assert var.objective == pytest.approx(imp.objective, rel=1e-13)
        np.testing.assert_allclose(var.tau, imp.tau, rtol=0, atol=1e-12 * np.abs(imp.tau).max())


def test_force_tracking_without_its_force_loop_is_the_impedance_law():
    """kf = ki = 0 leaves the paper's law (feed-forward: reference error = task-path error)."""
    imp = imptune.simulate(short_press("impedance"), [180.0, 35.0, 4.0])
    ft = imptune.simulate(short_press("force-tracking"), [180.0, 35.0, 4.0, 0.0, 0.0])
    assert ft.objective == pytest.approx(imp.objective, rel=1e-13)
    np.testing.assert_allclose(ft.normal_force, imp.normal_force, rtol=0, atol=1e-10)


def test_the_schedule_blends_smoothly_over_the_transition():
    """The gains the kernel uses equal the definition's smoothstep blend at every step."""
    from imptune.controllers import variable_impedance as variable

    sc = short_press("variable-impedance", transition=0.04)
    plan = prepare(sc).plan.controller
    t = prepare(sc).path.t
    durations = [s.duration for s in sc.task.segments]
    g = np.array([100.0, 10.0, 1.0, 300.0, 50.0, 7.0])
    rows = g.reshape(2, 3)
    kernel = rows[plan.blend_from] + plan.blend[:, None] * (
        rows[plan.blend_to] - rows[plan.blend_from]
    )
    expected = np.array([variable.reference_gains(g, durations, ti, 0.04) for ti in t])
    np.testing.assert_allclose(kernel, expected, rtol=1e-14, atol=0)
    inside = (t > 0.15) & (t < 0.19)
    assert np.all(np.diff(kernel[inside, 0]) > 0)  # rising through the blend
    assert kernel[t < 0.15, 0].tolist() == [100.0] * int(np.sum(t < 0.15))
    assert np.all(kernel[t >= 0.19 - 1e-12, 0] == 300.0)


@pytest.mark.parametrize("law", ["admittance", "hybrid", "force-tracking"])
def test_force_laws_read_the_sensor_as_the_reference_does(law):
    """Delayed, noisy readings (docs/sensors.md): the force loop acts on what the sensor says."""
    d = scenario_to_dict(short_press(law))
    d["sensor"] = {"force_noise": 2.0, "position_noise": 1e-5, "force_delay": 0.003,
                   "pose_delay": 0.001, "seed": 4}  # fmt: skip
    sc = scenario_from_dict(d)
    g = random_gains(sc, 11)
    res = imptune.simulate(sc, g)
    ref = reference_rollout(prepare(sc), gain_rows(sc, g)[0])
    assert not res.diverged and ref["status"] == 0
    assert res.objective == pytest.approx(ref["objective"], rel=1e-9)
    scale = np.abs(ref["f_contact"]).max()
    np.testing.assert_allclose(res.contact_force, ref["f_contact"], rtol=0, atol=1e-9 * scale)
    # and the reading matters: the ideal sensor's run differs
    ideal = imptune.simulate(short_press(law), g)
    assert abs(ideal.objective - res.objective) > 1e-6 * ideal.objective


@pytest.mark.parametrize("law", OTHER_LAWS)
def test_every_optimizer_path_tunes_the_law(law):
    """imptune.tune and imptune.minimize search the law's own box and improve on its defaults."""
    sc = short_press(law)
    settings = imptune.TuningSettings.from_scenario(sc, optimizer="cmaes", evals=48, seed=3)
    r = imptune.tune(sc, settings, progress=False, figures=False)
    lo, hi = np.array(sc.tuning.p_min), np.array(sc.tuning.p_max)
    assert r.x.shape == lo.shape and np.all((lo <= r.x) & (r.x <= hi))
    assert r.fun <= imptune.simulate(sc).objective
    assert r.fun == imptune.simulate(sc, r.x).objective
    # the optimizers' own entry point on the batch evaluator
    m = imptune.minimize(
        lambda X: imptune.evaluate(sc, X), list(zip(lo, hi)), "random", seed=1, max_evals=16,
        vectorized=True,
    )  # fmt: skip
    assert m.x.shape == lo.shape and np.isfinite(m.fun)


def test_cli_gains_follow_the_scenario_law():
    from imptune.cli.common import parse_gains

    sc = short_press("admittance")
    assert parse_gains("1,2,3,4,5", scenario=sc).tolist() == [1, 2, 3, 4, 5]
    with pytest.raises(ValueError, match=field("--gains", "'admittance'", "5", "3")):
        parse_gains("238.84,49.62,10.66", scenario=sc)
    assert parse_gains("238.84,49.62,10.66").size == 3  # no scenario: the paper's k, b, i


def test_export_and_the_certificate_say_they_cover_the_impedance_law_only():
    from imptune.bridges.export import export_gains
    from imptune.infra.errors import InputError

    sc = short_press("hybrid")
    with pytest.raises(InputError, match=field("controller.law", "impedance", "'hybrid'")):
        export_gains(sc.controller.gains, "franka", scenario=sc)
    with pytest.raises(InputError, match=field("controller.law", "impedance", "'hybrid'")):
        imptune.stability(sc)


def test_compare_laws_tunes_each_with_the_same_budget(tmp_path):
    from imptune.infra.errors import InputError
    from imptune.studies.compare_laws import compare_laws

    sc = short_press("impedance")
    table = compare_laws(sc, ["impedance", "hybrid"], "random", seeds=2, evals=8,
                         out_dir=tmp_path / "cmp", progress=False)  # fmt: skip
    assert set(table.best) == {"impedance", "hybrid"}
    assert all(len(v) == 2 for v in table.best.values())
    # each law's best run is its best seed's gains, simulated
    for law, run in table.runs.items():
        assert run.objective == min(table.best[law])  # unconstrained: the least objective
        assert run.scenario.controller.law == law
    assert len(table.gains["hybrid"][0]) == 5 and len(table.gains["impedance"][0]) == 3
    for name in ("compare-laws.json", "compare-laws.md", "forces.png"):
        assert (tmp_path / "cmp" / name).is_file()
    with pytest.raises(InputError, match=field("laws", "unknown", "'pid'")):
        compare_laws(sc, ["impedance", "pid"], out_dir=None, progress=False)


def short_middle_segment(transition=0.05):
    """Press 0.1 s, a middle contact segment of 0.02 s (shorter than the transition), lift."""
    d = paper_dict(law="variable-impedance", transition=transition)
    d["task"] = dict(
        d["task"],
        waypoints=[[0.8, 0.8, 0.25], [0.9, 0.8, 0.25], [0.92, 0.8, 0.25], [0.92, 0.8, 0.35]],
        segments=[{"duration": 0.1, "contact": True, "force": 50.0},
                  {"duration": 0.02, "contact": True, "force": 50.0}, {"duration": 0.1}],
        unreachable="error",
    )  # fmt: skip
    return scenario_from_dict(d)


# the three segments' k, b, i, all different
G1, G2, G3 = (
    np.array([100.0, 10.0, 1.0]),
    np.array([300.0, 50.0, 7.0]),
    np.array([180.0, 25.0, 3.0]),
)


@pytest.mark.parametrize("where", ["plan", "reference"])
def test_a_segment_shorter_than_the_transition_blends_over_its_whole_length(where):
    """docs/controllers.md: tau_j = min(transition, duration_j). With transition 0.05 s the
    0.02 s middle segment blends g1 -> g2 over its own 0.02 s (smoothstep of (t - 0.1) / 0.02)
    and reaches g2 at its end; the last segment then blends g2 -> g3 over 0.05 s. By hand:
    s(1/4) = 3/16 - 2/64 = 0.15625, s(1/2) = 0.5, s(3/4) = 0.84375."""
    from imptune.controllers import variable_impedance as variable

    sc = short_middle_segment()
    gains = np.concatenate([G1, G2, G3])
    hand = {
        0.05: G1,  # first segment: its own gains
        0.105: G1 + 0.15625 * (G2 - G1),
        0.11: G1 + 0.5 * (G2 - G1),
        0.115: G1 + 0.84375 * (G2 - G1),
        0.12: G2,  # the middle segment's end (the next one's start): g2 fully reached
        0.145: G2 + 0.5 * (G3 - G2),  # halfway through the last segment's 0.05 s blend
        0.18: G3,
    }
    prepared = prepare(sc)
    t = prepared.path.t
    plan = prepared.plan.controller
    rows = gains.reshape(3, 3)
    for time, expected in hand.items():
        s = int(np.argmin(np.abs(t - time)))
        assert abs(t[s] - time) < 1e-9
        if where == "plan":  # what the kernel reads
            got = rows[plan.blend_from[s]] + plan.blend[s] * (rows[plan.blend_to[s]]
                                                              - rows[plan.blend_from[s]])  # fmt: skip
        else:
            got = variable.reference_gains(gains, [0.1, 0.02, 0.1], t[s], 0.05)
        np.testing.assert_allclose(got, expected, rtol=1e-12, err_msg=f"t = {time}")


def test_a_short_segment_schedule_runs_in_the_kernel_as_in_the_reference():
    sc = short_middle_segment()
    g = np.concatenate([G1, G2, G3])
    res = imptune.simulate(sc, g)
    ref = reference_rollout(prepare(sc), gain_rows(sc, g)[0])
    assert not res.diverged and ref["status"] == 0
    assert res.objective == pytest.approx(ref["objective"], rel=1e-9)
    np.testing.assert_allclose(res.tau, ref["tau"], rtol=0, atol=1e-9 * np.abs(ref["tau"]).max())
    # and the short segment's schedule matters: switching at the boundary runs differently
    step = imptune.simulate(short_middle_segment(transition=0.0), g)
    assert np.max(np.abs(step.tau - res.tau)) > 1e-3 * np.abs(res.tau).max()
