"""Tests specific to the Bees Algorithm: counts, patches, shrinking, abandonment."""

from __future__ import annotations

import numpy as np
import pytest

from imptune.optim import BeesAlgorithm, minimize

from .messages import field

BOX = [(-5.0, 5.0), (0.0, 2.0), (10.0, 30.0)]
WIDTH = np.array([10.0, 2.0, 20.0])


def sphere(X: np.ndarray) -> np.ndarray:
    return np.sum(X**2, axis=1)


def run(opt: BeesAlgorithm, fun, iterations: int) -> list[np.ndarray]:
    """Drive ``opt`` for ``iterations`` ask/tell rounds; return the batches."""
    batches = []
    for _ in range(iterations):
        X = opt.ask()
        batches.append(X)
        opt.tell(X, fun(X))
    return batches


def constant(X: np.ndarray) -> np.ndarray:
    return np.ones(len(X))


def test_table3_evaluation_counts():
    result = minimize(sphere, BOX, "bees", seed=0, max_iter=6, vectorized=True)
    assert result.history.batch_sizes.tolist() == [10] + [32] * 5
    assert result.nfev == 10 + 5 * 32
    opt = BeesAlgorithm(BOX)
    assert (opt.initial_evaluations, opt.evaluations_per_iteration) == (10, 32)


@pytest.mark.parametrize(
    ("params", "per_iteration"),
    [
        ({"n": 20, "m": 5, "e": 2, "nep": 7, "nsp": 2}, 15 + 14 + 6),
        ({"n": 7, "m": 7, "e": 7, "nep": 4, "nsp": 1}, 28),  # no scouts, all elite
        ({"n": 1, "m": 1, "e": 1, "nep": 1, "nsp": 1}, 1),
    ],
)
def test_evaluation_count_formula(params, per_iteration):
    opt = BeesAlgorithm(BOX, seed=1, **params)
    assert opt.evaluations_per_iteration == per_iteration
    sizes = [len(X) for X in run(opt, sphere, 4)]
    assert sizes == [params["n"]] + [per_iteration] * 3


def test_foragers_stay_in_their_patch_and_scouts_cover_the_box():
    opt = BeesAlgorithm(BOX, seed=3, ngh=0.05, shrinking=False)
    run(opt, sphere, 3)
    sites = opt.sites
    X = opt.ask()
    offsets = np.repeat(np.arange(7), [5] * 4 + [3] * 3)
    foragers = X[: len(offsets)]
    half = sites.ngh[offsets, None] * WIDTH
    assert np.all(np.abs(foragers - sites.x[offsets]) <= half * (1 + 1e-12))
    # The patch really has half-width ngh * range: offsets fill most of it.
    big = BeesAlgorithm([(0.0, 400.0)], seed=0, ngh=0.0025, n=1, m=1, e=1, nep=2000)
    run(big, lambda X: X[:, 0], 1)
    centre = big.sites.x[0, 0]
    spread = big.ask()[:, 0] - centre
    assert spread.min() < -0.95 and spread.max() > 0.95 and np.abs(spread).max() <= 1.0
    # Scouts (the last n - m rows) are spread over the box.
    scouts = np.concatenate([opt.ask()[-3:]] + [b[-3:] for b in run(opt, sphere, 30)])
    assert np.all(scouts.max(axis=0) - scouts.min(axis=0) > 0.5 * WIDTH)


def test_initial_population_is_a_latin_hypercube():
    opt = BeesAlgorithm([(0.0, 1.0)] * 4, seed=5, n=16, m=4, e=2)
    X = opt.ask()
    for column in X.T:
        assert sorted(np.floor(column * 16).astype(int).tolist()) == list(range(16))
    uniform = BeesAlgorithm([(0.0, 1.0)] * 4, seed=5, n=16, m=4, e=2, init="uniform")
    assert not np.array_equal(uniform.ask(), X)


def test_sites_are_the_best_points_sorted():
    opt = BeesAlgorithm(BOX, seed=0)
    (X,) = run(opt, sphere, 1)
    order = np.argsort(sphere(X))[:7]
    assert np.array_equal(opt.sites.x, X[order])
    assert np.all(np.diff(opt.sites.f) >= 0)
    run(opt, sphere, 5)
    assert np.all(np.diff(opt.sites.f) >= 0)
    assert opt.best_f == opt.sites.f[0]


def test_shrinking_without_improvement():
    opt = BeesAlgorithm(BOX, seed=0, abandonment=False)
    run(opt, constant, 1)
    for k in range(1, 6):
        run(opt, constant, 1)
        # Ties never beat a site, so sites keep their centre, shrink and stagnate.
        assert np.allclose(opt.sites.ngh, 0.1 * 0.8**k)
        assert np.all(opt.sites.stagnation == k)
    no_shrink = BeesAlgorithm(BOX, seed=0, shrinking=False, abandonment=False)
    run(no_shrink, constant, 6)
    assert np.all(no_shrink.sites.ngh == 0.1)
    assert np.all(no_shrink.sites.stagnation == 5)


def test_improving_sites_keep_their_patch_and_reset_stagnation():
    counter = iter(range(10**6))

    def ever_better(X):  # every new evaluation beats all earlier ones
        return -np.array([next(counter) for _ in X], dtype=float)

    opt = BeesAlgorithm(BOX, seed=0, shrink_factor=0.5, stlim=2)
    run(opt, constant, 2)  # one failed iteration: every patch shrinks once
    assert np.allclose(opt.sites.ngh, 0.05)
    run(opt, ever_better, 1)
    moved = opt.sites.ngh == 0.05  # former sites, now moved to a better forager
    assert moved.sum() >= 4 and np.all(opt.sites.stagnation == 0)
    assert np.all(opt.sites.ngh[~moved] == 0.1)  # the scouts that made it in


def test_abandonment_replaces_stagnant_sites():
    opt = BeesAlgorithm(BOX, seed=0, stlim=3)
    run(opt, constant, 3)  # initial population + 2 failures
    assert np.all(opt.sites.stagnation == 2) and not opt.sites.abandoned.any()
    (X,) = run(opt, constant, 1)  # third failure: all 7 sites are abandoned
    sites = opt.sites
    # The 3 scouts of that iteration take the first slots as fresh sites...
    assert np.array_equal(sites.x[:3], X[-3:])
    assert np.all(sites.stagnation[:3] == 0) and np.all(sites.ngh[:3] == 0.1)
    # ...and the 4 remaining abandoned slots are re-seeded by scouting.
    assert sites.abandoned.tolist() == [False] * 3 + [True] * 4
    X = opt.ask()
    rows = np.repeat(np.arange(7), [5] * 4 + [3] * 3)
    mask = rows >= 3
    reseed = X[: rows.size][mask]
    patch = sites.ngh[3] * WIDTH
    assert np.all(np.abs(reseed - sites.x[rows[mask]]).max(axis=0) > 4 * patch)
    opt.tell(X, constant(X))
    sites = opt.sites
    assert not sites.abandoned.any()
    assert np.all(sites.stagnation[sites.ngh == 0.1] == 0)


def test_abandonment_can_be_switched_off():
    opt = BeesAlgorithm(BOX, seed=0, stlim=3, abandonment=False)
    first = run(opt, constant, 1)[0]
    run(opt, constant, 8)
    assert np.all(opt.sites.stagnation == 8) and not opt.sites.abandoned.any()
    assert np.array_equal(opt.sites.x, first[:7])  # stable ranking keeps the sites


def test_the_best_point_survives_abandonment():
    calls = {"n": 0}

    def first_is_best(X):  # the very first evaluated point is the unique optimum
        values = np.ones(len(X))
        if calls["n"] == 0:
            values[0] = 0.0
        calls["n"] += len(X)
        return values

    result = minimize(None, BOX, "bees", seed=4, max_iter=30, evaluator=first_is_best,
                      options={"stlim": 2})
    assert result.fun == 0.0
    assert np.array_equal(result.x, result.history.X[0])
    assert np.all(result.history.best_per_iteration == 0.0)


def test_nan_initial_population_recovers():
    calls = {"n": 0}

    def nan_first(X):
        calls["n"] += 1
        return np.full(len(X), np.nan) if calls["n"] == 1 else sphere(X)

    result = minimize(nan_first, BOX, "bees", seed=0, max_iter=20, vectorized=True)
    assert np.isfinite(result.fun)
    assert result.history.best_per_iteration[0] == np.inf


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"e": 8}, field("e", "m=7", "[1, 7]", "8")),
        ({"m": 11}, field("m", "n=10", "[1, 10]", "11")),
        ({"n": 0}, field("n", "[1, inf]", "0")),
        ({"n": -3}, field("n", "[1, inf]", "-3")),
        ({"e": 0}, field("e", "[1, 7]", "0")),
        ({"nep": 0}, field("nep", "[1, inf]", "0")),
        ({"nsp": -1}, field("nsp", "[1, inf]", "-1")),
        ({"n": 2.5}, field("n", "integer", "2.5")),
        ({"m": True}, field("m", "integer", "True")),
        ({"ngh": 0.0}, field("ngh", "(0.0, 1.0]", "0.0")),
        ({"ngh": -0.1}, field("ngh", "(0.0, 1.0]", "-0.1")),
        ({"ngh": 1.5}, field("ngh", "(0.0, 1.0]", "1.5")),
        ({"ngh": float("nan")}, field("ngh", "finite", "nan")),
        ({"shrink_factor": 0.0}, field("shrink_factor", "(0.0, 1.0]", "0.0")),
        ({"shrink_factor": 1.2}, field("shrink_factor", "(0.0, 1.0]", "1.2")),
        ({"stlim": 0}, field("stlim", "[1, inf]", "0")),
        ({"shrinking": "yes"}, field("shrinking", "True", "False", "'yes'")),
        ({"abandonment": 1}, field("abandonment", "True", "False", "1")),
        ({"init": "sobol"}, field("init", "'lhs'", "'uniform'", "'sobol'")),
    ],
)
def test_parameter_validation(params, match):
    with pytest.raises(ValueError, match=match):
        BeesAlgorithm(BOX, **params)


def test_seed_accepts_int_and_generator_but_not_junk():
    a = BeesAlgorithm(BOX, seed=3).ask()
    b = BeesAlgorithm(BOX, seed=np.random.default_rng(3)).ask()
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match=field("seed", "Generator", "'three'")):
        BeesAlgorithm(BOX, seed="three")
    with pytest.raises(ValueError, match=field("seed", "non-negative", "-1")):
        BeesAlgorithm(BOX, seed=-1)
