"""Constraints on run metrics: the scenario table, the violation, and constrained tuning."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.optim import Evaluated
from imptune.scenario import ScenarioError, save_scenario, scenario_from_dict, with_values
from imptune.scenario.loader import load_scenario, scenario_to_dict
from imptune.scenario.schema import ConstraintSpec
from imptune.sim.metrics import METRIC_NAMES
from imptune.tuning import TuningSettings, load_checkpoint, load_history, tune
from imptune.tuning.constraints import constraint_report, total_violation
from imptune.tuning.evaluators import LocalEvaluator, evaluate_constrained

from .messages import field

LIMIT = {"metric": "rms_position_error_m", "max": 0.6}


@pytest.fixture(scope="module")
def quick():
    """The paper scenario on a shorter task, so a tuning run takes seconds."""
    sc = imptune.paper_scenario()
    # tracked far outside any safety limit: the screen has its own tests (test_safety.py)
    d = {f"task.segments[{k}].duration": 0.4 for k in range(7)}
    return with_values(sc, {**d, "safety.enabled": False})


def _with_constraints(sc, constraints):
    data = scenario_to_dict(sc)
    data["objective"]["constraints"] = constraints
    return scenario_from_dict(data)


# ------------------------------------------------------------------ the scenario table
def test_constraint_table_reads_from_toml(tmp_path):
    text = imptune.scenario.loader.resources.files("imptune") / "data/scenarios/paper.toml"
    path = tmp_path / "c.toml"
    path.write_text(
        text.read_text()
        + '\n[[objective.constraints]]\nmetric = "rms_position_error_m"\nmax = 0.02\n'
        + '\n[[objective.constraints]]\nmetric = "force_peak_min_n"\nmin = 40.0\nmax = 60.0\n'
    )
    sc = load_scenario(path)
    assert sc.objective.constraints == [
        ConstraintSpec(metric="rms_position_error_m", max=0.02),
        ConstraintSpec(metric="force_peak_min_n", min=40.0, max=60.0),
    ]
    save_scenario(sc, tmp_path / "again.toml")  # written back, and read the same
    assert load_scenario(tmp_path / "again.toml").objective.constraints == sc.objective.constraints


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        (
            {"metric": "rms_position_err", "max": 1.0},
            field(
                "objective.constraints[0].metric",
                "unknown",
                "'rms_position_err'",
                "objective",
                "rms_position_error_m",
            ),
        ),
        (
            {"metric": "rms_position_error_m"},
            field("objective.constraints[0]", "'min'", "'max'"),
        ),
        (
            {"metric": "objective", "min": 2.0, "max": 1.0},
            field("objective.constraints[0]", "min = 2", "max = 1"),
        ),
        (
            {"metric": "objective", "max": 1.0, "limit": 3},
            field("objective.constraints[0].limit", "unknown"),
        ),
        (
            {"metric": "objective", "max": float("nan")},
            field("objective.constraints[0].max", "finite"),
        ),
        (
            {"metric": "objective", "max": 1.0, "scale": 0.0},
            field("objective.constraints[0].scale", "> 0"),
        ),
    ],
)
def test_bad_constraint_tables_name_the_field(entry, match):
    with pytest.raises(ScenarioError, match=match):
        _with_constraints(imptune.paper_scenario(), [entry])


def test_every_metric_name_is_allowed():
    specs = [ConstraintSpec(metric=name, max=1.0) for name in METRIC_NAMES]
    assert [s.metric for s in specs] == list(METRIC_NAMES)


# ------------------------------------------------------------------------- violation
def test_violation_is_normalised_by_the_limit():
    cs = [
        ConstraintSpec(metric="rms_position_error_m", max=0.02),  # 0.03: 50 % over
        ConstraintSpec(metric="force_peak_min_n", min=40.0),  # 30: 25 % under
        ConstraintSpec(metric="loss_of_contact_s", max=0.0),  # 0.1 s over a zero limit
        ConstraintSpec(metric="objective", max=100.0, scale=10.0),  # 120: 2 scales over
    ]
    metrics = {"rms_position_error_m": 0.03, "force_peak_min_n": 30.0, "loss_of_contact_s": 0.1}
    assert total_violation(cs, metrics, 120.0) == pytest.approx(0.5 + 0.25 + 0.1 + 2.0)
    rows = constraint_report(cs, metrics, 120.0)
    assert [r["satisfied"] for r in rows] == [False] * 4
    assert rows[0]["value"] == 0.03 and rows[0]["margin"] == pytest.approx(-0.01)
    assert rows[1]["margin"] == pytest.approx(-10.0)
    ok = {"rms_position_error_m": 0.01, "force_peak_min_n": 45.0, "loss_of_contact_s": 0.0}
    assert total_violation(cs, ok, 90.0) == 0.0
    assert all(r["satisfied"] for r in constraint_report(cs, ok, 90.0))


def test_undefined_metric_or_divergence_is_not_feasible():
    cs = [ConstraintSpec(metric="force_peak_max_n", max=60.0)]
    assert total_violation(cs, {"force_peak_max_n": math.nan}, 1.0) == math.inf
    assert total_violation(cs, {"force_peak_max_n": 10.0}, 1.0, diverged=True) == math.inf
    assert total_violation([], {}, 1.0, diverged=True) == 0.0  # no limits: nothing to miss


def test_constrained_evaluator_matches_simulate(quick):
    sc = _with_constraints(quick, [LIMIT])
    X = np.array([[238.84, 49.62, 10.66], [34.7, 0.0, 13.2], [5.0, 1.0, 0.0]])
    out = LocalEvaluator(sc, workers=2)(X)
    assert isinstance(out, Evaluated)
    np.testing.assert_array_equal(out.f, imptune.evaluate(sc, X, workers=1))
    for g, f, v in zip(X, out.f, out.violation, strict=True):
        r = imptune.simulate(sc, g)
        rms = r.metrics["rms_position_error_m"]
        assert f == r.objective
        expected = math.inf if r.diverged else max(0.0, rms - 0.6) / 0.6
        assert v == pytest.approx(expected)
    assert out.violation[0] == 0.0 and out.violation[1] > 0.0  # one feasible, one not
    # one thread and two give the same numbers
    one = evaluate_constrained(sc, X, workers=1)
    np.testing.assert_array_equal(one.violation, out.violation)


def test_unconstrained_evaluator_returns_plain_values(quick):
    out = LocalEvaluator(quick, workers=1)(np.array([[100.0, 30.0, 5.0]]))
    assert not isinstance(out, Evaluated) and out.shape == (1,)


# -------------------------------------------------------------------- constrained tuning
def test_constrained_tuning_meets_the_limit_the_unconstrained_run_breaks(quick, tmp_path):
    plain = tune(
        quick,
        TuningSettings.from_scenario(quick, iterations=6, seed=3),
        progress=False,
        figures=False,
    )
    assert plain.best_run.metrics["rms_position_error_m"] > 0.6  # eq. 17 gives position up
    sc = _with_constraints(quick, [LIMIT])
    res = tune(
        sc,
        TuningSettings.from_scenario(sc, iterations=6, seed=3),
        out_dir=tmp_path,
        progress=False,
        figures=False,
    )
    assert res.optimize.feasible and res.feasible
    rms = imptune.simulate(sc, res.x).metrics["rms_position_error_m"]
    assert rms <= 0.6
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["feasible"] is True
    [row] = data["constraints"]
    assert row["metric"] == "rms_position_error_m" and row["max"] == 0.6
    assert row["value"] == pytest.approx(rms) and row["satisfied"] is True
    assert row["margin"] == pytest.approx(0.6 - rms)
    # results.json is a summary; every evaluation's violation is in history.npz
    assert data["history"] == {
        "file": "history.npz",
        "nfev": res.optimize.nfev,
        "nit": res.optimize.nit,
    }
    saved = load_history(tmp_path)
    assert len(saved.violation) == res.optimize.nfev
    np.testing.assert_array_equal(saved.violation, res.optimize.history.violation)
    np.testing.assert_array_equal(saved.best_per_eval, res.optimize.history.best_per_eval)
    assert data["start"]["objective"] == imptune.simulate(sc).objective


def test_an_impossible_limit_is_reported_infeasible(quick, tmp_path, capsys):
    sc = _with_constraints(quick, [{"metric": "rms_position_error_m", "max": 1e-4}])
    path = tmp_path / "impossible.toml"
    save_scenario(sc, path)
    code = main(
        [
            "optimize",
            "-s",
            str(path),
            "--iterations",
            "3",
            "--out",
            str(tmp_path / "run"),
            "--no-progress",
            "--workers",
            "1",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert "feasible   NO" in text and "NOT MET" in text
    assert "position error RMS" in text
    data = json.loads((tmp_path / "run" / "results.json").read_text())
    assert data["feasible"] is False
    assert data["constraints"][0]["satisfied"] is False
    assert data["constraints"][0]["violation"] > 0


def test_bundled_constrained_scenario_starts_feasible():
    sc = imptune.bundled_scenario("paper-constrained")
    assert [c.metric for c in sc.objective.constraints] == [
        "rms_position_error_m",
        "force_peak_max_n",
        "loss_of_contact_s",
    ]
    r = imptune.simulate(sc)  # the paper's initial gains meet every limit
    assert total_violation(sc.objective.constraints, r.metrics, r.objective) == 0.0
    # and it is the calibrated scenario otherwise
    base = imptune.bundled_scenario("paper-calibrated")
    assert r.objective == imptune.simulate(base).objective


def test_dask_gives_the_local_constrained_result(quick):
    sc = _with_constraints(quick, [LIMIT])
    s = TuningSettings.from_scenario(sc, iterations=2, seed=3)
    local = tune(sc, s, progress=False, figures=False, workers=1)
    dask = tune(sc, s, dask="local", workers=2, progress=False, figures=False)
    assert dask.evaluator.startswith("dask")
    np.testing.assert_array_equal(dask.optimize.history.f, local.optimize.history.f)
    np.testing.assert_array_equal(
        dask.optimize.history.violation, local.optimize.history.violation
    )


def test_constrained_run_resumes_to_the_uninterrupted_result(quick, tmp_path):
    sc = _with_constraints(quick, [LIMIT])
    s = TuningSettings.from_scenario(sc, iterations=4, seed=2)
    full = tune(sc, s, progress=False, figures=False, workers=1)
    out = tmp_path / "run"
    tune(sc, s, out_dir=out, progress=False, figures=False, workers=1, stop_after=2)
    resumed = tune(sc, s, out_dir=out, resume=True, progress=False, figures=False, workers=1)
    np.testing.assert_array_equal(resumed.optimize.history.f, full.optimize.history.f)
    np.testing.assert_array_equal(
        resumed.optimize.history.violation, full.optimize.history.violation
    )
    assert resumed.feasible == full.feasible
    np.testing.assert_array_equal(resumed.x, full.x)
    # the folder's history and summary are the uninterrupted run's
    saved = load_history(out)
    np.testing.assert_array_equal(saved.X, full.optimize.history.X)
    np.testing.assert_array_equal(saved.violation, full.optimize.history.violation)
    data = json.loads((out / "results.json").read_text())
    assert data["feasible"] == full.feasible and data["constraints"] == full.constraints
    # resuming the finished run reports it as it is, constraints included
    again = tune(sc, s, out_dir=out, resume=True, progress=False, figures=False, workers=1)
    assert again.already_complete and again.feasible == full.feasible
    np.testing.assert_array_equal(
        again.optimize.history.violation, full.optimize.history.violation
    )


def test_effort_metrics_and_a_torque_limit(quick):
    r = imptune.simulate(quick, [100.0, 30.0, 5.0])
    m = r.metrics
    assert m["max_joint_torque_nm"] == np.abs(r.tau).max()
    assert m["max_joint_speed_rad_s"] == np.abs(r.qd).max()
    assert m["rms_joint_torque_nm"] == pytest.approx(np.sqrt(np.mean(np.sum(r.tau**2, axis=1))))
    # a joint-torque limit that the paper's initial gains break (117.6 N m) is met
    base = imptune.bundled_scenario("paper-calibrated")
    sc = _with_constraints(base, [{"metric": "max_joint_torque_nm", "max": 105.0}])
    assert imptune.simulate(sc).metrics["max_joint_torque_nm"] > 105.0
    res = tune(sc, TuningSettings.from_scenario(sc, iterations=3, seed=1), progress=False,
               figures=False, workers=2)  # fmt: skip
    assert res.feasible and res.constraints[0]["value"] <= 105.0
    assert imptune.simulate(sc, res.x).metrics["max_joint_torque_nm"] <= 105.0


def test_constrained_run_killed_after_a_periodic_checkpoint_resumes_bit_identically(
    quick, tmp_path
):
    """The checkpoint written by elapsed time (issue 8) carries the violations (issue 10)."""
    sc = _with_constraints(quick, [LIMIT])
    s = TuningSettings.from_scenario(sc, iterations=4, seed=5)
    full = tune(sc, s, progress=False, figures=False, workers=1)

    class DiesInThirdBatch:
        description = "local, dies in its third batch"

        def __init__(self):
            self.inner, self.calls = LocalEvaluator(sc, workers=1), 0

        def __call__(self, X):
            self.calls += 1
            if self.calls == 3:
                raise RuntimeError("worker lost")
            return self.inner(X)

        def close(self):
            pass

    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="worker lost"):
        tune(sc, s, out_dir=out, progress=False, figures=False, checkpoint_every=0,
             evaluator=DiesInThirdBatch())  # fmt: skip
    assert not (out / "results.json").exists()
    saved = load_checkpoint(out / "checkpoint.pkl").checkpoint
    assert saved.violation is not None and len(saved.violation) == saved.nfev > 0
    resumed = tune(sc, s, out_dir=out, resume=True, progress=False, figures=False, workers=1)
    np.testing.assert_array_equal(resumed.optimize.history.X, full.optimize.history.X)
    np.testing.assert_array_equal(resumed.optimize.history.f, full.optimize.history.f)
    np.testing.assert_array_equal(
        resumed.optimize.history.violation, full.optimize.history.violation
    )
    np.testing.assert_array_equal(load_history(out).violation, full.optimize.history.violation)
    assert resumed.feasible == full.feasible and resumed.constraints == full.constraints
