"""Multi-objective tuning: the front, the pick rules, constraints, the CLI."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.infra.errors import InputError
from imptune.scenario import save_scenario, scenario_from_dict, with_values
from imptune.scenario.loader import scenario_to_dict
from imptune.tuning.pareto import ParetoResult, _non_dominated, pareto_front, run_objectives

from .messages import field


@pytest.fixture(scope="module")
def quick():
    sc = imptune.paper_scenario()
    # tracked far outside any safety limit: the screen has its own tests (test_safety.py)
    d = {f"task.segments[{k}].duration": 0.4 for k in range(7)}
    return with_values(sc, {**d, "safety.enabled": False})


@pytest.fixture(scope="module")
def front(quick):
    return pareto_front(quick, pop_size=12, generations=3, seed=5, workers=2)


def _result(F, scenario=None):
    F = np.asarray(F, dtype=float)
    X = np.arange(len(F) * 3, dtype=float).reshape(-1, 3)
    sc = scenario or imptune.paper_scenario()
    return ParetoResult(sc, X, F, X, F, np.zeros(len(F)), {}, 0.0)


def test_non_dominated_matches_brute_force():
    F = np.random.default_rng(0).integers(0, 6, size=(80, 3)).astype(float)
    mask = _non_dominated(F)
    for i in range(len(F)):
        dominated = any(np.all(F[j] <= F[i]) and np.any(F[j] < F[i]) for j in range(len(F)))
        assert mask[i] == (not dominated)


def test_pick_rules_follow_their_definitions():
    F = [[0.010, 5.0, 1.0], [0.018, 3.0, 1.0], [0.030, 1.0, 1.0], [0.100, 0.5, 1.0]]
    r = _result(F)
    assert r.pick() == 1  # least force error with RMS position error <= 20 mm
    assert r.pick(limit_m=0.05) == 2
    assert r.pick(limit_m=0.005) == 0  # none within: the least position error
    # knee: scaled to [0, 1] over the front, closest to the ideal point
    scaled = (np.array(F) - np.min(F, axis=0)) / np.where(
        np.ptp(F, axis=0) > 0, np.ptp(F, axis=0), 1
    )
    assert r.pick("knee") == int(np.argmin(np.linalg.norm(scaled, axis=1))) == 2
    unknown = field("rule", "unknown", "'best'", "position-limit", "knee")
    with pytest.raises(InputError, match=unknown):
        r.pick("best")


def test_front_is_feasible_non_dominated_and_reproducible(quick, front):
    assert len(front.all_F) == 36 and len(front.F) >= 1
    ok = front.all_violation == 0
    for x, f in zip(front.X, front.F, strict=True):
        again, violation = run_objectives(imptune.simulate(quick, x))
        np.testing.assert_allclose(again, f, rtol=1e-12)
        assert violation == 0.0
        beaten = np.all(front.all_F[ok] <= f, axis=1) & np.any(front.all_F[ok] < f, axis=1)
        assert not beaten.any()
    same = pareto_front(quick, pop_size=12, generations=3, seed=5, workers=1)
    np.testing.assert_array_equal(same.all_X, front.all_X)


def test_effort_is_the_rms_joint_torque_norm(quick):
    r = imptune.simulate(quick, [100.0, 30.0, 5.0])
    f, _ = run_objectives(r)
    assert f[0] == r.metrics["rms_position_error_m"]
    assert f[1] == r.metrics["rms_force_error_n"]
    assert f[2] == pytest.approx(np.sqrt(np.mean(np.sum(r.tau**2, axis=1))))


def test_constraints_keep_points_off_the_front(quick):
    data = scenario_to_dict(quick)
    data["objective"]["constraints"] = [{"metric": "rms_position_error_m", "max": 0.6}]
    sc = scenario_from_dict(data)
    r = pareto_front(sc, pop_size=12, generations=3, seed=5, workers=2)
    assert np.any(r.all_violation > 0)  # some runs broke the limit
    assert np.all(r.F[:, 0] <= 0.6)


def test_missing_pymoo_is_a_clear_error(quick, monkeypatch):
    monkeypatch.setitem(sys.modules, "pymoo.algorithms.moo.nsga2", None)  # import fails
    with pytest.raises(ValueError, match=r'pip install "imptune\[pareto\]"'):
        pareto_front(quick, pop_size=4, generations=1)


def test_bad_budgets_name_the_argument_and_the_cli_the_flag(quick, tmp_path, capsys):
    with pytest.raises(InputError, match=field("pop_size", ">= 4", "2")):
        pareto_front(quick, pop_size=2)
    with pytest.raises(InputError, match=field("generations", ">= 1", "0")):
        pareto_front(quick, generations=0)
    with pytest.raises(InputError, match=field("workers", ">= 1", "0")):
        pareto_front(quick, workers=0)
    with pytest.raises(InputError, match=field("seed", ">= 0", "-1")):
        pareto_front(quick, seed=-1)
    for argv, message in (
        (["--pop", "2"], "error: --pop: must be an integer >= 4"),
        (["--generations", "0"], "error: --generations: must be an integer >= 1"),
        (["--workers", "0"], "error: --workers: must be >= 1"),
    ):
        out = tmp_path / "never"
        assert main(["pareto", *argv, "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
        assert not out.exists()  # checked before the folder is made


def test_pareto_cli(quick, tmp_path, capsys):
    path = tmp_path / "quick.toml"
    save_scenario(quick, path)
    out = tmp_path / "par"
    argv = ["pareto", "-s", str(path), "--pop", "8", "--generations", "2", "--out", str(out)]
    assert main([*argv, "--no-progress", "--pick", "knee"]) == 0
    text = capsys.readouterr().out
    assert "picked  (knee)" in text and "RMS position error" in text
    data = json.loads((out / "pareto.json").read_text())
    assert data["pick"]["rule"] == "knee" and data["nfev"] == 16
    assert len(data["front"]) == len(np.loadtxt(out / "pareto.csv", delimiter=",", skiprows=1,
                                                ndmin=2))  # fmt: skip
    assert (out / "pareto.png").stat().st_size > 0
    # the folder holds pareto's output: another command does not write into it
    before = (out / "pareto.json").read_bytes()
    assert main(["simulate", "--gains", "1,1,0", "--out", str(out), "--no-figures"]) == 2
    assert "holds the output of imptune pareto" in capsys.readouterr().err
    assert (out / "pareto.json").read_bytes() == before
    assert not list(out.glob(".imptune-staging-*"))
