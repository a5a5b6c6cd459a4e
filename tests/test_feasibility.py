"""The feasibility-first ranking key orders every pair as Deb's rules do."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from imptune.optim import INFEASIBLE_FLOOR, Evaluated, deb_better, feasibility_rank, make_optimizer

from .messages import mentions


def _sample(rng, n):
    f = rng.choice([-1e6, -3.0, 0.0, 1e-12, 2.5, 7e4, 1e99, np.inf, np.nan], n)
    f = np.where(rng.random(n) < 0.5, rng.normal(0, 1e3, n), f)
    v = rng.choice([0.0, 0.0, 1e-14, 1e-3, 0.5, 3.0, 1e12, 1e300, np.inf], n)
    v = np.where(rng.random(n) < 0.3, rng.exponential(2.0, n), v)
    return f, v


def test_key_order_equals_debs_rules_on_every_pair():
    f, v = _sample(np.random.default_rng(0), 300)
    key = feasibility_rank(f, v)
    for i, j in itertools.combinations(range(f.size), 2):
        a_wins, b_wins = deb_better(f[i], v[i], f[j], v[j]), deb_better(f[j], v[j], f[i], v[i])
        if a_wins:
            assert key[i] < key[j], (f[i], v[i], f[j], v[j])
        elif b_wins:
            assert key[j] < key[i], (f[i], v[i], f[j], v[j])
        elif v[i] == v[j] or not (np.isfinite(f[i]) and np.isfinite(f[j])):
            pass  # Deb's rules leave these tied; the key may order them any way


def test_key_bounds_and_edge_cases():
    key = feasibility_rank(
        [1.0, 1.0, np.nan, 1.0, 2e100, 5.0], [0.0, 1e-3, 0.0, np.inf, 0.0, np.nan]
    )
    assert key[0] == 1.0  # feasible: the objective itself
    assert INFEASIBLE_FLOOR <= key[1] < key[3] < 1e103  # infinite violation: finite, worst
    assert key[2] == np.inf  # a non-finite objective ranks worst
    assert key[4] == np.inf  # a "feasible" value beyond the floor cannot be ranked: worst
    assert key[5] == key[3]  # nan violation reads as infinite
    assert np.array_equal(feasibility_rank([3.0, np.inf]), [3.0, np.inf])


def test_bad_violations_are_rejected():
    with pytest.raises(ValueError, match=mentions("violation", ">= 0", "-0.1")):
        feasibility_rank([1.0], [-0.1])
    opt = make_optimizer("random", [(0.0, 1.0)], seed=0)
    X = opt.ask()
    with pytest.raises(ValueError, match=mentions("violation", "(10,)", "11")):
        opt.tell(X, np.zeros(len(X)), np.zeros(len(X) + 1))


def test_tell_tracks_the_best_by_debs_rules():
    opt = make_optimizer("random", [(0.0, 1.0)], seed=0, options={"batch_size": 4})
    X = opt.ask()
    opt.tell(X, [0.0, 5.0, 1.0, 2.0], [0.3, 0.0, 0.1, 0.0])  # the low 0.0 is infeasible
    assert opt.best_f == 2.0 and opt.best_violation == 0.0
    assert np.array_equal(opt.best_x, X[3])
    X = opt.ask()
    opt.tell(X, [-9.0, -9.0, -9.0, -9.0], [0.01, 0.02, 0.03, 0.04])
    assert opt.best_f == 2.0  # infeasible points never replace a feasible best


def test_evaluated_is_a_named_pair():
    e = Evaluated([1.0], [0.0])
    f, v = e
    assert f == [1.0] and v == [0.0]
