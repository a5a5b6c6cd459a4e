"""The robust objective: eq. 17 reduced over the K sampled worlds of ``[uncertainty]``.

For a gain vector ``g`` and the K worlds of the uncertainty set (drawn once,
:mod:`imptune.scenario.uncertainty`), the objectives ``f_1(g) .. f_K(g)`` are
reduced to one number:

* ``mean``: their average;
* ``worst``: their maximum;
* ``cvar``: the conditional value at risk at level ``alpha``, the mean of the
  worst ``alpha`` fraction of worlds. With K equally likely worlds and
  ``alpha K`` not an integer, the boundary world counts with the fractional
  weight that makes the weights sum to one (Rockafellar and Uryasev 2002):
  ``alpha = 1`` is the mean, ``alpha <= 1 / K`` the worst world.

Limits (``[[objective.constraints]]``) are either required in every world
(``uncertainty.constraints = "every-world"``: the candidate's violation is its
largest violation over the worlds, ranked by the same Deb key as a nominal run)
or applied to the metric reduced over the worlds like the objective
(``"reduced"``: for a ``max`` limit the upper reduction of the metric, for a
``min`` limit the lower one; ``worst`` is then the largest or smallest value).
A world whose run diverged meets no limit in either mode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imptune.optim import Evaluated
from imptune.scenario.schema import ConstraintSpec, Scenario, UncertaintySpec
from imptune.scenario.uncertainty import corner_table, world_scenarios, world_table
from imptune.sim.plan import Prepared, prepare_world
from imptune.sim.rollout import evaluate_prepared, simulate_prepared
from imptune.tuning.constraints import (
    constraints_of,
    limit_scale,
    metric_value,
    total_violation,
)

__all__ = [
    "WorldSet",
    "cvar",
    "evaluate_robust",
    "reduce_over_worlds",
    "robust_objective",
    "robust_report",
    "world_set",
]

FloatArray = NDArray[np.float64]


def cvar(values: ArrayLike, alpha: float, axis: int = 0) -> FloatArray:
    """Mean of the worst (largest) ``alpha`` fraction of ``values`` along ``axis``.

    Parameters
    ----------
    values : array, K samples along ``axis``
    alpha : fraction in (0, 1]

    Returns
    -------
    The CVaR, with ``axis`` removed.
    """
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"cvar_alpha: must be in (0, 1], got {alpha}")
    v = np.moveaxis(np.asarray(values, dtype=float), axis, 0)
    K = v.shape[0]
    ordered = -np.sort(-v, axis=0)  # largest first; nan sorts last, so it is not lost:
    weights = np.clip(alpha * K - np.arange(K), 0.0, 1.0) / (alpha * K)
    weights = weights.reshape((K,) + (1,) * (v.ndim - 1))
    with np.errstate(invalid="ignore"):
        out = np.sum(np.where(weights > 0, weights * ordered, 0.0), axis=0)
    return np.where(np.any(np.isnan(v), axis=0), np.nan, out)


def reduce_over_worlds(values: ArrayLike, how: str, alpha: float = 0.25) -> FloatArray:
    """``mean``, ``worst`` (max) or ``cvar`` of (K, ...) values over the first axis."""
    v = np.asarray(values, dtype=float)
    if how == "mean":
        return np.mean(v, axis=0)
    if how == "worst":
        return np.max(v, axis=0)
    if how == "cvar":
        return cvar(v, alpha, axis=0)
    raise ValueError(f"reduce: must be 'mean', 'worst' or 'cvar', got {how!r}")


def _lower(values: ArrayLike, how: str, alpha: float) -> float:
    """The reduction of the low tail (for ``min`` limits): ``-reduce(-values)``."""
    return -float(reduce_over_worlds(-np.asarray(values, dtype=float), how, alpha))


def _reduced_limit(
    c: ConstraintSpec, values: FloatArray, spec: UncertaintySpec
) -> tuple[float, float, float]:
    """(reported value, margin, violation) of one limit on the metric reduced over worlds."""
    upper = float(reduce_over_worlds(values, spec.reduce, spec.cvar_alpha))
    lower = _lower(values, spec.reduce, spec.cvar_alpha)
    scale = limit_scale(c)
    violation, margins = 0.0, []
    if c.max is not None:
        margins.append(c.max - upper)
        violation += max(upper - c.max, 0.0) / scale
    if c.min is not None:
        margins.append(lower - c.min)
        violation += max(c.min - lower, 0.0) / scale
    if math.isnan(upper) or math.isnan(lower):
        return math.nan, math.nan, math.inf
    return (upper if c.max is not None else lower), min(margins), violation


def robust_violation(
    scenario: Scenario,
    metrics: Sequence[Mapping[str, float]],
    objective: FloatArray,
    diverged: NDArray[np.bool_],
) -> tuple[float, FloatArray]:
    """One candidate's robust violation and its violation in each of the K worlds."""
    limits = constraints_of(scenario)
    spec = scenario.uncertainty
    assert spec is not None
    per_world = np.array(
        [
            total_violation(limits, m, float(f), bool(d))
            for m, f, d in zip(metrics, objective, diverged, strict=True)
        ]
    )
    if spec.constraints == "every-world" or not limits:
        return float(np.max(per_world)), per_world
    if np.any(diverged):
        return math.inf, per_world
    total = 0.0
    for c in limits:
        values = np.array(
            [metric_value(m, float(f), c.metric) for m, f in zip(metrics, objective)]
        )
        total += _reduced_limit(c, values, spec)[2]
    return total, per_world


@dataclass(frozen=True, eq=False)
class WorldSet:
    """The worlds of a scenario's uncertainty set, each prepared once.

    The first ``n_sampled`` (K) are the sampled worlds, which the objective
    reduces; any after them are the corners (``uncertainty.corners``), which
    only the limits see.
    """

    nominal: Scenario
    worlds: list[Scenario]
    values: list[dict[str, float]]
    plans: list[Prepared]
    n_sampled: int

    @property
    def spec(self) -> UncertaintySpec:
        assert self.nominal.uncertainty is not None
        return self.nominal.uncertainty


def world_set(scenario: Scenario) -> WorldSet:
    """The prepared worlds of ``scenario.uncertainty`` (cached by the scenario's content)."""
    if scenario.uncertainty is None:
        raise ValueError("scenario: has no [uncertainty] table")
    return _world_set(scenario.model_dump_json())


@lru_cache(maxsize=4)
def _world_set(key: str) -> WorldSet:
    nominal = Scenario.model_validate_json(key)
    worlds = world_scenarios(nominal)
    plans = [prepare_world(nominal, w) for w in worlds]
    sampled = world_table(nominal)
    return WorldSet(nominal, worlds, sampled + corner_table(nominal), plans, len(sampled))


def _world_runs(
    plans: Sequence[Prepared], X: FloatArray, workers: int, wanted: Sequence[str] = ()
) -> list[list[Any]]:
    """(objective, metrics, diverged) of every (world, gain vector) pair, one thread pool.

    ``wanted``: stability metrics to add (a linearisation per run), as
    :func:`imptune.tuning.evaluators.evaluate_metrics` adds them.
    """
    from concurrent.futures import ThreadPoolExecutor

    from imptune.sim.plan import gains_to_axes
    from imptune.sim.stability import stability_metrics

    G = gains_to_axes(X)
    pairs = [(s, n) for s in range(len(plans)) for n in range(len(G))]

    def one(pair: tuple[int, int]) -> tuple[float, dict[str, float], bool]:
        r = simulate_prepared(plans[pair[0]], G[pair[1]])
        metrics = {**r.metrics, **stability_metrics(r, wanted)} if wanted else r.metrics
        return r.objective, metrics, r.diverged

    if workers > 1 and len(pairs) > 1:
        with ThreadPoolExecutor(max_workers=min(workers, len(pairs))) as pool:
            flat = list(pool.map(one, pairs))
    else:
        flat = [one(p) for p in pairs]
    return [flat[s * len(G) : (s + 1) * len(G)] for s in range(len(plans))]


def evaluate_world_metrics(
    scenario: Scenario, X: FloatArray, workers: int = 1
) -> tuple[FloatArray, list[list[dict[str, float]]], NDArray[np.bool_]]:
    """Objective (K, N), metrics [K][N] and divergence (K, N) of a batch in every world."""
    from imptune.sim.stability import requested

    ws = world_set(scenario)
    wanted = requested([c.metric for c in constraints_of(scenario)])
    runs = _world_runs(ws.plans, X, workers, wanted)
    objective = np.array([[r[0] for r in row] for row in runs], dtype=float)
    diverged = np.array([[r[2] for r in row] for row in runs], dtype=bool)
    return objective, [[r[1] for r in row] for row in runs], diverged


def evaluate_robust(scenario: Scenario, X: FloatArray, workers: int = 1) -> FloatArray | Evaluated:
    """The robust objective of a batch, with robust violations when there are limits.

    Without limits the K worlds run as one batched kernel call
    (:func:`imptune.sim.rollout.evaluate_prepared`); with limits every
    (world, gain vector) run is simulated for its metrics.
    """
    spec = scenario.uncertainty
    assert spec is not None
    ws = world_set(scenario)
    X = np.asarray(X, dtype=float)
    K = ws.n_sampled
    if not constraints_of(scenario):
        F, _ = evaluate_prepared(ws.plans[:K], X, workers)
        return reduce_over_worlds(F, spec.reduce, spec.cvar_alpha)
    F, metrics, diverged = evaluate_world_metrics(scenario, X, workers)
    violation = np.array(
        [
            robust_violation(scenario, [row[n] for row in metrics], F[:, n], diverged[:, n])[0]
            for n in range(X.shape[0])
        ]
    )
    return Evaluated(reduce_over_worlds(F[:K], spec.reduce, spec.cvar_alpha), violation)


def _margin(c: ConstraintSpec, value: float) -> float:
    """Distance to the nearest stated limit, positive inside (nan for an undefined metric)."""
    margins = [c.max - value] if c.max is not None else []
    margins += [value - c.min] if c.min is not None else []
    return min(margins) if not math.isnan(value) else math.nan


def robust_objective(scenario: Scenario, gains: ArrayLike, workers: int = 1) -> float:
    """The robust objective of one gain vector (the worlds in one batched kernel call)."""
    spec = scenario.uncertainty
    assert spec is not None
    g = np.asarray(gains, dtype=float).reshape(1, -1)
    ws = world_set(scenario)
    F, _ = evaluate_prepared(ws.plans[: ws.n_sampled], g, workers)
    return float(reduce_over_worlds(F[:, 0], spec.reduce, spec.cvar_alpha))


def robust_report(scenario: Scenario, gains: ArrayLike, workers: int = 1) -> dict[str, Any]:
    """The robust objective of one gain vector, world by world, with its limits.

    Returns a JSON-ready dict: ``reduce``, ``cvar_alpha``, ``samples``, ``seed``,
    ``constraints_mode``, ``corners`` (how many corner worlds follow the sampled
    ones), ``objective`` (reduced over the sampled worlds), ``spread`` (min,
    median, mean, max, std of the sampled worlds' objectives), ``feasible`` (in the
    run's constraint mode), ``feasible_worlds`` (how many worlds, corners included,
    meet every limit), ``constraints`` (one row per limit: in ``reduced`` mode the
    reduced metric, in ``every-world`` mode its worst world) and ``worlds`` (per
    world: drawn values, ``corner``, objective, metrics, ``violation``,
    ``feasible``, ``diverged``).
    """
    spec = scenario.uncertainty
    assert spec is not None
    ws = world_set(scenario)
    g = np.asarray(gains, dtype=float).reshape(1, -1)
    F, metrics, diverged = evaluate_world_metrics(scenario, g, workers)
    f, m, d = F[:, 0], [row[0] for row in metrics], diverged[:, 0]
    violation, per_world = robust_violation(scenario, m, f, d)
    sampled = f[: ws.n_sampled]
    limits = constraints_of(scenario)
    rows = []
    for c in limits:
        values = np.array([metric_value(mm, float(ff), c.metric) for mm, ff in zip(m, f)])
        if spec.constraints == "reduced":
            value, margin, v = _reduced_limit(c, values, spec)
            v = math.inf if np.any(d) else v
        else:  # the world closest to (or furthest beyond) this limit
            one = [total_violation([c], mm, float(ff), bool(dd)) for mm, ff, dd in zip(m, f, d)]
            margins = np.array([_margin(c, x) for x in values])
            k = int(np.argmin(np.where(np.isnan(margins), -np.inf, margins)))
            if max(one) > 0.0:
                k = int(np.argmax(one))
            value, margin, v = float(values[k]), float(margins[k]), float(one[k])
        rows.append(
            {
                "metric": c.metric,
                "min": c.min,
                "max": c.max,
                "value": value,
                "margin": margin,
                "violation": v,
                "satisfied": v == 0.0,
                "worlds_met": int(
                    sum(
                        total_violation([c], mm, float(ff), bool(dd)) == 0.0
                        for mm, ff, dd in zip(m, f, d)
                    )
                ),
            }
        )
    return {
        "reduce": spec.reduce,
        "cvar_alpha": spec.cvar_alpha,
        "samples": spec.samples,
        "seed": spec.seed,
        "sampling": spec.sampling,
        "constraints_mode": spec.constraints,
        "corners": len(f) - ws.n_sampled,
        "objective": float(reduce_over_worlds(sampled, spec.reduce, spec.cvar_alpha)),
        "spread": {  # of the sampled worlds' objectives
            "min": float(np.min(sampled)),
            "median": float(np.median(sampled)),
            "mean": float(np.mean(sampled)),
            "max": float(np.max(sampled)),
            "std": float(np.std(sampled)),
        },
        "feasible": bool(violation == 0.0),
        "violation": float(violation),
        "feasible_worlds": int(np.sum(per_world == 0.0)),
        "constraints": rows,
        "worlds": [
            {
                "values": ws.values[k],
                "corner": k >= ws.n_sampled,
                "objective": float(f[k]),
                "violation": float(per_world[k]),
                "feasible": bool(per_world[k] == 0.0),
                "diverged": bool(d[k]),
                "metrics": m[k],
            }
            for k in range(len(f))
        ],
    }
