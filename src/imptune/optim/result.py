"""Results, evaluation history, per-iteration state and checkpoints of a run."""

from __future__ import annotations

import pickle
from collections.abc import Callable
from dataclasses import dataclass, field
from os import PathLike
from typing import Any

import numpy as np
import scipy.optimize

from .base import FloatArray
from .feasibility import feasibility_rank, running_best

__all__ = ["Checkpoint", "History", "IterationState", "OptimizeResult"]


@dataclass(frozen=True, eq=False)
class History:
    """Everything a run evaluated, in evaluation order.

    An *iteration* is one ask/tell round (for the Bees Algorithm the first iteration
    is the initial scout population). If the evaluation budget cut the last batch
    short, its evaluated points appear in ``X``/``f``/``best_per_eval`` but the batch
    is not an iteration (``batch_sizes.sum() < len(f)``).

    Attributes
    ----------
    X : ndarray, shape (nfev, d)
        Every evaluated point.
    f : ndarray, shape (nfev,)
        Their objective values, as returned (``nan``/``inf`` included).
    batch_sizes : ndarray of int, shape (nit,)
        Number of evaluations of each completed iteration.
    violation : ndarray, shape (nfev,) or None
        Total normalised constraint violation of every point (``None`` for an
        unconstrained run).
    best_per_eval : ndarray, shape (nfev,)
        Objective value of the best point after each evaluation (non-finite values
        never count; ``inf`` until the first finite value). In a constrained run the
        best point is the best by Deb's rules, so the value may rise when the first
        feasible point replaces an infeasible one.
    best_per_iteration : ndarray, shape (nit,)
        The same after each completed iteration.
    best_violation_per_eval : ndarray, shape (nfev,)
        Violation of the best point after each evaluation (zeros when unconstrained;
        ``inf`` until the first finite value).
    """

    X: FloatArray
    f: FloatArray
    batch_sizes: np.ndarray
    violation: FloatArray | None = None
    best_per_eval: FloatArray = field(init=False)
    best_per_iteration: FloatArray = field(init=False)
    best_violation_per_eval: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        index = running_best(feasibility_rank(self.f, self.violation))
        found = index >= 0
        safe = np.where(found, index, 0)
        best = np.where(found, self.f[safe] if self.f.size else 0.0, np.inf)
        v = np.zeros(self.f.size) if self.violation is None else self.violation
        best_v = np.where(found, v[safe] if v.size else 0.0, np.inf)
        ends = np.cumsum(self.batch_sizes) - 1
        object.__setattr__(self, "best_per_eval", best)
        object.__setattr__(self, "best_per_iteration", best[ends] if ends.size else np.empty(0))
        object.__setattr__(self, "best_violation_per_eval", best_v)

    @property
    def nfev(self) -> int:
        """Number of evaluations."""
        return int(self.f.size)

    @property
    def nit(self) -> int:
        """Number of completed iterations."""
        return int(self.batch_sizes.size)


@dataclass(eq=False)
class Checkpoint:
    """What is needed to resume a run exactly where it stopped.

    Pass it (or the :class:`OptimizeResult` holding it) to
    ``minimize(..., resume_from=...)``. It is picklable; :meth:`save` and
    :meth:`load` are small conveniences around :mod:`pickle`.

    Attributes
    ----------
    method : str
        Registry name of the optimizer.
    bounds : ndarray, shape (d, 2)
        The bounds, as ``(p_min, p_max)`` rows.
    options : dict
        The options the optimizer was built with.
    seed : numpy.random.Generator
        A copy of the random generator as it was when the optimizer was built.
    seed_spec : int or None
        The integer seed, if the run was seeded with one.
    X, f : ndarray
        The evaluation history (see :class:`History`).
    batch_sizes : ndarray of int
        Size of each completed iteration. Evaluations beyond ``batch_sizes.sum()``
        are the leading points of a batch cut short by the budget; resuming
        evaluates only its remaining points.
    optimizer_state : dict or None
        :meth:`~imptune.optim.Optimizer.state_dict` of the optimizer at the time of
        the checkpoint, or ``None`` for optimizers without one (the scipy bridges).
        When ``None``, resuming replays ``X``/``f`` into a fresh optimizer.
    violation : ndarray or None
        Constraint violations of ``X`` in a constrained run (``None`` otherwise).
    """

    method: str
    bounds: FloatArray
    options: dict[str, Any]
    seed: np.random.Generator
    seed_spec: int | None
    X: FloatArray
    f: FloatArray
    batch_sizes: np.ndarray
    optimizer_state: dict[str, Any] | None
    version: int = 1
    violation: FloatArray | None = None

    @property
    def nfev(self) -> int:
        """Number of evaluations recorded."""
        return int(self.f.size)

    @property
    def nit(self) -> int:
        """Number of completed iterations recorded."""
        return int(self.batch_sizes.size)

    @property
    def n_pending(self) -> int:
        """Evaluated points of a batch cut short by the budget (not yet told)."""
        return self.nfev - int(self.batch_sizes.sum())

    def save(self, path: str | PathLike[str]) -> None:
        """Pickle the checkpoint to ``path``."""
        with open(path, "wb") as stream:
            pickle.dump(self, stream, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def load(path: str | PathLike[str]) -> Checkpoint:
        """Load a checkpoint written by :meth:`save` (only load trusted files)."""
        with open(path, "rb") as stream:
            checkpoint = pickle.load(stream)
        if not isinstance(checkpoint, Checkpoint):
            raise TypeError(f"{path!s} does not contain a Checkpoint")
        return checkpoint


@dataclass(frozen=True, eq=False)
class IterationState:
    """What a ``minimize`` callback receives after each iteration.

    Attributes
    ----------
    iteration : int
        Number of completed iterations (1 after the first batch).
    x : ndarray, shape (d,)
        Best point so far.
    fun : float
        Its objective value.
    nfev : int
        Number of evaluations so far.
    X : ndarray, shape (N, d)
        The batch of this iteration.
    f : ndarray, shape (N,)
        Its objective values.
    violation : float
        Total normalised constraint violation of the best point (0 if feasible).
    feasible : bool
        Whether the best point meets every constraint (always true unconstrained).
    """

    iteration: int
    x: FloatArray | None
    fun: float
    nfev: int
    X: FloatArray
    f: FloatArray
    _make_checkpoint: Callable[[], Checkpoint] = field(repr=False)
    violation: float = 0.0
    feasible: bool = True

    def checkpoint(self) -> Checkpoint:
        """A :class:`Checkpoint` of the run at this iteration.

        Call it from within the callback (it snapshots the live optimizer).
        """
        return self._make_checkpoint()


class OptimizeResult(scipy.optimize.OptimizeResult):
    """Result of :func:`imptune.optim.minimize` (a :class:`scipy.optimize.OptimizeResult`).

    Attributes
    ----------
    x : ndarray, shape (d,)
        Best point found (over every evaluation, including a truncated last batch).
        If no finite value was ever obtained, the first evaluated point.
    fun : float
        Its objective value (``inf`` if none was finite).
    violation : float
        Total normalised constraint violation of ``x`` (``0``: feasible; always ``0``
        for an unconstrained run).
    feasible : bool
        Whether ``x`` meets every constraint (true for an unconstrained run with a
        finite value). In a constrained run ``x`` is the best point by Deb's rules:
        the feasible point of lowest objective, or if there is none, the point of
        least violation.
    constrained : bool
        Whether the objective returned violations.
    nfev : int
        Number of objective evaluations.
    nit : int
        Number of completed iterations (ask/tell rounds).
    success : bool
        False only if no finite objective value was found.
    message : str
        Why the run stopped.
    method : str
        Registry name of the optimizer.
    history : History
        The evaluation history.
    checkpoint : Checkpoint
        State to resume the run with ``minimize(..., resume_from=result)``.
    """
