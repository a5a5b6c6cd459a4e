"""Batch evaluators: the objective of many gain vectors, locally or on Dask.

Both return exactly the same numbers for the same batch: every rollout is a
deterministic single-threaded computation, whichever thread or process
runs it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from imptune.scenario.schema import Scenario
from imptune.sim.rollout import default_workers, evaluate

FloatArray = NDArray[np.float64]


class LocalEvaluator:
    """Evaluate batches in this process on ``workers`` threads (default: all cores)."""

    def __init__(self, scenario: Scenario, workers: int | None = None) -> None:
        self.scenario = scenario
        self.workers = default_workers() if workers is None else workers
        self.description = f"local, {self.workers} thread(s)"

    def __call__(self, X: FloatArray) -> FloatArray:
        return np.asarray(evaluate(self.scenario, X, workers=self.workers))

    def close(self) -> None:
        pass


def _evaluate_chunk(scenario_json: str, X: FloatArray) -> FloatArray:
    """Run on a Dask worker: one thread per worker process, no oversubscription."""
    return np.asarray(evaluate(Scenario.model_validate_json(scenario_json), X, workers=1))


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

    def __call__(self, X: FloatArray) -> FloatArray:
        X = np.asarray(X, dtype=float)
        chunks = [c for c in np.array_split(X, min(len(X), self._n_workers())) if len(c)]
        futures = self.client.map(_evaluate_chunk, [self._json] * len(chunks), chunks, pure=False)
        return np.concatenate(self.client.gather(futures))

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
