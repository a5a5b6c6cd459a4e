"""Uncertainty sets: sampled worlds, batched worlds-by-gains evaluation, robust tuning."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.infra import jsonio
from imptune.optim import Evaluated
from imptune.scenario import ScenarioError, save_scenario, scenario_from_dict, with_values
from imptune.scenario.build import build_robot
from imptune.scenario.loader import load_scenario, scenario_to_dict
from imptune.scenario.uncertainty import draw_values, unit_samples, world_scenarios, world_table
from imptune.sim.plan import prepare, prepare_world
from imptune.sim.rollout import simulate_prepared
from imptune.tuning import TuningSettings, load_history, tune
from imptune.tuning.evaluators import LocalEvaluator
from imptune.tuning.robust import (
    cvar,
    evaluate_robust,
    reduce_over_worlds,
    robust_report,
    world_set,
)

from .messages import field

GAINS = np.array([[238.84, 49.62, 10.66], [80.0, 30.0, 5.0], [20.0, 10.0, 1.0]])


@pytest.fixture(scope="module")
def quick():
    """The paper scenario on a shorter task, so runs take milliseconds."""
    sc = imptune.paper_scenario()
    # tracked far outside any safety limit: the screen has its own tests (test_safety.py)
    d = {f"task.segments[{k}].duration": 0.4 for k in range(7)}
    return with_values(sc, {**d, "safety.enabled": False})


def _with_uncertainty(sc, table, constraints=None):
    data = scenario_to_dict(sc)
    data["uncertainty"] = table
    if constraints is not None:
        data["objective"]["constraints"] = constraints
    return scenario_from_dict(data)


STIFF = {"plate": {"stiffness": {"log_uniform": [1e3, 1e6]}}, "samples": 6, "seed": 3}


# ---------------------------------------------------------------------- sampling
def test_worlds_are_reproducible_from_the_seed(quick):
    a = _with_uncertainty(quick, STIFF)
    assert world_table(a) == world_table(_with_uncertainty(quick, STIFF))
    other = world_table(_with_uncertainty(quick, {**STIFF, "seed": 4}))
    assert other != world_table(a)
    # the worlds are scenario copies that differ only in the plant
    worlds = world_scenarios(a)
    assert len(worlds) == 6
    assert [w.plate.stiffness for w in worlds] == [r["plate.stiffness"] for r in world_table(a)]
    assert all(w.uncertainty is None and w.task == a.task for w in worlds)


def test_latin_hypercube_puts_one_world_in_each_stratum(quick):
    spec = _with_uncertainty(
        quick,
        {
            "plate": {"stiffness": {"uniform": [1e3, 2e3]}, "friction": {"uniform": [0, 1]}},
            "samples": 10,
        },
    ).uncertainty
    u = unit_samples(spec)
    assert u.shape == (10, 2)
    for column in u.T:
        assert sorted(np.floor(column * 10).astype(int)) == list(range(10))


def test_laws_have_their_bounds_and_moments(quick):
    spec = _with_uncertainty(
        quick,
        {
            "plate": {
                "stiffness": {"log_uniform": [1e3, 1e6]},
                "damping": {"uniform": [100.0, 300.0]},
                "offset": {"normal": [0.001, 0.0005]},
            },
            "samples": 4000,
            "sampling": "random",
            "seed": 1,
        },
    ).uncertainty
    names, v = draw_values(spec)
    assert names == ["plate.stiffness", "plate.damping", "plate.offset"]
    k, c, off = v.T
    assert 1e3 <= k.min() and k.max() <= 1e6
    # log-uniform: the log is uniform, so the mean of log10 is 4.5 and the mean
    # of k is (hi - lo) / ln(hi / lo) = 144 620 N/m; 4000 draws give a few %
    assert abs(np.mean(np.log10(k)) - 4.5) < 0.03
    assert np.mean(k) == pytest.approx((1e6 - 1e3) / math.log(1e3), rel=0.05)
    assert np.median(k) == pytest.approx(10**4.5, rel=0.08)
    assert 100 <= c.min() and c.max() <= 300 and abs(np.mean(c) - 200) < 3
    assert abs(np.mean(off) - 0.001) < 3e-5 and abs(np.std(off) - 0.0005) < 3e-5


def test_world_changes_the_plate_and_payload(quick):
    sc = _with_uncertainty(
        quick,
        {
            "plate": {
                "offset": {"uniform": [-0.003, -0.001]},
                "tilt_x_deg": {"uniform": [1.0, 2.0]},
            },
            "payload_mass": {"uniform": [0.5, 1.0]},
            "samples": 3,
        },
    )
    for row, w in zip(world_table(sc), world_scenarios(sc), strict=True):
        n = np.array(w.plate.normal)
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)
        assert math.degrees(math.atan2(-n[1], n[2])) == pytest.approx(row["plate.tilt_x_deg"])
        assert w.plate.point == sc.plate.point  # the planned surface stays put
        assert w.plate.true_offset == row["plate.offset"]
        assert w.robot.payload_mass == row["payload_mass"]
        # the plant's plane, as the kernel sees it: moved and turned
        surface = prepare_world(sc, w).plan.surface
        assert surface.offset == pytest.approx(0.25 * n[2] + row["plate.offset"], abs=1e-12)
        np.testing.assert_array_equal(surface.normal, n)


# ---------------------------------------------------------------------- reductions
def test_reductions_on_hand_made_numbers():
    F = np.array([[1.0, 10.0], [4.0, 0.0], [2.0, 5.0], [3.0, 7.0]])  # 4 worlds, 2 gains
    np.testing.assert_allclose(reduce_over_worlds(F, "mean"), [2.5, 5.5])
    np.testing.assert_allclose(reduce_over_worlds(F, "worst"), [4.0, 10.0])
    np.testing.assert_allclose(reduce_over_worlds(F, "cvar", 0.5), [3.5, 8.5])
    # alpha K = 1.2: the worst world with weight 1/1.2, the next with 0.2/1.2
    np.testing.assert_allclose(cvar(F, 0.3), [(4 + 0.2 * 3) / 1.2, (10 + 0.2 * 7) / 1.2])
    np.testing.assert_allclose(cvar(F, 1.0), [2.5, 5.5])
    np.testing.assert_allclose(cvar(F, 0.1), [4.0, 10.0])
    assert math.isnan(cvar([1.0, np.nan, 3.0], 0.5))
    with pytest.raises(ValueError, match=field("cvar_alpha", "(0, 1]", "0.0")):
        cvar(F, 0.0)


# ---------------------------------------------------------------------- batched worlds
def test_evaluate_worlds_equals_evaluate_per_world(quick):
    worlds = [with_values(quick, {"plate.stiffness": k}) for k in (3e3, 3e4, 3e5)]
    worlds.append(with_values(quick, {"plate.damping": 100.0, "plate.friction": 0.3}))
    G = np.vstack([GAINS] * 6)  # 18 gain vectors: two blocks of 16 per world
    F2 = imptune.evaluate_worlds(worlds, G, workers=2)
    F1 = imptune.evaluate_worlds(worlds, G, workers=1)
    assert F2.shape == (4, 18)
    np.testing.assert_array_equal(F1, F2)
    for s, w in enumerate(worlds):
        np.testing.assert_allclose(F2[s], imptune.evaluate(w, G, workers=1), rtol=1e-12, atol=0)
    # and each row against a single simulate, in the direction the plate sets
    direct = [imptune.simulate(w, GAINS[1]).objective for w in worlds[:3]]
    np.testing.assert_allclose(F2[:3, 1], direct, rtol=1e-12)
    assert len(set(direct)) == 3


def test_world_plan_keeps_the_nominal_controller(quick):
    """The controller plans with the nominal robot; the plant carries the payload."""
    heavy = with_values(quick, {"robot.payload_mass": 2.0, "plate.stiffness": 5e4})
    plan = prepare_world(quick, heavy)
    nominal = prepare(quick)
    np.testing.assert_array_equal(plan.plan.task.tau_d, nominal.plan.task.tau_d)
    assert plan.plan.robot.mass[-1] == nominal.plan.robot.mass[-1] + 2.0
    assert plan.plan.surface.stiffness == 5e4
    # a direct simulate of `heavy` lets its controller know the payload: different
    known = prepare(heavy)
    assert not np.array_equal(known.plan.task.tau_d, nominal.plan.task.tau_d)
    F = imptune.evaluate_worlds([heavy], GAINS, plan_from=quick, workers=1)
    runs = [simulate_prepared(plan, g) for g in imptune.sim.plan.gains_to_axes(GAINS)]
    np.testing.assert_allclose(F[0], [r.objective for r in runs], rtol=1e-12)
    assert not np.allclose(F[0], imptune.evaluate(heavy, GAINS, workers=1), rtol=1e-9)
    with pytest.raises(ValueError, match=field("world", "nominal", "task")):
        prepare_world(quick, with_values(quick, {"task.segments[0].duration": 0.5}))


def test_payload_is_a_point_mass_at_the_tool(quick):
    """Oracle: a point mass m at the tool adds m J^T J to M and J^T (-m g) to gravity."""
    m = 1.7
    bare = build_robot(quick.robot)
    heavy = build_robot(quick.robot.model_copy(update={"payload_mass": m}))
    g = np.array(quick.robot.gravity)
    for q in np.random.default_rng(0).uniform(-2, 2, size=(5, 3)):
        J = bare.jacobian(q)
        np.testing.assert_allclose(
            heavy.mass_matrix(q), bare.mass_matrix(q) + m * J.T @ J, rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            heavy.gravity(q), bare.gravity(q) - m * J.T @ g, rtol=1e-12, atol=1e-12
        )


# ---------------------------------------------------------------------- robust objective
LIMITS = [
    {"metric": "rms_position_error_m", "max": 0.05},
    {"metric": "force_peak_max_n", "max": 70.0},
]


def test_robust_objective_reduces_the_world_objectives(quick):
    sc = _with_uncertainty(quick, {**STIFF, "reduce": "cvar", "cvar_alpha": 0.5})
    ws = world_set(sc)
    F = imptune.evaluate_worlds(ws.worlds, GAINS, plan_from=sc, workers=1)
    np.testing.assert_allclose(evaluate_robust(sc, GAINS, workers=2), cvar(F, 0.5), rtol=1e-12)
    # every world is a different plant: no two objectives coincide
    assert np.isfinite(F).all() and len(set(F[:, 0])) == len(ws.worlds)


def test_every_world_constraints_rank_by_the_worst_world(quick):
    sc = _with_uncertainty(quick, STIFF, LIMITS)
    e = evaluate_robust(sc, GAINS, workers=2)
    assert isinstance(e, Evaluated)
    report = [robust_report(sc, g) for g in GAINS]
    for n, r in enumerate(report):
        # the candidate's violation is its largest over the worlds
        assert e.violation[n] == pytest.approx(max(w["violation"] for w in r["worlds"]))
        assert r["feasible"] == (e.violation[n] == 0.0)
        assert r["feasible_worlds"] == sum(w["feasible"] for w in r["worlds"])
        assert e.f[n] == pytest.approx(r["objective"], rel=1e-12)
        # each limit's row is its worst world: the largest position error of all,
        # unless a world diverged (it meets no limit, and is the worst)
        pos = max(w["metrics"]["rms_position_error_m"] for w in r["worlds"])
        if any(w["diverged"] for w in r["worlds"]):
            assert r["constraints"][0]["violation"] == math.inf
        else:
            assert r["constraints"][0]["value"] == pos
        assert r["constraints"][0]["worlds_met"] == sum(
            w["metrics"]["rms_position_error_m"] <= 0.05 for w in r["worlds"]
        )
    # the reduced mode is weaker than every-world: the mean metric meets more limits
    mean = _with_uncertainty(quick, {**STIFF, "reduce": "mean", "constraints": "reduced"}, LIMITS)
    em = evaluate_robust(mean, GAINS, workers=2)
    assert np.all(np.asarray(em.violation) <= np.asarray(e.violation) + 1e-12)
    r = robust_report(mean, GAINS[0])
    pos = [w["metrics"]["rms_position_error_m"] for w in r["worlds"]]
    assert r["constraints"][0]["value"] == pytest.approx(np.mean(pos))


def test_local_evaluator_is_robust(quick):
    sc = _with_uncertainty(quick, STIFF)
    ev = LocalEvaluator(sc, workers=2)
    assert "robust (mean over 6 worlds)" in ev.description
    np.testing.assert_allclose(ev(GAINS), evaluate_robust(sc, GAINS), rtol=0)


# ---------------------------------------------------------------------- invalid fields
@pytest.mark.parametrize(
    ("table", "match"),
    [
        (
            {"plate": {"stiffness": {"log_uniform": [0, 1e6]}}},
            field("uncertainty.plate.stiffness", "log_uniform", "0 < lo < hi"),
        ),
        (
            {"plate": {"stiffness": {"uniform": [-5.0, 1e4]}}},
            field("uncertainty.plate.stiffness", "uniform", "<= 0"),
        ),
        (
            {"plate": {"damping": {"normal": [600.0, 10.0]}}},
            field("uncertainty.plate.damping", "normal", "< 0"),
        ),
        (
            {"plate": {"friction": {"uniform": [0.5, 0.2]}}},
            field("uncertainty.plate.friction", "lo < hi"),
        ),
        (
            {"plate": {"offset": {"normal": [0.0, 0.0]}}},
            field("uncertainty.plate.offset", "sd > 0"),
        ),
        (
            {"plate": {"offset": {"uniform": [0, 1], "normal": [0, 1]}}},
            field("uncertainty.plate.offset", "one", "['uniform', 'normal']"),
        ),
        (
            {"plate": {"tilt_x_deg": {"uniform": [0.0, 95.0]}}},
            field("uncertainty.plate.tilt_x_deg", "89 deg"),
        ),
        (
            {"plate": {"stiffnes": {"uniform": [1, 2]}}},
            field("uncertainty.plate.stiffnes", "unknown"),
        ),
        (
            {"payload_mass": {"uniform": [-1.0, 1.0]}},
            field("uncertainty.payload_mass", "uniform", "< 0"),
        ),
        ({**STIFF, "samples": 0}, field("uncertainty.samples", ">= 1")),
        ({**STIFF, "reduce": "median"}, field("uncertainty.reduce", "'cvar'", "'median'")),
        ({**STIFF, "cvar_alpha": 1.5}, field("uncertainty.cvar_alpha", "<= 1")),
        ({**STIFF, "seed": -1}, field("uncertainty.seed", ">= 0")),
        (
            {**STIFF, "constraints": "all"},
            field("uncertainty.constraints", "'every-world'", "'all'"),
        ),
        (
            {**STIFF, "sampling": "sobol"},
            field("uncertainty.sampling", "'latin-hypercube'", "'sobol'"),
        ),
        (
            {**STIFF, "force_noise": 0.1},
            field("uncertainty.force_noise", "uncertainty.sensor.force_noise"),
        ),
        (
            {**STIFF, "delay": 2},
            field("uncertainty.delay", "uncertainty.sensor.pose_delay", "force_delay"),
        ),
        (
            {"sensor": {"force_noise": {"normal": [0.0, 1.0]}}},
            field("uncertainty.sensor.force_noise", "normal", "< 0"),
        ),
        ({"samples": 4}, field("uncertainty", "no uncertain")),
    ],
)
def test_invalid_uncertainty_fields_are_named(quick, table, match):
    with pytest.raises(ScenarioError, match=match):
        _with_uncertainty(quick, table)


def test_uncertainty_table_reads_from_toml(tmp_path):
    text = (
        imptune.scenario.loader.resources.files("imptune") / "data/scenarios/paper.toml"
    ).read_text()
    path = tmp_path / "u.toml"
    path.write_text(
        text + "\n[uncertainty]\nplate.stiffness = { log_uniform = [1e3, 1e6] }\n"
        'samples = 4\nreduce = "cvar"\n'
    )
    sc = load_scenario(path)
    assert sc.uncertainty.plate.stiffness.parameters == (1e3, 1e6)
    assert sc.uncertainty.reduce == "cvar" and sc.uncertainty.samples == 4
    save_scenario(sc, tmp_path / "again.toml")
    assert load_scenario(tmp_path / "again.toml") == sc
    robust = imptune.bundled_scenario("paper-robust")
    assert robust.uncertainty.samples == 8 and robust.uncertainty.constraints == "every-world"


# ---------------------------------------------------------------------- tuning
def test_robust_tuning_resumes_bit_identically(quick, tmp_path):
    sc = _with_uncertainty(quick, {**STIFF, "samples": 3, "reduce": "worst"}, LIMITS)
    s = TuningSettings.from_scenario(sc, optimizer="random", iterations=3, seed=1)
    full = tune(sc, s, progress=False, figures=False, workers=2)
    out = tmp_path / "run"
    tune(sc, s, out_dir=out, progress=False, figures=False, workers=1, stop_after=1)
    resumed = tune(sc, s, out_dir=out, resume=True, progress=False, figures=False, workers=2)
    np.testing.assert_array_equal(resumed.optimize.history.f, full.optimize.history.f)
    np.testing.assert_array_equal(
        resumed.optimize.history.violation, full.optimize.history.violation
    )
    np.testing.assert_array_equal(load_history(out).X, full.optimize.history.X)
    data = json.loads((out / "results.json").read_text())
    uninterrupted = json.loads(jsonio.dumps(full.to_dict()["robust"]["worlds"]))
    assert data["robust"]["worlds"] == uninterrupted
    assert data["objective"] == pytest.approx(data["robust"]["objective"], rel=1e-12)


def test_cli_optimize_writes_per_world_results(quick, tmp_path, capsys):
    sc = _with_uncertainty(quick, {**STIFF, "samples": 4, "reduce": "cvar"}, LIMITS)
    path = tmp_path / "robust.toml"
    save_scenario(sc, path)
    out = tmp_path / "out"
    code = main(
        ["optimize", "-s", str(path), "--optimizer", "random", "--evals", "20", "--out", str(out),
         "--no-progress", "--no-figures", "--workers", "2"]
    )  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "robust     CVaR 0.25 over 4 worlds" in text and "of 4 meet every limit" in text
    data = json.loads((out / "results.json").read_text())
    rb = data["robust"]
    assert data["feasible"] == rb["feasible"] == all(w["feasible"] for w in rb["worlds"])
    assert len(rb["worlds"]) == 4 and rb["samples"] == 4
    assert rb["spread"]["min"] <= rb["objective"] <= rb["spread"]["max"]
    assert data["objective"] == pytest.approx(rb["objective"], rel=1e-12)
    assert {c["metric"] for c in data["constraints"]} == {c["metric"] for c in LIMITS}
    assert all("worlds_met" in c for c in data["constraints"])
    ks = [w["values"]["plate.stiffness"] for w in rb["worlds"]]
    assert ks == [r["plate.stiffness"] for r in world_table(sc)]


def test_corners_are_extra_worlds_for_the_limits_only(quick):
    table = {
        "plate": {"stiffness": {"log_uniform": [2e3, 2e5]}, "damping": {"uniform": [300, 900]}},
        "samples": 3,
        "reduce": "mean",
        "corners": True,
    }
    sc = _with_uncertainty(quick, table, LIMITS)
    ws = world_set(sc)
    assert ws.n_sampled == 3 and len(ws.worlds) == 3 + 4
    corners = {(w.plate.stiffness, w.plate.damping) for w in ws.worlds[3:]}
    assert corners == {(2e3, 300.0), (2e5, 300.0), (2e3, 900.0), (2e5, 900.0)}
    e = evaluate_robust(sc, GAINS, workers=2)
    F = imptune.evaluate_worlds(ws.worlds, GAINS, plan_from=sc, workers=1)
    # the objective is the sampled worlds' mean; the violation sees the corners too
    np.testing.assert_allclose(e.f, F[:3].mean(axis=0), rtol=1e-12)
    r = robust_report(sc, GAINS[0])
    assert r["corners"] == 4 and [w["corner"] for w in r["worlds"]] == [False] * 3 + [True] * 4
    assert e.violation[0] == pytest.approx(max(w["violation"] for w in r["worlds"]))
    for bad, match in (
        (
            {**table, "plate": {"offset": {"normal": [0, 0.001]}}},
            field("uncertainty.corners", "bounded", "plate.offset"),
        ),
        (
            {**table, "constraints": "reduced"},
            field("uncertainty.corners", "uncertainty.constraints", "'every-world'"),
        ),
    ):
        with pytest.raises(ScenarioError, match=match):
            _with_uncertainty(quick, bad, LIMITS)
    no_limits = field("uncertainty.corners", "[[objective.constraints]]")
    with pytest.raises(ScenarioError, match=no_limits):
        _with_uncertainty(quick, table)


def test_dask_scores_the_same_worlds(quick):
    """Each Dask worker draws the worlds from the scenario's seed: the local result."""
    sc = _with_uncertainty(quick, {**STIFF, "samples": 3, "reduce": "cvar"}, LIMITS)
    s = TuningSettings.from_scenario(sc, optimizer="random", iterations=2, seed=5)
    local = tune(sc, s, progress=False, figures=False, workers=1)
    dask = tune(sc, s, dask="local", workers=2, progress=False, figures=False)
    assert dask.evaluator.startswith("dask") and "robust" in dask.evaluator
    np.testing.assert_array_equal(dask.optimize.history.f, local.optimize.history.f)
    np.testing.assert_array_equal(
        dask.optimize.history.violation, local.optimize.history.violation
    )
