"""Benchmark: our Bees Algorithm against the ``bees-algorithm`` package (and friends).

Two measurements, printed as tables (no assertions):

1. Solution quality at a fixed evaluation budget: best objective value over
   ``--seeds`` independent runs (median and inter-quartile range) on the sphere,
   Rosenbrock and Rastrigin functions. Two like-for-like pairs are run: our
   ``"bees"`` optimizer with its defaults (Table 3: n=10, m=7, e=4, nep=5, nsp=3,
   ngh=0.1, shrinking 0.8, stlim 10) against the package with the same parameters
   mapped to its conventions; and the package with its own defaults against our
   implementation with those same parameters (n=15, m=5, e=1, nep=15, nsp=10,
   ngh=0.5). Every contender is stopped before exceeding the budget; the number of
   evaluations actually used is printed (the package can only run whole iterations
   and spends a full iteration on its initial population). Optionally the other
   registered optimizers are run on the same budget (``--all``); the local methods
   (Nelder-Mead, Hooke-Jeeves) then start from a uniform random point drawn from
   the seed (their default start, the centre of the box, is the optimum of the
   sphere and Rastrigin functions) and may stop before the budget.
2. Bookkeeping overhead per iteration, objective excluded: the time of an
   iteration with a trivial objective, minus the time of the objective calls
   themselves, in ms per iteration, for both implementations.

Parameter mapping to the package (``bees_algorithm`` 2.x):
``BeesParameters.from_total_population(n_scouts=n, n_sites=m, n_elite_sites=e,
n_foragers_elite=nep, n_foragers_site=nsp, stagnation_limit=stlim,
shrink_factor=1 - our_shrink_factor)`` and ``initial_ngh = 2 * ngh`` (the package
reads ``ngh`` as a fraction of the half-range).

Usage::

    python benchmarks/bench_optimizers.py [--seeds 100] [--dim 3] [--iterations 100] [--all]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from imptune.optim import BeesAlgorithm, available_optimizers, minimize

try:
    from bees_algorithm import BeesAlgorithm as PackageBees
    from bees_algorithm import BeesParameters, SearchSpace
except ImportError:  # pragma: no cover - optional dependency
    PackageBees = None

Batch = Callable[[np.ndarray], np.ndarray]


def sphere(X: np.ndarray) -> np.ndarray:
    """Sphere, minimum 0 at the origin."""
    return np.sum(X**2, axis=1)


def rosenbrock(X: np.ndarray) -> np.ndarray:
    """Rosenbrock, minimum 0 at (1, ..., 1)."""
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (1.0 - X[:, :-1]) ** 2, axis=1)


def rastrigin(X: np.ndarray) -> np.ndarray:
    """Rastrigin, minimum 0 at the origin."""
    return 10.0 * X.shape[1] + np.sum(X**2 - 10.0 * np.cos(2.0 * np.pi * X), axis=1)


PROBLEMS: dict[str, tuple[Batch, float]] = {
    "sphere": (sphere, 5.12),
    "rosenbrock": (rosenbrock, 2.048),
    "rastrigin": (rastrigin, 5.12),
}


@dataclass
class Counter:
    """Vectorised objective that counts its evaluations."""

    fun: Batch
    count: int = 0

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        self.count += X.shape[0]
        return self.fun(X)


def package_parameters(defaults: bool) -> tuple[object, float]:
    """Package parameters and initial ngh (fraction of the half-range)."""
    if defaults:
        return BeesParameters(), 1.0
    ours = BeesAlgorithm([(0.0, 1.0)])
    params = BeesParameters.from_total_population(
        n_scouts=ours.n, n_sites=ours.m, n_elite_sites=ours.e,
        n_foragers_elite=ours.nep, n_foragers_site=ours.nsp,
        stagnation_limit=ours.stlim, shrink_factor=1.0 - ours.shrink_factor,
    )
    return params, 2.0 * ours.ngh


def run_package(fun: Batch, half: float, dim: int, budget: int, seed: int,
                defaults: bool) -> tuple[float, int]:
    """Best value and evaluations used by the package within ``budget``."""
    params, ngh = package_parameters(defaults)
    counter = Counter(fun)
    space = SearchSpace(lower=[-half] * dim, upper=[half] * dim, initial_ngh=[ngh] * dim)
    per_iteration = params.evaluations_per_iteration
    if per_iteration > budget:
        raise ValueError("budget smaller than the package's initial population")
    algorithm = PackageBees(counter, space, params, direction="minimize", vectorized=True,
                            seed=seed)
    while counter.count + per_iteration <= budget:
        algorithm.step()
    return float(algorithm.best.score), counter.count


# The package's defaults (bees_algorithm 2.x) in our conventions: 10 exclusive scouts
# plus 5 sites, initial_ngh = 1 of the half-range, shrink_factor 0.2, stagnation 10.
PACKAGE_DEFAULTS_AS_OURS = {"n": 15, "m": 5, "e": 1, "nep": 15, "nsp": 10, "ngh": 0.5,
                            "shrink_factor": 0.8, "stlim": 10}


def run_ours(method: str, fun: Batch, half: float, dim: int, budget: int,
             seed: int, options: dict | None = None) -> tuple[float, int]:
    """Best value and evaluations used by one of our optimizers within ``budget``."""
    if method in ("nelder-mead", "hooke-jeeves") and options is None:
        options = {"x0": np.random.default_rng(seed).uniform(-half, half, dim)}
    result = minimize(fun, [(-half, half)] * dim, method, seed=seed, max_evals=budget,
                      vectorized=True, options=options)
    return float(result.fun), int(result.nfev)


def summary(values: list[float]) -> str:
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return f"{med:10.3e}  [{q1:9.2e}, {q3:9.2e}]"


def quality(args: argparse.Namespace) -> None:
    budget = 10 + 32 * args.iterations
    print(f"\n## Best objective after {budget} evaluations, d={args.dim}, "
          f"{args.seeds} seeds (median [q25, q75])\n")
    contenders: list[tuple[str, Callable[..., tuple[float, int]]]] = [
        ("imptune bees (defaults)",
         lambda f, h, s: run_ours("bees", f, h, args.dim, budget, s)),
    ]
    if PackageBees is not None:
        contenders += [
            ("bees-algorithm, same params",
             lambda f, h, s: run_package(f, h, args.dim, budget, s, defaults=False)),
            ("bees-algorithm, its defaults",
             lambda f, h, s: run_package(f, h, args.dim, budget, s, defaults=True)),
        ]
    contenders.append(
        ("imptune bees, package's defaults",
         lambda f, h, s: run_ours("bees", f, h, args.dim, budget, s,
                                  PACKAGE_DEFAULTS_AS_OURS)))
    if args.all:
        contenders += [
            (f"imptune {name}",
             lambda f, h, s, name=name: run_ours(name, f, h, args.dim, budget, s))
            for name in available_optimizers() if name != "bees"
        ]
    print(f"| {'problem':10s} | {'optimizer':34s} | evals | {'median':>10s}  "
          f"{'[q25, q75]':22s} |")
    print(f"|{'-' * 12}|{'-' * 36}|-------|{'-' * 36}|")
    for problem, (fun, half) in PROBLEMS.items():
        for label, run in contenders:
            results = [run(fun, half, seed) for seed in range(args.seeds)]
            values = [r[0] for r in results]
            evals = int(np.median([r[1] for r in results]))
            print(f"| {problem:10s} | {label:34s} | {evals:5d} | {summary(values)} |")


def overhead_ours(dim: int, iterations: int, vectorized: bool) -> float:
    """ms per iteration of our ask/tell loop, objective time subtracted."""
    opt = BeesAlgorithm([(-5.12, 5.12)] * dim, seed=0)
    t_obj = 0.0
    start = time.perf_counter()
    for _ in range(iterations):
        X = opt.ask()
        t0 = time.perf_counter()
        f = sphere(X) if vectorized else np.array([float(np.dot(x, x)) for x in X])
        t_obj += time.perf_counter() - t0
        opt.tell(X, f)
    return (time.perf_counter() - start - t_obj) / iterations * 1e3


def overhead_minimize(dim: int, iterations: int) -> float:
    """ms per iteration of minimize() with a vectorised objective, objective subtracted."""
    t_obj = [0.0]

    def fun(X: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = sphere(X)
        t_obj[0] += time.perf_counter() - t0
        return out

    start = time.perf_counter()
    minimize(fun, [(-5.12, 5.12)] * dim, "bees", seed=0, max_iter=iterations, vectorized=True)
    return (time.perf_counter() - start - t_obj[0]) / iterations * 1e3


def overhead_package(dim: int, iterations: int, vectorized: bool) -> float:
    """ms per iteration of the package's step(), objective time subtracted."""
    params, ngh = package_parameters(defaults=False)
    t_obj = [0.0]

    def batch(X: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = sphere(X)
        t_obj[0] += time.perf_counter() - t0
        return out

    def point(x: np.ndarray) -> float:
        t0 = time.perf_counter()
        out = float(np.dot(x, x))
        t_obj[0] += time.perf_counter() - t0
        return out

    space = SearchSpace(lower=[-5.12] * dim, upper=[5.12] * dim, initial_ngh=[ngh] * dim)
    algorithm = PackageBees(batch if vectorized else point, space, params,
                            direction="minimize", vectorized=vectorized, seed=0)
    t_obj[0] = 0.0
    start = time.perf_counter()
    for _ in range(iterations):
        algorithm.step()
    return (time.perf_counter() - start - t_obj[0]) / iterations * 1e3


def overhead(args: argparse.Namespace) -> None:
    n = args.overhead_iterations
    print(f"\n## Bookkeeping overhead, objective excluded, d={args.dim}, Table 3 parameters "
          f"(ms per iteration, best of 3 x {n} iterations)\n")
    rows = [
        ("imptune bees, ask/tell, vectorised objective",
         lambda: overhead_ours(args.dim, n, vectorized=True)),
        ("imptune bees, ask/tell, per-point objective",
         lambda: overhead_ours(args.dim, n, vectorized=False)),
        ("imptune bees, minimize(), vectorised objective",
         lambda: overhead_minimize(args.dim, n)),
    ]
    if PackageBees is not None:
        rows += [
            ("bees-algorithm step(), vectorised objective",
             lambda: overhead_package(args.dim, n, vectorized=True)),
            ("bees-algorithm step(), per-point objective",
             lambda: overhead_package(args.dim, n, vectorized=False)),
        ]
    print(f"| {'implementation':48s} | ms/iteration |")
    print(f"|{'-' * 50}|--------------|")
    for label, measure in rows:
        best = min(measure() for _ in range(3))
        print(f"| {label:48s} | {best:12.4f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100, help="independent runs (>= 10)")
    parser.add_argument("--dim", type=int, default=3, help="number of variables")
    parser.add_argument("--iterations", type=int, default=100,
                        help="budget = 10 + 32 * iterations evaluations")
    parser.add_argument("--overhead-iterations", type=int, default=2000)
    parser.add_argument("--all", action="store_true",
                        help="also run the other registered optimizers")
    args = parser.parse_args()
    if PackageBees is None:
        print("note: the bees-algorithm package is not installed; only imptune is run")
    quality(args)
    overhead(args)


if __name__ == "__main__":
    main()
