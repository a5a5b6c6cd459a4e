"""Conformance suite: every registered optimizer must pass every test here.

The suite is parametrised over :func:`imptune.optim.available_optimizers`, so an
optimizer registered later is checked automatically (give it an entry in
``CONVERGENCE``).

Convergence criteria (``CONVERGENCE`` below): for the stochastic optimizers, the
median best value over seeds 0-4 within the stated evaluation budget must be below
the stated tolerance. The local methods (Nelder-Mead, Hooke-Jeeves) are
deterministic and are judged only on the sphere and Rosenbrock functions, from a
given starting point (``LOCAL_STARTS``); they are not expected to solve Rastrigin.
"""

from __future__ import annotations

import pickle
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from imptune.optim import (
    Checkpoint,
    Evaluated,
    available_optimizers,
    get_optimizer_class,
    make_optimizer,
    minimize,
)

from .messages import field, mentions

OPTIMIZERS = available_optimizers()
LOCAL = {"nelder-mead", "hooke-jeeves"}
STOCHASTIC = [name for name in OPTIMIZERS if name not in LOCAL]
CENTRE = np.array([1.2, -2.3, 0.7])


def sphere(X: np.ndarray) -> np.ndarray:
    """Shifted sphere, minimum 0 at CENTRE (d=3)."""
    return np.sum((X - CENTRE[: X.shape[1]]) ** 2, axis=1)


def rosenbrock(X: np.ndarray) -> np.ndarray:
    """Rosenbrock, minimum 0 at (1, 1)."""
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


def rastrigin(X: np.ndarray) -> np.ndarray:
    """Rastrigin, minimum 0 at the origin (off-centre in the box used)."""
    return 10.0 * X.shape[1] + np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X), axis=1)


PROBLEMS = {
    "sphere": (sphere, [(-5.0, 5.0)] * 3),
    "rosenbrock": (rosenbrock, [(-5.0, 5.0)] * 2),
    "rastrigin": (rastrigin, [(-4.0, 6.0)] * 2),
}
LOCAL_STARTS = {"sphere": [3.3, 4.1, -2.7], "rosenbrock": [-1.2, 1.0]}

# optimizer -> problem -> (max_evals, tolerance on the best value)
CONVERGENCE: dict[str, dict[str, tuple[int, float]]] = {
    "bees": {"sphere": (2000, 1e-6), "rosenbrock": (3000, 0.05), "rastrigin": (3000, 1.5)},
    "random": {"sphere": (2000, 1.0), "rosenbrock": (3000, 0.5), "rastrigin": (3000, 3.0)},
    "pso": {"sphere": (2000, 1e-6), "rosenbrock": (3000, 1e-3), "rastrigin": (3000, 1e-6)},
    "de": {"sphere": (2000, 1e-6), "rosenbrock": (3000, 1e-10), "rastrigin": (3000, 1e-6)},
    "cmaes": {"sphere": (2000, 1e-10), "rosenbrock": (3000, 1e-8), "rastrigin": (3000, 1e-6)},
    "nelder-mead": {"sphere": (2000, 1e-8), "rosenbrock": (3000, 1e-8)},
    "hooke-jeeves": {"sphere": (2000, 1e-8), "rosenbrock": (3000, 1e-6)},
    # Bayesian optimisation: few evaluations (each TPE step costs milliseconds)
    "tpe": {"sphere": (300, 0.01), "rosenbrock": (300, 0.05), "rastrigin": (300, 1.5)},
}

CONVERGENCE_CASES = [
    pytest.param(name, problem, id=f"{name}-{problem}")
    for name in OPTIMIZERS
    for problem in CONVERGENCE.get(name, {"sphere": None})
]


def test_registry_holds_the_expected_optimizers():
    assert set(OPTIMIZERS) == {
        "bees", "random", "pso", "de", "cmaes", "nelder-mead", "hooke-jeeves", "tpe"
    }
    assert set(CONVERGENCE) == set(OPTIMIZERS)


@pytest.mark.parametrize(("name", "problem"), CONVERGENCE_CASES)
def test_convergence(name, problem):
    assert name in CONVERGENCE, f"add a convergence criterion for {name!r}"
    budget, tol = CONVERGENCE[name][problem]
    fun, bounds = PROBLEMS[problem]
    if name in LOCAL:
        options = {"x0": LOCAL_STARTS[problem]}
        values = [minimize(fun, bounds, name, max_evals=budget, vectorized=True,
                           options=options).fun]
    else:
        values = [minimize(fun, bounds, name, seed=seed, max_evals=budget,
                           vectorized=True).fun for seed in range(5)]
    assert np.median(values) <= tol, values


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_every_point_is_inside_the_bounds(name, sign):
    # A linear objective drives the search into a corner of a badly scaled box.
    bounds = [(-1.0, 3.0), (10.0, 10.5), (-1e3, 1e3)]
    result = minimize(lambda X: sign * (X / [4.0, 0.5, 2e3]).sum(axis=1), bounds, name,
                      seed=3, max_evals=400, vectorized=True)
    low, high = np.array(bounds).T
    assert result.history.X.shape == (result.nfev, 3)
    assert np.all(result.history.X >= low)
    assert np.all(result.history.X <= high)
    assert np.all((result.x >= low) & (result.x <= high))


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_same_seed_gives_identical_history(name):
    fun, bounds = PROBLEMS["rastrigin"]
    a = minimize(fun, bounds, name, seed=123, max_evals=500, vectorized=True)
    b = minimize(fun, bounds, name, seed=123, max_evals=500, vectorized=True)
    assert np.array_equal(a.history.X, b.history.X)
    assert np.array_equal(a.history.f, b.history.f)
    assert np.array_equal(a.history.batch_sizes, b.history.batch_sizes)
    c = minimize(fun, bounds, name, seed=np.random.default_rng(123), max_evals=500,
                 vectorized=True)
    assert np.array_equal(a.history.X, c.history.X)
    if name not in LOCAL:
        d = minimize(fun, bounds, name, seed=124, max_evals=500, vectorized=True)
        assert not np.array_equal(a.history.X, d.history.X)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_vectorized_per_point_and_evaluator_give_the_same_run(name):
    fun, bounds = PROBLEMS["rosenbrock"]
    vectorized = minimize(fun, bounds, name, seed=5, max_evals=300, vectorized=True)
    per_point = minimize(lambda x: float(fun(x[None, :])[0]), bounds, name, seed=5,
                         max_evals=300)

    def reversed_threads(X):  # evaluate in a scrambled order on a thread pool
        with ThreadPoolExecutor(max_workers=2) as pool:
            values = list(pool.map(lambda x: float(fun(x[None, :])[0]), X[::-1]))
        return np.array(values[::-1])

    pooled = minimize(None, bounds, name, seed=5, max_evals=300, evaluator=reversed_threads)
    for other in (per_point, pooled):
        assert np.array_equal(vectorized.history.X, other.history.X)
        assert np.array_equal(vectorized.history.f, other.history.f)
        assert vectorized.fun == other.fun


def _nasty(X: np.ndarray) -> np.ndarray:
    """Sphere with nan, +inf and -inf regions away from the minimum."""
    f = sphere(X)
    f[X[:, 0] > 2.5] = np.nan
    f[X[:, 1] > 2.0] = -np.inf
    f[X[:, 2] < -3.0] = np.inf
    return f


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_non_finite_values_never_become_the_best(name):
    # The local methods start next to the nan and -inf regions, so that they meet them.
    options = {"x0": [2.3, 1.5, 0.0]} if name in LOCAL else None
    result = minimize(_nasty, [(-5.0, 5.0)] * 3, name, seed=11, max_evals=600,
                      vectorized=True, options=options)
    assert not np.all(np.isfinite(result.history.f))  # the bad regions were visited
    assert np.isfinite(result.fun) and result.fun >= 0.0
    assert result.success
    assert np.isfinite(_nasty(result.x[None, :])[0])
    assert not np.any(np.isnan(result.history.best_per_eval))
    assert np.all(result.history.best_per_iteration >= 0.0)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_all_nan_objective_is_reported_as_failure(name):
    result = minimize(lambda X: np.full(len(X), np.nan), [(0.0, 1.0)] * 2, name, seed=0,
                      max_evals=60, vectorized=True)
    assert not result.success
    assert result.fun == np.inf
    assert "no finite" in result.message
    assert result.x.shape == (2,)


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("budget", [1, 7, 50, 333])
def test_max_evals_is_never_exceeded(name, budget):
    fun, bounds = PROBLEMS["sphere"]
    result = minimize(fun, bounds, name, seed=2, max_evals=budget, vectorized=True)
    assert result.nfev <= budget
    assert result.history.nfev == result.nfev == len(result.history.best_per_eval)
    assert result.history.batch_sizes.sum() <= result.nfev
    assert result.nit == result.history.nit
    if "converged" not in result.message:
        assert result.nfev == budget


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_max_iter_counts_ask_tell_rounds(name):
    fun, bounds = PROBLEMS["sphere"]
    result = minimize(fun, bounds, name, seed=2, max_iter=4, vectorized=True)
    assert result.nit == 4 == len(result.history.best_per_iteration)
    assert result.nfev == result.history.batch_sizes.sum()
    assert np.all(np.diff(result.history.best_per_iteration) <= 0)


def _same_run(a, b):
    assert np.array_equal(a.history.X, b.history.X)
    assert np.array_equal(a.history.f, b.history.f)
    assert np.array_equal(a.history.batch_sizes, b.history.batch_sizes)
    assert np.array_equal(a.history.best_per_iteration, b.history.best_per_iteration)
    assert np.array_equal(a.x, b.x) and a.fun == b.fun
    assert (a.nfev, a.nit) == (b.nfev, b.nit)


def _iteration_budgets(name):
    return (15, 40) if name in LOCAL else (3, 8)


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize("mode", ["auto", "replay"])
def test_resume_after_max_iter_equals_uninterrupted(name, mode):
    fun, bounds = PROBLEMS["rastrigin"]
    first, total = _iteration_budgets(name)
    full = minimize(fun, bounds, name, seed=7, max_iter=total, vectorized=True)
    part = minimize(fun, bounds, name, seed=7, max_iter=first, vectorized=True)
    checkpoint = part.checkpoint
    if mode == "replay":
        checkpoint.optimizer_state = None
    resumed = minimize(fun, bounds, name, seed=7, max_iter=total, vectorized=True,
                       resume_from=checkpoint)
    _same_run(full, resumed)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_resume_after_a_truncated_batch_equals_uninterrupted(name, tmp_path):
    fun, bounds = PROBLEMS["rastrigin"]
    full = minimize(fun, bounds, name, seed=8, max_evals=140, vectorized=True)
    part = minimize(fun, bounds, name, seed=8, max_evals=51, vectorized=True)
    path = tmp_path / "checkpoint.pkl"
    part.checkpoint.save(path)
    calls = []

    def counted(X):
        calls.append(len(X))
        return fun(X)

    resumed = minimize(counted, bounds, name, max_evals=140, vectorized=True,
                       resume_from=Checkpoint.load(path))
    _same_run(full, resumed)
    assert sum(calls) == resumed.nfev - part.nfev  # nothing was evaluated twice


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_resume_from_a_callback_checkpoint(name):
    fun, bounds = PROBLEMS["sphere"]
    first, total = _iteration_budgets(name)
    saved = {}

    def callback(state):
        if state.iteration == first:
            saved["checkpoint"] = pickle.loads(pickle.dumps(state.checkpoint()))

    full = minimize(fun, bounds, name, seed=9, max_iter=total, vectorized=True,
                    callback=callback)
    resumed = minimize(fun, bounds, name, max_iter=total, vectorized=True,
                       resume_from=saved["checkpoint"])
    _same_run(full, resumed)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_callback_returning_true_stops_the_run(name):
    fun, bounds = PROBLEMS["sphere"]
    seen = []

    def callback(state):
        seen.append((state.iteration, state.nfev, state.fun))
        assert state.x.shape == (3,) and state.X.shape[0] == state.f.shape[0]
        return state.iteration == 2

    result = minimize(fun, bounds, name, seed=1, max_iter=50, vectorized=True,
                      callback=callback)
    assert result.nit == 2 and [s[0] for s in seen] == [1, 2]
    assert seen[-1][1] == result.nfev and "callback" in result.message


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_state_dict_or_replay_restores_the_optimizer(name):
    bounds = PROBLEMS["rastrigin"][1]
    opt = make_optimizer(name, bounds, seed=21)
    for _ in range(4):
        X = opt.ask()
        opt.tell(X, rastrigin(X))
    if get_optimizer_class(name).supports_state_dict:
        state = pickle.loads(pickle.dumps(opt.state_dict()))
        restored = make_optimizer(name, bounds, seed=999)
        restored.load_state_dict(state)
    else:
        cls = type(opt).__name__
        with pytest.raises(NotImplementedError, match=mentions(cls, "imptune.optim.replay")):
            opt.state_dict()
        with pytest.raises(TypeError, match=mentions(cls, "pickled", "imptune.optim.replay")):
            pickle.dumps(opt)
        restored = None
    for _ in range(4):
        X = opt.ask()
        if restored is not None:
            assert np.array_equal(X, restored.ask())
            restored.tell(X, rastrigin(X))
        opt.tell(X, rastrigin(X))
    opt.close()


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_ask_is_idempotent_and_tell_is_checked(name):
    opt = make_optimizer(name, [(0.0, 1.0)] * 2, seed=0)
    with pytest.raises(RuntimeError):
        opt.tell(np.zeros((1, 2)), [0.0])
    X = opt.ask()
    assert X is opt.ask()
    assert not X.flags.writeable
    n = X.shape[0]
    with pytest.raises(ValueError, match=field("tell", "f", f"({n},)", f"({n + 1},)")):
        opt.tell(X, np.zeros(X.shape[0] + 1))
    with pytest.raises(ValueError, match=field("tell", "X", "ask()", f"({n}, 2)")):
        opt.tell(X + 0.5, np.zeros(X.shape[0]))
    opt.tell(X.copy(), np.arange(X.shape[0], dtype=float))
    assert opt.nit == 1 and opt.nfev == X.shape[0] and opt.best_f == 0.0
    assert np.array_equal(opt.best_x, X[0])
    opt.close()


@pytest.mark.parametrize("name", OPTIMIZERS)
@pytest.mark.parametrize(
    ("bounds", "match"),
    [
        ([(1.0, 0.0)], field("bounds", "p_min < p_max", "p_min=1.0", "p_max=0.0")),
        ([(0.0, 1.0), (2.0, 2.0)], field("bounds", "dimension 1", "p_min=2.0", "p_max=2.0")),
        ([], field("bounds", "(d, 2)", "(0,)")),
        ([(0.0, np.inf)], field("bounds", "p_max", "finite", "[inf]")),
        ([(np.nan, 1.0)], field("bounds", "p_min", "finite", "[nan]")),
        ([0.0, 1.0], field("bounds", "(d, 2)", "(2,)")),
        ([(0.0, 1.0, 2.0)], field("bounds", "(d, 2)", "(1, 3)")),
    ],
)
def test_bad_bounds_are_rejected(name, bounds, match):
    with pytest.raises(ValueError, match=match):
        make_optimizer(name, bounds)


# ------------------------------------------------------------------ constraints
# Sphere around CENTRE subject to x[0] >= 2: the unconstrained minimum (x[0] = 1.2) is
# infeasible, the constrained one is (2, -2.3, 0.7) with value 0.8**2 = 0.64.
CONSTRAINED_OPTIMUM = 0.64
# optimizer -> tolerance on the best feasible value above CONSTRAINED_OPTIMUM
CONSTRAINED_TOLERANCE = {"random": 2.5, "tpe": 0.1}
CONSTRAINED_BUDGET = {"tpe": 400}  # evaluations (default 2000)
INFEASIBLE_START = [-3.0, 4.1, -2.7]


def constrained_sphere(X: np.ndarray) -> Evaluated:
    return Evaluated(sphere(X), np.maximum(0.0, 2.0 - X[:, 0]) / 2.0)


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_constraints_are_honoured_feasibility_first(name):
    options = {"x0": INFEASIBLE_START} if name in LOCAL else None
    seeds = [0] if name in LOCAL else range(3)
    tol = CONSTRAINED_TOLERANCE.get(name, 0.02)
    for seed in seeds:
        result = minimize(constrained_sphere, [(-5.0, 5.0)] * 3, name, seed=seed,
                          max_evals=CONSTRAINED_BUDGET.get(name, 2000), vectorized=True,
                          options=options)
        assert result.constrained and result.feasible and result.violation == 0.0
        assert result.x[0] >= 2.0  # the unconstrained minimum would have x[0] = 1.2
        assert CONSTRAINED_OPTIMUM - 1e-9 <= result.fun <= CONSTRAINED_OPTIMUM + tol, (
            seed, result.fun, result.x)
        h = result.history
        assert h.violation.shape == (result.nfev,)
        # the reported best is the best by Deb's rules over the whole history
        feasible = h.violation == 0.0
        assert result.fun == h.f[feasible].min()
        assert h.best_per_eval[-1] == result.fun and h.best_violation_per_eval[-1] == 0.0


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_without_a_feasible_point_the_least_violation_wins(name):
    # x[0] >= 6 is outside the box [-5, 5]: nothing is feasible; the least violation
    # is at x[0] = 5, whatever the objective says there.
    def impossible(X):
        return Evaluated(-X[:, 0] ** 0 + sphere(X), np.maximum(0.0, 6.0 - X[:, 0]))

    options = {"x0": INFEASIBLE_START} if name in LOCAL else None
    result = minimize(impossible, [(-5.0, 5.0)] * 3, name, seed=1, max_evals=600,
                      vectorized=True, options=options)
    assert result.success and not result.feasible
    assert "no feasible point" in result.message
    assert result.violation == result.history.violation.min()
    assert result.violation < 1.6  # it moved towards the boundary x[0] = 5


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_constrained_resume_equals_uninterrupted(name):
    first, total = _iteration_budgets(name)
    options = {"x0": INFEASIBLE_START} if name in LOCAL else None
    bounds = [(-5.0, 5.0)] * 3
    full = minimize(constrained_sphere, bounds, name, seed=7, max_iter=total,
                    vectorized=True, options=options)
    part = minimize(constrained_sphere, bounds, name, seed=7, max_iter=first,
                    vectorized=True, options=options)
    checkpoint = part.checkpoint
    checkpoint.optimizer_state = None  # replay: the violations must be replayed too
    resumed = minimize(constrained_sphere, bounds, name, seed=7, max_iter=total,
                       vectorized=True, options=options, resume_from=checkpoint)
    _same_run(full, resumed)
    assert np.array_equal(full.history.violation, resumed.history.violation)
    assert resumed.violation == full.violation


@pytest.mark.parametrize("name", OPTIMIZERS)
def test_all_feasible_constrained_run_equals_the_unconstrained_run(name):
    # Zero violation everywhere: the ranking key is the objective itself.
    fun, bounds = PROBLEMS["rastrigin"]
    plain = minimize(fun, bounds, name, seed=4, max_evals=300, vectorized=True)
    zero = minimize(lambda X: Evaluated(fun(X), np.zeros(len(X))), bounds, name, seed=4,
                    max_evals=300, vectorized=True)
    _same_run(plain, zero)
