"""Batch evaluators: the objective of many gain vectors, locally or on Dask.

Both return exactly the same numbers for the same batch: every rollout is a
deterministic single-threaded computation, whichever thread or process
runs it. A scenario with ``[[objective.constraints]]`` needs the metrics of
every candidate, not only its objective: the evaluators then return an
:class:`~imptune.optim.Evaluated` ``(objective, violation)`` computed by
:func:`evaluate_metrics`, the one place that produces metrics for a batch.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from imptune.optim import Evaluated
from imptune.scenario.schema import Scenario
from imptune.sim.result import SimulationResult
from imptune.sim.rollout import default_workers, evaluate, simulate
from imptune.tuning.constraints import constraints_of, total_violation

FloatArray = NDArray[np.float64]
T = TypeVar("T")


def map_runs(
    scenario: Scenario,
    X: FloatArray,
    summarise: Callable[[SimulationResult], T],
    workers: int = 1,
) -> list[T]:
    """``summarise(simulate(scenario, g))`` for every gain vector ``g`` of ``X``, in order.

    The runs go to a pool of ``workers`` threads (the compiled rollout releases the
    GIL); only the summaries are kept, so a large batch does not hold every time
    series in memory.
    """
    X = np.asarray(X, dtype=float)

    def one(g: FloatArray) -> T:
        return summarise(simulate(scenario, g))

    if workers > 1 and len(X) > 1:
        with ThreadPoolExecutor(max_workers=min(workers, len(X))) as pool:
            return list(pool.map(one, X))
    return [one(g) for g in X]


def evaluate_metrics(
    scenario: Scenario, X: FloatArray, workers: int = 1
) -> tuple[FloatArray, list[dict[str, float]], NDArray[np.bool_]]:
    """Objective, metrics and divergence flag of every gain vector of a batch.

    Today this runs :func:`imptune.simulate` per gain vector on a thread pool
    (:func:`map_runs`); it is the single seam to replace when the batch kernel
    reports metrics itself.

    Parameters
    ----------
    scenario : Scenario
    X : (N, 3) or (N, 9) gains
    workers : threads

    Returns
    -------
    objective : (N,)
    metrics : N dicts, ``SimulationResult.metrics`` of each run
    diverged : (N,) bool
    """
    runs = map_runs(scenario, X, lambda r: (r.objective, r.metrics, r.diverged), workers)
    objective = np.array([r[0] for r in runs], dtype=float)
    diverged = np.array([r[2] for r in runs], dtype=bool)
    return objective, [r[1] for r in runs], diverged


def evaluate_constrained(scenario: Scenario, X: FloatArray, workers: int = 1) -> Evaluated:
    """Objectives and total normalised constraint violations of a batch."""
    objective, metrics, diverged = evaluate_metrics(scenario, X, workers)
    limits = constraints_of(scenario)
    violation = np.array(
        [
            total_violation(limits, m, f, bool(d))
            for m, f, d in zip(metrics, objective, diverged, strict=True)
        ]
    )
    return Evaluated(objective, violation)


class LocalEvaluator:
    """Evaluate batches in this process on ``workers`` threads (default: all cores)."""

    def __init__(self, scenario: Scenario, workers: int | None = None) -> None:
        self.scenario = scenario
        self.workers = default_workers() if workers is None else workers
        self.constrained = bool(constraints_of(scenario))
        self.description = f"local, {self.workers} thread(s)"
        if self.constrained:
            self.description += ", constrained (metrics per run)"

    def __call__(self, X: FloatArray) -> FloatArray | Evaluated:
        if self.constrained:
            return evaluate_constrained(self.scenario, X, self.workers)
        return np.asarray(evaluate(self.scenario, X, workers=self.workers))

    def close(self) -> None:
        pass


def _evaluate_chunk(scenario_json: str, X: FloatArray) -> FloatArray:
    """Run on a Dask worker: one thread per worker process, no oversubscription."""
    return np.asarray(evaluate(Scenario.model_validate_json(scenario_json), X, workers=1))


def _evaluate_constrained_chunk(scenario_json: str, X: FloatArray) -> FloatArray:
    """Run on a Dask worker: objectives and violations as a (2, n) array."""
    e = evaluate_constrained(Scenario.model_validate_json(scenario_json), X, workers=1)
    return np.vstack((e.f, e.violation))


class DaskEvaluator:
    """Send each batch to a Dask distributed cluster, split into one chunk per worker.

    ``address = "local"`` starts a ``LocalCluster`` with one single-threaded
    worker process per core (and closes it in :meth:`close`).
    """

    def __init__(self, scenario: Scenario, address: str, n_workers: int | None = None) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as err:  # pragma: no cover - dask is a dependency
            raise ValueError(f"--dask needs dask.distributed: {err}") from None
        self.scenario = scenario
        self.constrained = bool(constraints_of(scenario))
        self._json = scenario.model_dump_json()
        self._cluster: Any = None
        if address == "local":
            self._cluster = LocalCluster(
                n_workers=n_workers or default_workers(),
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            self.client = Client(self._cluster)
        else:
            try:
                self.client = Client(address, timeout="10s")
            except OSError as err:
                raise ValueError(
                    f"--dask: cannot reach the scheduler at {address!r}: {err}"
                ) from None
        self.description = f"dask at {self.client.scheduler.address}"

    def _n_workers(self) -> int:
        return max(1, len(self.client.scheduler_info().get("workers", {})))

    def __call__(self, X: FloatArray) -> FloatArray | Evaluated:
        X = np.asarray(X, dtype=float)
        chunks = [c for c in np.array_split(X, min(len(X), self._n_workers())) if len(c)]
        task = _evaluate_constrained_chunk if self.constrained else _evaluate_chunk
        futures = self.client.map(task, [self._json] * len(chunks), chunks, pure=False)
        parts = self.client.gather(futures)
        if self.constrained:
            both = np.concatenate(parts, axis=1)
            return Evaluated(both[0], both[1])
        return np.concatenate(parts)

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_evaluator(scenario: Scenario, dask: str | None = None, workers: int | None = None):
    """A local evaluator, or a Dask one when ``dask`` is an address or ``"local"``."""
    if workers is not None and workers < 1:
        raise ValueError(f"--workers: must be >= 1, got {workers}")
    if dask:
        return DaskEvaluator(scenario, dask, n_workers=workers)
    return LocalEvaluator(scenario, workers)
