"""Benchmark: evaluations to come within 1 % of the best known objective.

Bayesian optimisation (``"tpe"``, Optuna's TPE sampler) against the Bees
Algorithm, CMA-ES and differential evolution on a scenario (default: the
calibrated paper scenario). For every optimizer and seed the run gets ``--evals``
evaluations; the number of evaluations after which its best value is within
``--within`` (default: 1 % and 5 %) of the best known objective is recorded (``> budget``
when it never gets there). Printed: the median over seeds, how many seeds got
there, the median best value at the budget and the median wall time. No
assertions; timings are measured on the machine it runs on.

The best known objective is ``--best-known`` (default 601.22, the lowest value
any optimizer found on ``paper-calibrated`` in docs/reproduction.md), lowered to
the best value found in this run if that is lower.

Usage::

    python benchmarks/bench_bayes.py [--scenario paper-calibrated] [--seeds 10]
        [--evals 2000] [--optimizers tpe,bees,cmaes,de] [--best-known 601.22]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import imptune
from imptune.optim import minimize
from imptune.tuning.evaluators import make_evaluator


def evals_to_reach(curve: np.ndarray, target: float) -> float:
    """1-based index of the first evaluation whose running best is <= target (inf: never)."""
    hit = np.flatnonzero(curve <= target)
    return float(hit[0] + 1) if hit.size else float("inf")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="paper-calibrated")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--evals", type=int, default=2000)
    parser.add_argument("--optimizers", default="tpe,bees,cmaes,de")
    parser.add_argument("--best-known", type=float, default=601.22)
    parser.add_argument(
        "--within", default="0.01,0.05", help="relative tolerances, comma-separated"
    )
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()

    sc = (
        imptune.bundled_scenario(args.scenario)
        if "." not in args.scenario
        else (imptune.load_scenario(args.scenario))
    )
    bounds = list(zip(sc.tuning.p_min, sc.tuning.p_max, strict=True))
    names = [n.strip() for n in args.optimizers.split(",") if n.strip()]
    evaluator = make_evaluator(sc, workers=args.workers)
    curves: dict[str, list[np.ndarray]] = {}
    seconds: dict[str, list[float]] = {}
    try:
        for name in names:
            options = dict(sc.tuning.options) if name == sc.tuning.optimizer else {}
            if name == "tpe":
                options = {"batch_size": 4}  # keep the evaluator's threads busy
            curves[name], seconds[name] = [], []
            for seed in range(args.seeds):
                t0 = time.perf_counter()
                r = minimize(None, bounds, name, seed=seed, max_evals=args.evals,
                             options=options, evaluator=evaluator)  # fmt: skip
                seconds[name].append(time.perf_counter() - t0)
                c = np.asarray(r.history.best_per_eval, dtype=float)
                curves[name].append(np.concatenate([c, np.full(args.evals - c.size, c[-1])]))
                print(f"{name:8s} seed {seed}: best {r.fun:.2f} ({seconds[name][-1]:.1f} s)",
                      flush=True)  # fmt: skip
    finally:
        evaluator.close()
    best = min(args.best_known, *(float(c[-1]) for cs in curves.values() for c in cs))
    tolerances = [float(t) for t in args.within.split(",")]
    print(
        f"\n{args.scenario}: best known {best:.2f}, {args.evals} evaluations, {args.seeds} seeds"
    )
    for tol in tolerances:
        _table(names, curves, seconds, best, tol, args)


def _table(names, curves, seconds, best, tol, args) -> None:
    target = best * (1.0 + tol)
    print(f"\nwithin {100 * tol:g} % (objective <= {target:.2f}):\n")
    print(
        "| optimizer | median evals to target | seeds reaching it | median best "
        "| median time [s] |"
    )
    print("|---|---|---|---|---|")
    for name in names:
        reach = np.array([evals_to_reach(c, target) for c in curves[name]])
        median = np.median(reach)
        text = f"{median:.0f}" if np.isfinite(median) else f"> {args.evals}"
        finals = np.median([c[-1] for c in curves[name]])
        print(
            f"| {name} | {text} | {int(np.isfinite(reach).sum())} of {args.seeds} | "
            f"{finals:.2f} | {np.median(seconds[name]):.1f} |"
        )


if __name__ == "__main__":
    main()
