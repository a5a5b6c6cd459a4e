"""Batch evaluators: the objective of many gain vectors, locally or on Dask.

Both return exactly the same numbers for the same batch: every rollout is a
deterministic single-threaded computation, whichever thread or process
runs it.
"""

from __future__ import annotations

import asyncio
import re
import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray

from imptune.errors import EvaluationError, InputError
from imptune.scenario.schema import Scenario
from imptune.sim.rollout import default_workers, evaluate

FloatArray = NDArray[np.float64]

#: seconds to wait for a Dask scheduler to connect and answer before giving up
CONNECT_TIMEOUT_S = 10.0
#: seconds to wait for one batch of evaluations from a Dask cluster
BATCH_TIMEOUT_S = 3600.0
_ADDRESS = re.compile(
    r"^(?:(tcp|tls|ws|wss|inproc|ucx)://)?(\[[0-9a-fA-F:]+\]|[^\s:/\[\]]+):(\d{1,5})$"
)


def check_workers(workers: Any) -> None:
    if workers is None:
        return
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)):
        raise InputError("workers", f"must be an integer >= 1, got {workers!r}")
    if workers < 1:
        raise InputError("workers", f"must be >= 1, got {workers}")


def check_dask_address(address: Any) -> str:
    """``"local"`` or ``HOST:PORT`` (optionally ``tcp://HOST:PORT``), else an error."""
    form = "'local' or a scheduler address HOST:PORT (e.g. 10.0.0.5:8786 or tcp://host:8786)"
    if not isinstance(address, str) or not address.strip():
        raise InputError("dask", f"expected {form}, got {address!r}")
    address = address.strip()
    if address == "local":
        return address
    m = _ADDRESS.match(address)
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise InputError("dask", f"expected {form}, got {address!r}")
    return address if m.group(1) else f"tcp://{address}"


def probe_scheduler(address: str, timeout: float | None = None) -> dict[str, Any]:
    """Connect to a Dask scheduler and ask its identity, all within ``timeout`` seconds.

    ``dask.distributed.Client(address, timeout=...)`` bounds only the TCP
    connect: a peer that accepts the connection but never answers the
    handshake keeps it waiting forever. This probe bounds the whole exchange.
    """
    from distributed.comm import connect

    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout

    async def ask() -> dict[str, Any]:
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    outcome: dict[str, Any] = {}

    def run() -> None:  # a thread of its own: the caller may already run an event loop
        try:
            outcome["info"] = asyncio.run(asyncio.wait_for(ask(), timeout))
        except BaseException as err:  # reported below, in the caller's thread
            outcome["error"] = err

    worker = threading.Thread(target=run, name="imptune-dask-probe", daemon=True)
    worker.start()
    worker.join(timeout + 2.0)
    err = outcome.get("error")
    if worker.is_alive() or isinstance(err, (TimeoutError, asyncio.TimeoutError)):
        raise InputError(
            "dask",
            f"the scheduler at {address} did not answer within {timeout:g} s (the port "
            "accepts connections, but nothing there speaks the Dask protocol)",
        )
    if err is not None:
        raise InputError("dask", f"cannot reach the scheduler at {address}: {err}")
    info = outcome["info"]
    if not isinstance(info, dict) or info.get("type") != "Scheduler":
        raise InputError("dask", f"{address} answered, but is not a Dask scheduler")
    return info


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

    def __init__(
        self,
        scenario: Scenario,
        address: str,
        n_workers: int | None = None,
        connect_timeout: float | None = None,
        batch_timeout: float | None = None,
    ) -> None:
        address = check_dask_address(address)
        connect_timeout = CONNECT_TIMEOUT_S if connect_timeout is None else connect_timeout
        batch_timeout = BATCH_TIMEOUT_S if batch_timeout is None else batch_timeout
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as err:  # pragma: no cover - dask is a dependency
            raise InputError("dask", f"needs dask.distributed: {err}") from None
        self.scenario = scenario
        self.batch_timeout = batch_timeout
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
            probe_scheduler(address, connect_timeout)
            try:
                self.client = Client(address, timeout=connect_timeout)
            except (OSError, TimeoutError) as err:
                raise InputError(
                    "dask", f"cannot reach the scheduler at {address}: {err}"
                ) from None
        self.description = f"dask at {self.client.scheduler.address}"

    def _n_workers(self) -> int:
        # a bounded wait: an unanswered request ends in a TimeoutError
        info = self.client.sync(self.client.scheduler.identity, n_workers=-1, callback_timeout=60)
        return max(1, len(info.get("workers", {})))

    def __call__(self, X: FloatArray) -> FloatArray:
        X = np.asarray(X, dtype=float)
        chunks = [c for c in np.array_split(X, min(len(X), self._n_workers())) if len(c)]
        futures = self.client.map(_evaluate_chunk, [self._json] * len(chunks), chunks, pure=False)
        from distributed import wait

        try:
            wait(futures, timeout=self.batch_timeout)
            return np.concatenate(self.client.gather(futures))
        except TimeoutError:
            self.client.cancel(futures)
            raise EvaluationError(
                f"dask: a batch of {len(X)} evaluations did not come back within "
                f"{self.batch_timeout:g} s (are the workers alive?)"
            ) from None
        except Exception as err:  # a killed worker, a lost scheduler
            raise EvaluationError(
                f"dask: a batch of {len(X)} evaluations failed: {type(err).__name__}: {err}"
            ) from err

    def close(self) -> None:
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_evaluator(scenario: Scenario, dask: str | None = None, workers: int | None = None):
    """A local evaluator, or a Dask one when ``dask`` is an address or ``"local"``."""
    check_workers(workers)
    if dask is not None and check_dask_address(dask) == "local" and workers is not None:
        limit = 4 * default_workers()
        if workers > limit:
            raise InputError(
                "workers",
                f"{workers} local Dask worker processes on {default_workers()} cores; the "
                f"limit is {limit}",
            )
    if dask is not None:
        return DaskEvaluator(scenario, dask, n_workers=workers)
    return LocalEvaluator(scenario, workers)
