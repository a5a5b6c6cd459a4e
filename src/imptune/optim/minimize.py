"""The optimisation loop: :func:`minimize`, plus resume by snapshot or by replay."""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from numbers import Integral
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_int
from .base import (
    BoundsLike,
    FloatArray,
    Optimizer,
    SeedLike,
    _options_equal,
    as_bounds,
    as_generator,
    get_optimizer_class,
    make_optimizer,
)
from .feasibility import Evaluated, check_violation, feasibility_rank
from .result import Checkpoint, History, IterationState, OptimizeResult

__all__ = ["DEFAULT_MAX_ITER", "minimize", "replay", "restore_optimizer"]

DEFAULT_MAX_ITER = 100
"""Iteration budget of :func:`minimize` when neither ``max_iter`` nor ``max_evals``
is given."""

Objective = Callable[[Any], Any]
BatchEvaluator = Callable[[FloatArray], ArrayLike]


def replay(
    optimizer: Optimizer,
    X: ArrayLike,
    f: ArrayLike,
    batch_sizes: ArrayLike,
    violation: ArrayLike | None = None,
) -> None:
    """Fast-forward a fresh optimizer through a recorded evaluation history.

    The optimizer must have been built with the same method, bounds, options and
    seed as the recorded run. Each recorded batch is asked again (and checked to be
    identical to the record) and told its recorded values; the objective is never
    called. Evaluations beyond ``sum(batch_sizes)`` (a batch cut short by the
    budget) are checked against the leading points of the next batch, which is left
    pending.

    Parameters
    ----------
    optimizer : Optimizer
        A freshly built optimizer.
    X : array_like, shape (nfev, d)
        Recorded points, in evaluation order.
    f : array_like, shape (nfev,)
        Their values.
    batch_sizes : array_like of int, shape (nit,)
        Size of each recorded iteration.
    violation : array_like, shape (nfev,), optional
        Recorded constraint violations of a constrained run.

    Raises
    ------
    RuntimeError
        If the optimizer asks for points different from the record (different seed,
        options or library version).
    """
    X = np.asarray(X, dtype=float)
    f = np.asarray(f, dtype=float)
    v = None if violation is None else np.asarray(violation, dtype=float)
    start = 0
    for iteration, size in enumerate(np.asarray(batch_sizes, dtype=int).tolist(), start=1):
        asked = optimizer.ask()
        stop = start + size
        if asked.shape[0] != size or not np.array_equal(asked, X[start:stop]):
            raise RuntimeError(
                f"replay diverged at iteration {iteration}: the optimizer asked for other "
                "points than recorded (different seed, options or library version?)"
            )
        optimizer.tell(asked, f[start:stop], None if v is None else v[start:stop])
        start = stop
    if start < X.shape[0]:
        asked = optimizer.ask()
        tail = X[start:]
        if asked.shape[0] < tail.shape[0] or not np.array_equal(asked[: tail.shape[0]], tail):
            raise RuntimeError(
                "replay diverged on the truncated last batch: the optimizer asked for other "
                "points than recorded"
            )


def restore_optimizer(checkpoint: Checkpoint, *, mode: str = "auto") -> Optimizer:
    """Rebuild the optimizer of a checkpointed run, in the state it was saved in.

    Parameters
    ----------
    checkpoint : Checkpoint
        The checkpoint.
    mode : {"auto", "state", "replay"}
        ``"state"`` loads ``checkpoint.optimizer_state``; ``"replay"`` replays the
        history into a new optimizer (see :func:`replay`); ``"auto"`` uses the state
        when there is one and replays otherwise.

    Returns
    -------
    Optimizer

    Raises
    ------
    ValueError
        For an unknown mode, or ``mode="state"`` without a saved state.
    """
    if mode not in ("auto", "state", "replay"):
        raise ValueError(f"mode must be 'auto', 'state' or 'replay', got {mode!r}")
    optimizer = make_optimizer(
        checkpoint.method,
        checkpoint.bounds,
        seed=copy.deepcopy(checkpoint.seed),
        options=checkpoint.options,
    )
    use_state = checkpoint.optimizer_state is not None and mode != "replay"
    if mode == "state" and not use_state:
        raise ValueError("the checkpoint holds no optimizer state; use mode='replay'")
    if use_state:
        assert checkpoint.optimizer_state is not None
        optimizer.load_state_dict(checkpoint.optimizer_state)
    else:
        replay(optimizer, checkpoint.X, checkpoint.f, checkpoint.batch_sizes, checkpoint.violation)
    return optimizer


class _Recorder:
    """Accumulates the history of a run and tracks the best evaluation."""

    def __init__(self, dim: int) -> None:
        self.dim = dim
        self._X: list[FloatArray] = []
        self._f: list[FloatArray] = []
        self._v: list[FloatArray] = []
        self.constrained: bool | None = None  # set by the first batch
        self.batch_sizes: list[int] = []
        self.nfev = 0
        self.told = 0  # evaluations belonging to completed iterations
        self.best_x: FloatArray | None = None
        self.best_f = np.inf
        self.best_violation = 0.0
        self._best_rank = np.inf
        self.first_x: FloatArray | None = None

    @classmethod
    def from_checkpoint(cls, checkpoint: Checkpoint) -> _Recorder:
        recorder = cls(int(checkpoint.bounds.shape[0]))
        v = checkpoint.violation
        recorder.add(
            np.asarray(checkpoint.X, dtype=float),
            np.asarray(checkpoint.f, dtype=float),
            None if v is None else np.asarray(v, dtype=float),
        )
        recorder.batch_sizes = [int(s) for s in checkpoint.batch_sizes]
        recorder.told = sum(recorder.batch_sizes)
        return recorder

    @property
    def nit(self) -> int:
        return len(self.batch_sizes)

    @property
    def n_pending(self) -> int:
        return self.nfev - self.told

    def add(self, X: FloatArray, f: FloatArray, v: FloatArray | None = None) -> None:
        if X.shape[0] == 0:
            return
        constrained = v is not None
        if self.constrained is None:
            self.constrained = constrained
        elif self.constrained != constrained:
            raise ValueError(
                "the evaluator must return an Evaluated(f, violation) for every batch of a "
                "constrained run and plain values for every batch of an unconstrained one"
            )
        self._X.append(np.array(X, dtype=float))
        self._f.append(np.array(f, dtype=float))
        if v is not None:
            self._v.append(np.array(v, dtype=float))
        if self.first_x is None:
            self.first_x = self._X[-1][0].copy()
        self.nfev += X.shape[0]
        ranked = feasibility_rank(f, v)
        i = int(np.argmin(ranked))
        if ranked[i] < self._best_rank:
            self._best_rank = float(ranked[i])
            self.best_f = float(f[i])
            self.best_violation = 0.0 if v is None else float(v[i])
            self.best_x = np.array(X[i], dtype=float)

    def pending_values(self) -> tuple[FloatArray, FloatArray | None]:
        v = self.violations()
        return self.arrays()[1][self.told :], None if v is None else v[self.told :]

    def violations(self) -> FloatArray | None:
        if not self.constrained:
            return None
        if len(self._v) > 1:
            self._v = [np.concatenate(self._v)]
        return self._v[0] if self._v else np.empty(0)

    def complete_iteration(self, size: int) -> None:
        self.batch_sizes.append(size)
        self.told += size

    def arrays(self) -> tuple[FloatArray, FloatArray]:
        if len(self._X) > 1:  # consolidate, so repeated calls stay cheap
            self._X = [np.concatenate(self._X)]
            self._f = [np.concatenate(self._f)]
        if not self._X:
            return np.empty((0, self.dim)), np.empty(0)
        return self._X[0], self._f[0]

    def history(self) -> History:
        X, f = self.arrays()
        v = self.violations()
        return History(
            X=X.copy(),
            f=f.copy(),
            batch_sizes=np.array(self.batch_sizes, dtype=int),
            violation=None if v is None else v.copy(),
        )


def _batch_evaluator(
    fun: Objective | None, vectorized: bool, evaluator: BatchEvaluator | None
) -> Callable[[FloatArray], tuple[FloatArray, FloatArray | None]]:
    """Build ``evaluate(X) -> (f, violation or None)`` from the objective or evaluator."""
    if evaluator is not None:
        if not callable(evaluator):
            raise ValueError(f"evaluator must be callable, got {evaluator!r}")
        batch: BatchEvaluator = evaluator
    elif not callable(fun):
        raise ValueError(f"fun must be callable (or pass evaluator=...), got {fun!r}")
    elif vectorized:
        batch = fun
    else:

        def batch(X: FloatArray) -> list[Any]:
            return [fun(x) for x in X]

    def evaluate(X: FloatArray) -> tuple[FloatArray, FloatArray | None]:
        raw = batch(np.array(X, dtype=float))  # a private, writable copy
        violation = None
        if isinstance(raw, Evaluated):
            raw, violation = raw.f, raw.violation
        elif isinstance(raw, list) and raw and all(isinstance(r, Evaluated) for r in raw):
            raw, violation = [r.f for r in raw], [r.violation for r in raw]
        try:
            values = np.asarray(raw, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"the objective must return real numbers, got {raw!r}") from exc
        if values.size != X.shape[0]:
            raise ValueError(
                f"the objective returned {values.size} values for a batch of {X.shape[0]} "
                f"points (shape {values.shape})"
            )
        if violation is not None:
            violation = check_violation(violation, X.shape[0])
        return values.reshape(-1), violation

    return evaluate


def _resolve_checkpoint(resume_from: Checkpoint | OptimizeResult) -> Checkpoint:
    if isinstance(resume_from, Checkpoint):
        return resume_from
    checkpoint = getattr(resume_from, "checkpoint", None)
    if not isinstance(checkpoint, Checkpoint):
        raise ValueError(
            "resume_from must be a Checkpoint or an OptimizeResult returned by minimize()"
        )
    return checkpoint


def minimize(
    fun: Objective | None,
    bounds: BoundsLike,
    method: str = "bees",
    *,
    seed: SeedLike = None,
    max_iter: int | None = None,
    max_evals: int | None = None,
    vectorized: bool = False,
    options: Mapping[str, Any] | None = None,
    callback: Callable[[IterationState], Any] | None = None,
    evaluator: BatchEvaluator | None = None,
    resume_from: Checkpoint | OptimizeResult | None = None,
) -> OptimizeResult:
    """Minimise a black-box function over a box with a registered optimizer.

    Parameters
    ----------
    fun : callable or None
        ``fun(x) -> float`` for a point ``x`` of shape ``(d,)``; with
        ``vectorized=True``, ``fun(X) -> f`` for ``X`` of shape ``(N, d)`` returning
        ``N`` values. May be ``None`` when ``evaluator`` is given. ``nan`` and
        infinite values are allowed and rank worst.
    bounds : BoundsLike
        ``d`` ``(p_min, p_max)`` pairs, a :class:`~imptune.optim.Bounds` or a
        :class:`scipy.optimize.Bounds`.
    method : str, default "bees"
        Registry name, see :func:`~imptune.optim.available_optimizers`.
    seed : SeedLike
        Seed of the optimizer's random stream. The same seed gives a bit-identical
        run, whichever way the batches are evaluated.
    max_iter : int, optional
        Maximum number of iterations (ask/tell rounds; the first batch counts).
    max_evals : int, optional
        Maximum number of evaluations, never exceeded. When the next batch does not
        fit, only its leading points are evaluated (up to the budget) and recorded;
        they count in ``nfev``, ``history`` and the best point, but the batch is not
        told to the optimizer and does not count as an iteration. Resuming with a
        larger budget evaluates the rest of that batch.
    vectorized : bool, default False
        Whether ``fun`` evaluates a whole batch at once.
    options : mapping, optional
        Options of the optimizer (unknown keys raise ``ValueError``).
    callback : callable, optional
        ``callback(state)`` after each iteration, with an
        :class:`~imptune.optim.IterationState` (iteration number, best ``x`` and
        ``fun``, ``nfev``, the batch, and ``state.checkpoint()``). Returning a true
        value stops the run.
    evaluator : callable, optional
        ``evaluator(X) -> f`` for ``X`` of shape ``(N, d)``; when given it replaces
        ``fun`` for every evaluation (the hook for parallel or distributed batch
        evaluation). It receives a private copy of the batch.

        Constrained problems: ``fun`` (or ``evaluator``) returns an
        :class:`~imptune.optim.Evaluated` ``(f, violation)`` instead of plain values,
        a batch of them (vectorised or evaluator) or one per point; ``violation >= 0``
        is the total normalised constraint violation (``0``: feasible). Every
        optimizer then ranks feasibility-first by Deb's rules (see
        :mod:`imptune.optim.feasibility`), and the result says whether ``x`` is
        ``feasible`` and its ``violation``.
    resume_from : Checkpoint or OptimizeResult, optional
        Continue a previous run (from ``result.checkpoint``, a
        ``state.checkpoint()`` taken in a callback, or :meth:`Checkpoint.load`). The
        budgets are totals, counting the previous part, so resuming up to
        ``max_iter=k`` gives exactly the run an uninterrupted ``max_iter=k`` would
        have. ``method``, ``bounds`` and ``options`` must match the checkpoint;
        ``seed`` must be ``None`` or the checkpoint's integer seed.

    Returns
    -------
    OptimizeResult
        With ``x``, ``fun``, ``nfev``, ``nit``, ``success``, ``message``,
        ``method``, ``history``, ``checkpoint``, ``violation``, ``feasible`` and
        ``constrained``.

    Raises
    ------
    ValueError
        On invalid bounds, budgets, options or an inconsistent ``resume_from``.

    Notes
    -----
    Without ``max_iter`` and ``max_evals`` the budget is :data:`DEFAULT_MAX_ITER`
    (100) iterations; for the sequential methods (Nelder-Mead, Hooke-Jeeves), whose
    batches are single points, that is 100 evaluations, so prefer ``max_evals`` to
    compare methods. The run also ends when the optimizer stops by itself
    (convergence) or the callback asks to.
    """
    if max_iter is not None:
        max_iter = check_int("max_iter", max_iter, minimum=1)
    if max_evals is not None:
        max_evals = check_int("max_evals", max_evals, minimum=1)
    if max_iter is None and max_evals is None:
        max_iter = DEFAULT_MAX_ITER
    box = as_bounds(bounds)
    evaluate = _batch_evaluator(fun, bool(vectorized), evaluator)
    options = dict(options or {})
    name = get_optimizer_class(method).name

    if resume_from is not None:
        checkpoint = _resolve_checkpoint(resume_from)
        if checkpoint.method != name:
            raise ValueError(
                f"resume_from: the checkpoint was made with method {checkpoint.method!r}, "
                f"not {name!r}"
            )
        if as_bounds(checkpoint.bounds) != box:
            raise ValueError("resume_from: the checkpoint was made with different bounds")
        if not _options_equal(checkpoint.options, options):
            raise ValueError(
                f"resume_from: the checkpoint was made with options {checkpoint.options!r}, "
                f"not {options!r}"
            )
        if seed is not None and not (
            isinstance(seed, Integral)
            and not isinstance(seed, bool)
            and checkpoint.seed_spec == int(seed)
        ):
            raise ValueError(
                "resume_from: the random state comes from the checkpoint; pass seed=None "
                f"(or the original integer seed {checkpoint.seed_spec!r})"
            )
        seed_copy, seed_spec = checkpoint.seed, checkpoint.seed_spec
        optimizer = restore_optimizer(checkpoint)
        recorder = _Recorder.from_checkpoint(checkpoint)
    else:
        rng = as_generator(seed)
        seed_copy = copy.deepcopy(rng)
        is_int = isinstance(seed, Integral) and not isinstance(seed, bool)
        seed_spec = int(seed) if is_int else None
        optimizer = make_optimizer(name, box, seed=rng, options=options)
        recorder = _Recorder(box.dim)

    def make_checkpoint() -> Checkpoint:
        X, f = recorder.arrays()
        state = optimizer.state_dict() if optimizer.supports_state_dict else None
        return Checkpoint(
            method=name,
            bounds=box.as_array(),
            options=copy.deepcopy(options),
            seed=copy.deepcopy(seed_copy),
            seed_spec=seed_spec,
            X=X.copy(),
            f=f.copy(),
            batch_sizes=np.array(recorder.batch_sizes, dtype=int),
            optimizer_state=state,
            violation=None if recorder.violations() is None else recorder.violations().copy(),
        )

    try:
        message = _run(
            optimizer, recorder, evaluate, max_iter, max_evals, callback, make_checkpoint
        )
        checkpoint = make_checkpoint()
    finally:
        optimizer.close()

    success = bool(np.isfinite(recorder.best_f))
    if not success:
        message += "; no finite objective value was found"
    x = recorder.best_x if success else recorder.first_x
    feasible = success and recorder.best_violation == 0.0
    if success and not feasible:
        message += (
            f"; no feasible point was found (least total violation {recorder.best_violation:.4g})"
        )
    return OptimizeResult(
        x=None if x is None else x.copy(),
        fun=recorder.best_f if success else np.inf,
        violation=recorder.best_violation if success else np.inf,
        feasible=feasible,
        constrained=bool(recorder.constrained),
        nfev=recorder.nfev,
        nit=recorder.nit,
        success=success,
        message=message,
        method=name,
        history=recorder.history(),
        checkpoint=checkpoint,
    )


def _run(
    optimizer: Optimizer,
    recorder: _Recorder,
    evaluate: Callable[[FloatArray], FloatArray],
    max_iter: int | None,
    max_evals: int | None,
    callback: Callable[[IterationState], Any] | None,
    make_checkpoint: Callable[[], Checkpoint],
) -> str:
    """The ask/evaluate/tell loop; returns the stop message."""
    while True:
        if optimizer.done:
            return f"optimizer converged: {optimizer.message}"
        if max_iter is not None and recorder.nit >= max_iter:
            return f"maximum number of iterations reached ({max_iter})"
        if max_evals is not None and recorder.nfev >= max_evals:
            return f"maximum number of evaluations reached ({max_evals})"
        X = optimizer.ask()
        done_before = recorder.n_pending  # leading points evaluated before a resume
        size = X.shape[0]
        if max_evals is not None and recorder.nfev + size - done_before > max_evals:
            take = max_evals - recorder.nfev
            part = X[done_before : done_before + take]
            recorder.add(part, *evaluate(part))
            return (
                f"maximum number of evaluations reached ({max_evals}); the last batch was "
                f"cut short ({done_before + take} of {size} points evaluated and recorded; the "
                "optimizer was not given them, so they did not steer the search)"
            )
        rest = X[done_before:]
        f_rest, v_rest = evaluate(rest)
        recorder.add(rest, f_rest, v_rest)
        f, v = f_rest, v_rest
        if done_before:
            f_before, v_before = recorder.pending_values()
            f = np.concatenate((f_before[:done_before], f_rest))
            if v_rest is not None and v_before is not None:
                v = np.concatenate((v_before[:done_before], v_rest))
        optimizer.tell(X, f, v)
        recorder.complete_iteration(size)
        if callback is not None:
            state = IterationState(
                iteration=recorder.nit,
                x=None if recorder.best_x is None else recorder.best_x.copy(),
                fun=recorder.best_f,
                nfev=recorder.nfev,
                X=np.array(X),
                f=np.array(f),
                _make_checkpoint=make_checkpoint,
                violation=recorder.best_violation,
                feasible=recorder.best_violation == 0.0,
            )
            if callback(state):
                return f"stopped by callback at iteration {recorder.nit}"
