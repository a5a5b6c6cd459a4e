"""Registry, bounds, minimize() arguments, results and resume error handling."""

from __future__ import annotations

import copy
import gc
import pickle
import threading

import numpy as np
import pytest
import scipy.optimize

from imptune.optim import (
    DEFAULT_MAX_ITER,
    Bounds,
    HookeJeeves,
    Optimizer,
    OptimizeResult,
    RandomSearch,
    as_bounds,
    available_optimizers,
    get_optimizer_class,
    make_optimizer,
    minimize,
    register_optimizer,
    replay,
    restore_optimizer,
)
from imptune.optim.base import _REGISTRY, NonFinitePenalty

from .messages import field, mentions


def sphere(X):
    return np.sum(X**2, axis=1)


def test_duplicate_registration_is_rejected():
    with pytest.raises(ValueError, match=mentions("'bees'", "registered")):
        @register_optimizer("bees")
        class Again(RandomSearch):
            pass

    with pytest.raises(ValueError, match=mentions("'nelder-mead'", "registered")):
        @register_optimizer("Nelder_Mead")  # same name once normalised
        class Again2(RandomSearch):
            pass


def test_registering_a_new_optimizer_makes_it_available():
    try:

        @register_optimizer("test-corner")
        class Corner(Optimizer):
            def _ask(self):
                return self.bounds.lower[None, :].copy()

            def _tell(self, X, f):
                self._finish("done after one point")

        assert "test-corner" in available_optimizers()
        result = minimize(sphere, [(1.0, 2.0)], "test-corner", vectorized=True)
        assert result.nfev == 1 and "converged" in result.message
    finally:
        _REGISTRY.pop("test-corner", None)
    with pytest.raises(TypeError):
        register_optimizer("not-a-class")(object)


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(ValueError, match=mentions("'simplex'", "bees", "nelder-mead")):
        make_optimizer("simplex", [(0, 1)])
    with pytest.raises(ValueError, match=mentions("'powell'", "nelder-mead")):
        minimize(sphere, [(0, 1)], "powell")
    assert get_optimizer_class("Nelder_Mead") is get_optimizer_class("nelder-mead")


def test_unknown_option_names_the_key_and_the_allowed_ones():
    with pytest.raises(ValueError, match=mentions("'nghh'", "'bees'", "n, m, e, nep, nsp, ngh")):
        make_optimizer("bees", [(0, 1)], options={"nghh": 0.2})
    with pytest.raises(ValueError, match=mentions("unknown", "'seed'", "swarm_size")):
        make_optimizer("pso", [(0, 1)], options={"seed": 1})
    assert get_optimizer_class("pso").default_options()["w"] == 0.7298


@pytest.mark.parametrize(
    ("name", "options", "match"),
    [
        ("pso", {"swarm_size": 1}, field("swarm_size", "[2, inf]", "1")),
        ("pso", {"w": 1.5}, field("w", "[0.0, 1.0)", "1.5")),
        ("random", {"batch_size": 0}, field("batch_size", "0")),
        ("de", {"strategy": "best3bin"}, field("strategy", "best1bin", "'best3bin'")),
        ("de", {"mutation": (1.0, 0.5)}, field("mutation", "min < max", "(1.0, 0.5)")),
        ("de", {"recombination": 1.5}, field("recombination", "1.5")),
        ("cmaes", {"sigma0": 0.0}, field("sigma0", "0.0")),
        ("cmaes", {"cma_options": {"bounds": [0, 1]}}, field("cma_options", "'bounds'")),
        ("nelder-mead", {"x0": [2.0]}, field("x0", "bounds", "[2.0]")),
        ("nelder-mead", {"step": 0.7}, field("step", "0.7")),
        ("hooke-jeeves", {"x0": [0.5, 0.5]}, field("x0", "(1,)", "(2,)")),
        ("hooke-jeeves", {"reduction": 1.0}, field("reduction", "1.0")),
        ("hooke-jeeves", {"tol": 0.0}, field("tol", "0.0")),
    ],
)
def test_option_values_are_validated(name, options, match):
    with pytest.raises(ValueError, match=match):
        make_optimizer(name, [(0.0, 1.0)], options=options)


def test_bounds_forms():
    pairs = as_bounds([(0, 1), (-2, 3)])
    assert pairs == Bounds([0, -2], [1, 3])
    assert as_bounds(scipy.optimize.Bounds([0, -2], [1, 3])) == pairs
    assert as_bounds(pairs) is pairs
    assert np.array_equal(pairs.as_array(), [[0, 1], [-2, 3]])
    assert np.array_equal(pairs.width, [1, 5]) and pairs.dim == 2
    with pytest.raises(ValueError, match=field("bounds", "p_min", "p_max", "2", "1")):
        Bounds([0, 1], [2])
    with pytest.raises(ValueError, match=field("bounds", "p_min", "empty")):
        Bounds([], [])


def test_result_fields_and_history():
    result = minimize(sphere, [(-1, 2)] * 2, "random", seed=0, max_iter=5, vectorized=True)
    assert isinstance(result, OptimizeResult) and isinstance(result, scipy.optimize.OptimizeResult)
    for key in ("x", "fun", "nfev", "nit", "success", "message", "history", "checkpoint"):
        assert key in result
    h = result.history
    assert h.X.shape == (50, 2) and h.f.shape == (50,)
    assert np.array_equal(h.f, sphere(h.X))
    assert np.array_equal(h.best_per_eval, np.minimum.accumulate(h.f))
    assert np.array_equal(h.best_per_iteration, h.best_per_eval[9::10])
    assert result.fun == h.best_per_eval[-1] == sphere(result.x[None])[0]
    assert result.success and result.method == "random"


def test_default_budget():
    result = minimize(sphere, [(-1, 2)], "random", seed=0, vectorized=True)
    assert result.nit == DEFAULT_MAX_ITER == 100


def test_both_budgets_the_first_reached_wins():
    result = minimize(
        sphere, [(-1, 2)], "random", seed=0, max_iter=3, max_evals=1000, vectorized=True
    )
    assert result.nit == 3 and result.nfev == 30
    result = minimize(
        sphere, [(-1, 2)], "random", seed=0, max_iter=30, max_evals=45, vectorized=True
    )
    assert result.nit == 4 and result.nfev == 45 and "cut short" in result.message


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_iter": 0}, field("max_iter", "[1, inf]", "0")),
        ({"max_evals": -5}, field("max_evals", "integer", "-5")),
        ({"max_evals": 2.5}, field("max_evals", "integer", "2.5")),
    ],
)
def test_bad_budgets(kwargs, match):
    with pytest.raises(ValueError, match=match):
        minimize(sphere, [(0, 1)], "random", vectorized=True, **kwargs)


def test_bad_objectives():
    with pytest.raises(ValueError, match=field("fun", "callable", "None")):
        minimize(None, [(0, 1)], "random")
    with pytest.raises(ValueError, match=mentions("objective", "1 values", "10 points")):
        minimize(lambda X: [0.0], [(0, 1)], "random", vectorized=True)
    with pytest.raises(TypeError, match=mentions("objective", "real numbers", "'abc'")):
        minimize(lambda x: "abc", [(0, 1)], "random")


def test_the_objective_gets_a_private_copy():
    def vandal(X):
        values = sphere(X)
        X[:] = 99.0  # must not corrupt the optimizer or the history
        return values

    result = minimize(vandal, [(0, 1)] * 2, "bees", seed=1, max_iter=5, vectorized=True)
    assert np.all(result.history.X <= 1.0)


def test_resume_rejects_mismatched_arguments():
    part = minimize(sphere, [(0, 1)] * 2, "bees", seed=1, max_iter=3, vectorized=True)
    with pytest.raises(ValueError, match=field("resume_from", "'bees'", "'pso'")):
        minimize(sphere, [(0, 1)] * 2, "pso", resume_from=part, vectorized=True)
    with pytest.raises(ValueError, match=field("resume_from", "bounds")):
        minimize(sphere, [(0, 2)] * 2, "bees", resume_from=part, vectorized=True)
    with pytest.raises(ValueError, match=field("resume_from", "options", "{'ngh': 0.2}")):
        minimize(
            sphere, [(0, 1)] * 2, "bees", resume_from=part, options={"ngh": 0.2}, vectorized=True
        )
    with pytest.raises(ValueError, match=field("resume_from", "seed", "1")):
        minimize(sphere, [(0, 1)] * 2, "bees", resume_from=part, seed=2, vectorized=True)
    with pytest.raises(ValueError, match=field("resume_from", "Checkpoint")):
        minimize(sphere, [(0, 1)] * 2, "bees", resume_from="checkpoint.pkl")
    # The same integer seed is accepted.
    full = minimize(
        sphere, [(0, 1)] * 2, "bees", resume_from=part, seed=1, max_iter=5, vectorized=True
    )
    assert full.nit == 5


def test_replay_detects_divergence():
    part = minimize(sphere, [(0, 1)] * 2, "pso", seed=1, max_iter=3, vectorized=True)
    other = make_optimizer("pso", [(0, 1)] * 2, seed=2)
    ck = part.checkpoint
    with pytest.raises(RuntimeError, match=mentions("replay", "diverged", "iteration 1")):
        replay(other, ck.X, ck.f, ck.batch_sizes)
    with pytest.raises(ValueError, match=mentions("optimizer state", "'replay'")):
        ck.optimizer_state = None
        restore_optimizer(ck, mode="state")
    restored = restore_optimizer(ck, mode="replay")
    assert restored.nit == 3 and restored.nfev == 60


def test_finished_optimizer_refuses_to_ask():
    opt = HookeJeeves([(0.0, 1.0)], tol=0.2, step=0.25)
    while not opt.done:
        X = opt.ask()
        opt.tell(X, sphere(X))
    assert "tol" in opt.message
    with pytest.raises(RuntimeError, match=mentions("HookeJeeves", "stopped")):
        opt.ask()


def test_non_finite_penalty():
    penalty = pickle.loads(pickle.dumps(copy.deepcopy(NonFinitePenalty())))
    assert penalty.worst is None
    assert np.array_equal(penalty(np.array([np.inf, np.inf])), [1e100, 1e100])
    out = penalty(np.array([1.0, -3.0, np.inf]))
    assert out.tolist() == [1.0, -3.0, 2.0]
    out = penalty(np.array([np.inf]))
    assert out.tolist() == [2.0]


def _bridge_threads():
    # the bridges' threads only: evaluate's pool keeps its threads on purpose
    return [t for t in threading.enumerate() if t.name.startswith("imptune-bridge-")]


def test_bridge_threads_stop_on_close_and_on_garbage_collection():
    opt = make_optimizer("de", [(0.0, 1.0)] * 2, seed=0)
    opt.ask()
    thread = opt._bridge._thread
    assert thread.is_alive()
    opt.close()
    thread.join(5.0)
    assert not thread.is_alive()

    opt = make_optimizer("nelder-mead", [(0.0, 1.0)] * 2)
    opt.tell(opt.ask(), [1.0])
    thread = opt._bridge._thread
    del opt
    gc.collect()
    thread.join(5.0)
    assert not thread.is_alive()

    minimize(sphere, [(0.0, 1.0)] * 2, "de", seed=0, max_iter=3, vectorized=True)
    gc.collect()
    for t in _bridge_threads():
        t.join(5.0)
    assert not _bridge_threads()


def test_a_rejected_tell_leaves_the_bridge_usable():
    opt = make_optimizer("de", [(0.0, 1.0)] * 2, seed=0)
    X = opt.ask()
    with pytest.raises(ValueError, match=field("tell", "f", "(30,)", "(1,)")):
        opt.tell(X, [1.0])  # rejected before it reaches scipy; the bridge still waits
    opt.tell(X, np.zeros(len(X)))
    assert opt.nit == 1
    opt.close()
