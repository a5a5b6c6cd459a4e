"""The Bayesian optimizer (Optuna TPE): missing-extra message, batches, tuning a scenario."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import imptune
from imptune.optim import make_optimizer, minimize
from imptune.scenario import with_values
from imptune.tuning import TuningSettings, tune

from .messages import mentions


def test_missing_optuna_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "optuna", None)  # import optuna now raises ImportError
    with pytest.raises(ValueError, match=r'pip install "imptune\[bayes\]"'):
        make_optimizer("tpe", [(0.0, 1.0)], seed=0)


def test_batches_are_distinct_points_inside_the_bounds():
    opt = make_optimizer("tpe", [(0.0, 1.0), (-2.0, 2.0)], seed=0, options={"batch_size": 6})
    for _ in range(4):
        X = opt.ask()
        assert X.shape == (6, 2) and opt.bounds.contains(X)
        assert len({tuple(x) for x in X}) == 6
        opt.tell(X, np.sum(X**2, axis=1))
    assert opt.nfev == 24


def test_tpe_beats_random_search_at_the_same_budget():
    def f(X):
        return np.sum((X - 0.3) ** 2, axis=1)

    tpe = [minimize(f, [(-5, 5)] * 3, "tpe", seed=s, max_evals=150, vectorized=True).fun
           for s in range(3)]  # fmt: skip
    rnd = [minimize(f, [(-5, 5)] * 3, "random", seed=s, max_evals=150, vectorized=True).fun
           for s in range(3)]  # fmt: skip
    assert np.median(tpe) < 0.2 * np.median(rnd)


def test_bad_options_name_the_field():
    with pytest.raises(ValueError, match=mentions("batch_size", "[1, inf]", "0")):
        make_optimizer("tpe", [(0.0, 1.0)], options={"batch_size": 0})
    with pytest.raises(ValueError, match=mentions("unknown", "'n_trials'", "batch_size")):
        make_optimizer("tpe", [(0.0, 1.0)], options={"n_trials": 3})


def test_tune_a_scenario_with_tpe():
    sc = with_values(
        imptune.paper_scenario(), {f"task.segments[{k}].duration": 0.4 for k in range(7)}
    )
    settings = TuningSettings.from_scenario(sc, optimizer="tpe", evals=24, seed=1,
                                            options={"batch_size": 4})  # fmt: skip
    res = tune(sc, settings, progress=False, figures=False)
    assert res.optimize.nfev == 24 and res.optimize.nit == 6
    assert res.fun == imptune.simulate(sc, res.x).objective
    again = tune(sc, settings, progress=False, figures=False)
    np.testing.assert_array_equal(again.optimize.history.X, res.optimize.history.X)
