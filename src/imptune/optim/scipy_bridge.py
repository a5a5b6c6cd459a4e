"""Differential evolution and Nelder-Mead from scipy, behind the ask/tell interface.

:func:`scipy.optimize.differential_evolution` and
:func:`scipy.optimize.minimize` (``method="Nelder-Mead"``) own their loop: they call
the objective and only return at the end. To turn them into ask/tell optimizers the
solver runs in a *worker thread* whose objective function posts the requested
points to the caller and blocks until the caller tells their values:

* :meth:`~imptune.optim.Optimizer.ask` returns the points the solver is waiting for;
* :meth:`~imptune.optim.Optimizer.tell` hands the values over and waits until the
  solver either asks for its next points or returns (then the optimizer is done).

Only one thread runs at any time, so the search is exactly scipy's, deterministic
for a given seed. Only scipy's public API is used. Differential evolution is run
with ``vectorized=True`` and ``updating="deferred"``, so that a whole generation
(the initial population first) is requested in one call, i.e. one batch;
polishing is disabled. Nelder-Mead is sequential: every batch is one point.

Threads cannot be pickled, so these optimizers have no ``state_dict``; a run is
resumed by replaying its recorded evaluations into a new optimizer built with the
same seed and options (:func:`imptune.optim.replay`, used automatically by
``minimize(..., resume_from=...)``). Replaying re-runs scipy's arithmetic but never
the objective, so it is cheap.

The worker thread is a daemon; it is stopped by :meth:`close` (called by
:func:`~imptune.optim.minimize`) or when the optimizer is garbage-collected.
"""

from __future__ import annotations

import inspect
import queue
import threading
import weakref
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import ArrayLike

from ._validation import check_bool, check_int, check_real
from .base import (
    BoundsLike,
    FloatArray,
    NonFinitePenalty,
    Optimizer,
    SeedLike,
    check_start_point,
    register_optimizer,
)

__all__ = ["DifferentialEvolution", "NelderMead"]

_HUGE = 2**62  # "no limit" for scipy's iteration and evaluation counters

Evaluate = Callable[[FloatArray], FloatArray]
Driver = Callable[[Evaluate], Any]


class _BridgeStop(BaseException):
    """Raised inside the worker's objective to unwind the solver on close().

    A BaseException so that no ``except Exception`` inside the library swallows it.
    """


class _ThreadBridge:
    """Runs ``driver(evaluate)`` in a daemon thread, one ask/tell round per call.

    Messages from the worker: ``("ask", X)``, ``("done", result)``, ``("error", exc)``.
    Messages to the worker: ``("tell", f)``, ``("stop", None)``.
    """

    def __init__(self, driver: Driver, name: str) -> None:
        self._driver = driver
        self._to_main: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._to_worker: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._thread = threading.Thread(
            target=self._run, name=f"imptune-bridge-{name}", daemon=True
        )
        self._closed = False

    def start(self) -> tuple[str, Any]:
        """Start the worker and return its first message."""
        self._thread.start()
        return self._to_main.get()

    def reply(self, f: FloatArray) -> tuple[str, Any]:
        """Send the values of the requested points; return the worker's next message."""
        self._to_worker.put(("tell", f))
        return self._to_main.get()

    def close(self) -> None:
        """Stop the worker if it is still waiting for values."""
        if self._closed:
            return
        self._closed = True
        if self._thread.is_alive():
            self._to_worker.put(("stop", None))
            self._thread.join(timeout=10.0)

    def _evaluate(self, X: FloatArray) -> FloatArray:
        self._to_main.put(("ask", X))
        kind, payload = self._to_worker.get()
        if kind == "stop":
            raise _BridgeStop
        return payload

    def _run(self) -> None:
        try:
            result = self._driver(self._evaluate)
        except _BridgeStop:
            return
        except BaseException as exc:  # handed to the main thread
            self._to_main.put(("error", exc))
            return
        self._to_main.put(("done", result))


class _ScipyBridge(Optimizer):
    """Common machinery of the thread-bridged scipy solvers.

    Subclasses provide :meth:`_make_driver` (which must not reference ``self``, so
    that an abandoned optimizer can be garbage-collected and its thread stopped),
    :meth:`_from_solver` (solver points to box points) and :meth:`_values`
    (told values to solver values).
    """

    supports_state_dict = False

    def __init__(self, bounds: BoundsLike, *, seed: SeedLike = None) -> None:
        super().__init__(bounds, seed=seed)
        self._bridge: _ThreadBridge | None = None
        self._next: FloatArray | None = None

    def _make_driver(self) -> Driver:
        raise NotImplementedError

    def _from_solver(self, X: FloatArray) -> FloatArray:
        return X

    def _values(self, f: FloatArray) -> FloatArray:
        return f

    def _handle(self, message: tuple[str, Any]) -> None:
        kind, payload = message
        if kind == "ask":
            self._next = self._from_solver(np.array(payload, dtype=float))
        elif kind == "done":
            self._next = None
            text = str(getattr(payload, "message", "solver returned"))
            self._finish(f"scipy: {text}")
            self.close()
        else:
            self.close()
            raise RuntimeError(f"{type(self).__name__}: the scipy solver failed: {payload!r}") \
                from payload

    def _ask(self) -> FloatArray:
        if self._bridge is None:
            self._bridge = _ThreadBridge(self._make_driver(), self.name)
            weakref.finalize(self, self._bridge.close)
            self._handle(self._bridge.start())
        if self._next is None:
            raise RuntimeError(f"{type(self).__name__}: the solver returned without asking")
        X, self._next = self._next, None
        return X

    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        assert self._bridge is not None
        self._handle(self._bridge.reply(self._values(f)))

    def close(self) -> None:
        """Stop the worker thread (the optimizer cannot be used afterwards)."""
        if self._bridge is not None:
            self._bridge.close()

    def __getstate__(self) -> dict[str, Any]:
        raise TypeError(
            f"{type(self).__name__} runs scipy in a worker thread and cannot be pickled; "
            "checkpoint the evaluation history and resume by replay instead "
            "(imptune.optim.replay, minimize(resume_from=...))"
        )


_DE_STRATEGIES = (
    "best1bin", "best1exp", "rand1bin", "rand1exp", "rand2bin", "rand2exp",
    "randtobest1bin", "randtobest1exp", "currenttobest1bin", "currenttobest1exp",
    "best2bin", "best2exp",
)
_DE_INITS = ("latinhypercube", "sobol", "halton", "random")
# scipy >= 1.15 calls the generator argument ``rng``; older releases call it ``seed``.
_DE_RNG_KEYWORD = (
    "rng"
    if "rng" in inspect.signature(scipy.optimize.differential_evolution).parameters
    else "seed"
)


@register_optimizer("de")
class DifferentialEvolution(_ScipyBridge):
    """Differential evolution, :func:`scipy.optimize.differential_evolution`.

    One batch is one generation (the first batch is the initial population):
    ``max(5, popsize * d)`` points (rounded up to a power of two for
    ``init="sobol"``). Non-finite values reach scipy as ``+inf``, which it handles
    natively (such members are always replaced). The optimizer is done when scipy's
    convergence test ``std(energies) <= atol + tol * |mean(energies)|`` holds.

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Seed of the random stream (passed to scipy as its ``rng``).
    strategy : str, default "best1bin"
        scipy's mutation strategy.
    popsize : int, default 15
        Population size multiplier, ``>= 1``.
    mutation : float or (float, float), default (0.5, 1.0)
        Differential weight in ``[0, 2)``, or a ``(min, max)`` dithering range.
    recombination : float, default 0.7
        Crossover probability in ``[0, 1]``.
    init : str, default "latinhypercube"
        Initial population: "latinhypercube", "sobol", "halton" or "random".
    tol : float, default 0.01
        Relative convergence tolerance (scipy's default), ``>= 0``.
    atol : float, default 0.0
        Absolute convergence tolerance, ``>= 0``.

    Raises
    ------
    ValueError
        If a parameter is outside its allowed range.
    """

    def __init__(
        self,
        bounds: BoundsLike,
        *,
        seed: SeedLike = None,
        strategy: str = "best1bin",
        popsize: int = 15,
        mutation: float | tuple[float, float] = (0.5, 1.0),
        recombination: float = 0.7,
        init: str = "latinhypercube",
        tol: float = 0.01,
        atol: float = 0.0,
    ) -> None:
        super().__init__(bounds, seed=seed)
        if strategy not in _DE_STRATEGIES:
            raise ValueError(f"strategy must be one of {', '.join(_DE_STRATEGIES)}; "
                             f"got {strategy!r}")
        if init not in _DE_INITS:
            raise ValueError(f"init must be one of {', '.join(_DE_INITS)}; got {init!r}")
        self.strategy = strategy
        self.init = init
        self.popsize = check_int("popsize", popsize, minimum=1)
        if isinstance(mutation, Sequence):
            if len(mutation) != 2:
                raise ValueError(
                    f"mutation must be a float or a (min, max) pair, got {mutation!r}"
                )
            low = check_real("mutation[0]", mutation[0], low=0.0, high=2.0, high_open=True)
            high = check_real("mutation[1]", mutation[1], low=0.0, high=2.0, high_open=True)
            if not low < high:
                raise ValueError(f"mutation must satisfy min < max, got {mutation!r}")
            self.mutation: float | tuple[float, float] = (low, high)
        else:
            self.mutation = check_real("mutation", mutation, low=0.0, high=2.0, high_open=True)
        self.recombination = check_real("recombination", recombination, low=0.0, high=1.0)
        self.tol = check_real("tol", tol, low=0.0)
        self.atol = check_real("atol", atol, low=0.0)

    def _make_driver(self) -> Driver:
        bounds = self.bounds.as_array()
        rng = self.rng
        kwargs = {
            "strategy": self.strategy,
            "popsize": self.popsize,
            "mutation": self.mutation,
            "recombination": self.recombination,
            "init": self.init,
            "tol": self.tol,
            "atol": self.atol,
        }

        def driver(evaluate: Evaluate) -> Any:
            def func(x_t: FloatArray) -> FloatArray:  # scipy sends shape (d, S)
                return evaluate(np.array(x_t.T, dtype=float))

            return scipy.optimize.differential_evolution(
                func, bounds, maxiter=_HUGE, polish=False, vectorized=True,
                updating="deferred", **{_DE_RNG_KEYWORD: rng}, **kwargs,
            )

        return driver


@register_optimizer("nelder-mead")
class NelderMead(_ScipyBridge):
    """Nelder-Mead simplex, ``scipy.optimize.minimize(method="Nelder-Mead")``.

    The simplex lives in the unit cube (``x = p_min + u * (p_max - p_min)``) with
    bounds ``[0, 1]`` (scipy clips the vertices), so ``step`` and ``xatol`` are
    fractions of the ranges. Every batch is one point. Non-finite values are replaced
    by a finite penalty (:class:`~imptune.optim.base.NonFinitePenalty`). The optimizer
    is done when scipy's termination test holds (both ``xatol`` and ``fatol``).

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Unused (the method is deterministic); accepted for interface uniformity.
    x0 : array_like of shape (d,), optional
        Starting point inside the bounds. Default: the centre of the box.
    step : float, default 0.1
        Edge of the initial simplex as a fraction of each range, in ``(0, 0.5]``:
        vertex ``i`` is ``x0 + step * range_i * e_i`` (or minus, if that leaves the box).
    xatol : float, default 1e-6
        Absolute tolerance on the simplex size, as a fraction of the ranges, ``> 0``.
    fatol : float, default 1e-8
        Absolute tolerance on the spread of the simplex values, ``>= 0``.
    adaptive : bool, default False
        Use the dimension-dependent coefficients of Gao & Han (2012).

    Raises
    ------
    ValueError
        If a parameter is outside its allowed range.
    """

    def __init__(
        self,
        bounds: BoundsLike,
        *,
        seed: SeedLike = None,
        x0: ArrayLike | None = None,
        step: float = 0.1,
        xatol: float = 1e-6,
        fatol: float = 1e-8,
        adaptive: bool = False,
    ) -> None:
        super().__init__(bounds, seed=seed)
        self.x0 = check_start_point(self.bounds, x0)
        self.step = check_real("step (fraction of the range)", step, low=0.0, high=0.5,
                               low_open=True)
        self.xatol = check_real("xatol", xatol, low=0.0, low_open=True)
        self.fatol = check_real("fatol", fatol, low=0.0)
        self.adaptive = check_bool("adaptive", adaptive)
        self._penalty = NonFinitePenalty()

    def _from_solver(self, X: FloatArray) -> FloatArray:
        return self.bounds.from_unit(X)

    def _values(self, f: FloatArray) -> FloatArray:
        return self._penalty(f)

    def _make_driver(self) -> Driver:
        u0 = self.bounds.to_unit(self.x0)
        simplex = np.tile(u0, (self.dim + 1, 1))
        for i in range(self.dim):
            up = u0[i] + self.step
            simplex[i + 1, i] = up if up <= 1.0 else u0[i] - self.step
        options = {
            "initial_simplex": simplex,
            "xatol": self.xatol,
            "fatol": self.fatol,
            "adaptive": self.adaptive,
            "maxiter": _HUGE,
            "maxfev": _HUGE,
        }
        unit_bounds = scipy.optimize.Bounds(np.zeros(self.dim), np.ones(self.dim))

        def driver(evaluate: Evaluate) -> Any:
            def func(u: FloatArray) -> float:
                return float(evaluate(np.array(u, dtype=float)[None, :])[0])

            return scipy.optimize.minimize(
                func, u0, method="Nelder-Mead", bounds=unit_bounds, options=options
            )

        return driver
