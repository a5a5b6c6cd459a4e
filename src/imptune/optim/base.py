"""The ask/tell interface shared by every optimizer, box bounds, and the registry.

An optimizer minimises a black box ``fun(x) -> float`` over a box
``p_min <= x <= p_max``. It never calls the function itself: :meth:`Optimizer.ask`
returns a whole batch of points, the caller evaluates them however it likes (in
parallel, on a cluster, from a cache) and hands the values back with
:meth:`Optimizer.tell`. :func:`imptune.optim.minimize` is the ready-made loop around
this protocol.

Optimizers are registered by name with :func:`register_optimizer` and built with
:func:`make_optimizer`, which validates option names.
"""

from __future__ import annotations

import abc
import copy
import inspect
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .feasibility import check_violation, feasibility_rank

__all__ = [
    "Bounds",
    "BoundsLike",
    "NonFinitePenalty",
    "Optimizer",
    "SeedLike",
    "as_bounds",
    "as_generator",
    "available_optimizers",
    "check_start_point",
    "get_optimizer_class",
    "make_optimizer",
    "register_optimizer",
]

SeedLike = int | np.integer | np.random.Generator | np.random.SeedSequence | None
"""What may be passed as ``seed``: ``None`` (fresh OS entropy), an integer, a
:class:`numpy.random.SeedSequence` or a :class:`numpy.random.Generator` (used as is,
so its state advances)."""

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- bounds
class Bounds:
    """A box ``p_min <= x <= p_max`` of finite, non-empty extent in every dimension.

    Parameters
    ----------
    p_min, p_max : array_like, shape (d,)
        Lower and upper bounds. Both must be finite and ``p_min < p_max`` in every
        dimension.

    Raises
    ------
    ValueError
        On wrong shapes, non-finite values or ``p_min >= p_max``.
    """

    __slots__ = ("_centre", "_lower", "_upper", "_width")

    def __init__(self, p_min: ArrayLike, p_max: ArrayLike) -> None:
        lower = _as_vector("bounds: p_min", p_min)
        upper = _as_vector("bounds: p_max", p_max)
        if lower.shape != upper.shape:
            raise ValueError(
                f"bounds: p_min and p_max must have the same length, got {lower.size} "
                f"and {upper.size}"
            )
        bad = np.flatnonzero(~(lower < upper))
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                "bounds: p_min must be strictly less than p_max in every dimension "
                f"(allowed: p_min < p_max); dimension {i} has p_min={float(lower[i])!r} >= "
                f"p_max={float(upper[i])!r}"
            )
        width = upper - lower
        if not np.all(np.isfinite(width)):
            raise ValueError("bounds: the width p_max - p_min overflows to infinity")
        for array in (lower, upper, width):
            array.setflags(write=False)
        self._lower = lower
        self._upper = upper
        self._width = width
        centre = 0.5 * (lower + upper)
        centre.setflags(write=False)
        self._centre = centre

    @property
    def lower(self) -> FloatArray:
        """Lower bounds ``p_min``, shape ``(d,)`` (read-only)."""
        return self._lower

    @property
    def upper(self) -> FloatArray:
        """Upper bounds ``p_max``, shape ``(d,)`` (read-only)."""
        return self._upper

    @property
    def width(self) -> FloatArray:
        """Range ``p_max - p_min`` of each variable, shape ``(d,)`` (read-only)."""
        return self._width

    @property
    def centre(self) -> FloatArray:
        """Centre of the box, shape ``(d,)`` (read-only)."""
        return self._centre

    @property
    def dim(self) -> int:
        """Number of variables ``d``."""
        return int(self._lower.size)

    def as_array(self) -> FloatArray:
        """Return the bounds as a ``(d, 2)`` array of ``(p_min, p_max)`` rows."""
        return np.column_stack((self._lower, self._upper))

    def clip(self, X: ArrayLike) -> FloatArray:
        """Return ``X`` clipped into the box (a new array)."""
        return np.clip(np.asarray(X, dtype=float), self._lower, self._upper)

    def contains(self, X: ArrayLike) -> bool:
        """Whether every point (row) of ``X`` lies inside the closed box."""
        X = np.asarray(X, dtype=float)
        return bool(np.all((X >= self._lower) & (X <= self._upper)))

    def to_unit(self, X: ArrayLike) -> FloatArray:
        """Map points of the box to the unit cube ``[0, 1]^d``."""
        return (np.asarray(X, dtype=float) - self._lower) / self._width

    def from_unit(self, U: ArrayLike) -> FloatArray:
        """Map points of the unit cube to the box, clipped against rounding."""
        return np.clip(self._lower + np.asarray(U, dtype=float) * self._width,
                       self._lower, self._upper)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Bounds):
            return NotImplemented
        return np.array_equal(self._lower, other._lower) and np.array_equal(
            self._upper, other._upper
        )

    __hash__ = None  # type: ignore[assignment]

    def __getstate__(self) -> tuple[FloatArray, FloatArray]:
        return (np.array(self._lower), np.array(self._upper))

    def __setstate__(self, state: tuple[FloatArray, FloatArray]) -> None:
        self.__init__(*state)  # type: ignore[misc]

    def __repr__(self) -> str:
        return f"Bounds(p_min={self._lower.tolist()}, p_max={self._upper.tolist()})"


BoundsLike = Bounds | ArrayLike
"""Bounds as a :class:`Bounds`, a :class:`scipy.optimize.Bounds` (with array ``lb``
and ``ub``), or, as in :func:`scipy.optimize.minimize`, a sequence of ``d``
``(p_min, p_max)`` pairs, i.e. an array of shape ``(d, 2)``."""


def _as_vector(name: str, value: ArrayLike) -> FloatArray:
    try:
        vector = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a sequence of real numbers, got {value!r}") from exc
    if vector.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {vector.shape}")
    if vector.size == 0:
        raise ValueError(f"{name} must not be empty (allowed: at least one dimension)")
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} must be finite, got {vector.tolist()}")
    return vector


def as_bounds(bounds: BoundsLike) -> Bounds:
    """Convert any accepted form of bounds to :class:`Bounds`.

    Parameters
    ----------
    bounds : Bounds, scipy.optimize.Bounds or array_like of shape (d, 2)
        ``d`` ``(p_min, p_max)`` pairs, one per variable (the convention of
        :func:`scipy.optimize.minimize`).

    Returns
    -------
    Bounds

    Raises
    ------
    ValueError
        On wrong shapes, non-finite values or ``p_min >= p_max``.
    """
    if isinstance(bounds, Bounds):
        return bounds
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):  # scipy.optimize.Bounds
        lb = np.asarray(bounds.lb, dtype=float)  # type: ignore[union-attr]
        ub = np.asarray(bounds.ub, dtype=float)  # type: ignore[union-attr]
        if lb.ndim != 1:
            raise ValueError("bounds: a scipy Bounds must have one-dimensional lb and ub arrays")
        return Bounds(lb, ub)
    try:
        array = np.array(bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            "bounds must be a sequence of (p_min, p_max) pairs, i.e. an array of shape "
            f"(d, 2) with d >= 1; got {bounds!r}"
        ) from exc
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 1:
        raise ValueError(
            "bounds must be a sequence of (p_min, p_max) pairs, i.e. an array of shape "
            f"(d, 2) with d >= 1; got shape {array.shape}"
        )
    return Bounds(array[:, 0], array[:, 1])


def check_start_point(bounds: Bounds, x0: ArrayLike | None) -> FloatArray:
    """Validate a starting point ``x0`` (``None`` gives the centre of the box).

    Returns
    -------
    ndarray, shape (d,)
        A new array.

    Raises
    ------
    ValueError
        If ``x0`` has the wrong shape, is not finite or lies outside the bounds.
    """
    if x0 is None:
        return np.array(bounds.centre)
    try:
        point = np.array(x0, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"x0 must be a sequence of {bounds.dim} real numbers") from exc
    if point.shape != (bounds.dim,):
        raise ValueError(f"x0 must have shape ({bounds.dim},), got shape {point.shape}")
    if not np.all(np.isfinite(point)) or not bounds.contains(point):
        raise ValueError(
            f"x0 must be finite and inside the bounds {bounds!r}, got {point.tolist()}"
        )
    return point


def as_generator(seed: SeedLike) -> np.random.Generator:
    """Turn ``seed`` into a :class:`numpy.random.Generator`.

    A Generator is returned unchanged (not copied); anything else is passed to
    :func:`numpy.random.default_rng`.

    Raises
    ------
    ValueError
        If ``seed`` is of an unsupported type.
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(
            "seed must be None, a non-negative int, a numpy SeedSequence or a numpy "
            f"Generator, got {seed!r}"
        )
    if seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed}")
    return np.random.default_rng(int(seed))


class NonFinitePenalty:
    """Replace ``+inf`` objective values by a finite penalty.

    Used in front of libraries that do arithmetic on objective values (CMA-ES,
    Nelder-Mead) and would be derailed by ``inf`` or ``nan``. The penalty is the worst
    finite value seen so far plus ``max(1, |worst|)``, so it always ranks below
    every finite value seen up to then; before any finite value is seen it is
    ``1e100``.
    """

    __slots__ = ("worst",)

    def __init__(self) -> None:
        self.worst: float | None = None

    def __call__(self, f: FloatArray) -> FloatArray:
        """Return a copy of ``f`` with non-finite entries replaced by the penalty."""
        finite = np.isfinite(f)
        if finite.any():
            batch_worst = float(f[finite].max())
            if self.worst is None or batch_worst > self.worst:
                self.worst = batch_worst
        if finite.all():
            return np.array(f, dtype=float)
        penalty = 1e100 if self.worst is None else self.worst + max(1.0, abs(self.worst))
        return np.where(finite, f, penalty)

    def __getstate__(self) -> tuple[float | None]:
        return (self.worst,)  # a tuple: a falsy state would skip __setstate__

    def __setstate__(self, state: tuple[float | None]) -> None:
        (self.worst,) = state


# ------------------------------------------------------------------------ interface
class Optimizer(abc.ABC):
    """Base class of the ask/tell optimizers.

    Subclasses implement :meth:`_ask` and :meth:`_tell`; the public :meth:`ask` and
    :meth:`tell` add the checks and the bookkeeping common to all of them:

    * :meth:`ask` returns a read-only ``(N, d)`` array whose rows are all inside the
      bounds. It is idempotent: until :meth:`tell` is called it returns the same
      pending batch again (this is what makes resuming a run mid-batch possible).
    * :meth:`tell` takes the values of exactly that batch. ``nan``, ``+inf`` and
      ``-inf`` all rank worst: they reach the subclass as ``+inf`` and never become
      :attr:`best_f`.

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Seed of the optimizer's random stream (see :data:`SeedLike`). The same seed
        gives bit-identical batches, however the batches are evaluated.

    Attributes
    ----------
    name : str
        Registry name (class attribute, set by :func:`register_optimizer`).
    supports_state_dict : bool
        Whether :meth:`state_dict` is available (class attribute). When it is not,
        resume works by replaying the recorded evaluations, see
        :func:`imptune.optim.replay`.
    bounds : Bounds
        The search box.
    rng : numpy.random.Generator
        The random stream.
    nit : int
        Number of completed ask/tell rounds ("iterations").
    nfev : int
        Number of values told so far.
    best_x : ndarray or None
        Best point told so far (``None`` until a finite value has been told).
    best_f : float
        Its value (``inf`` until a finite value has been told).
    best_violation : float
        Its total normalised constraint violation (``0``: feasible, or an
        unconstrained run).
    message : str
        Why the optimizer stopped, once :attr:`done` is true.
    """

    name: ClassVar[str] = ""
    supports_state_dict: ClassVar[bool] = True

    def __init__(self, bounds: BoundsLike, *, seed: SeedLike = None) -> None:
        self.bounds = as_bounds(bounds)
        self.rng = as_generator(seed)
        self.nit = 0
        self.nfev = 0
        self.best_x: FloatArray | None = None
        self.best_f = float("inf")
        self.best_violation = 0.0
        self._best_rank = float("inf")
        self.message = ""
        self._done = False
        self._pending: FloatArray | None = None

    # ---------------------------------------------------------------- properties
    @property
    def dim(self) -> int:
        """Number of variables ``d``."""
        return self.bounds.dim

    @property
    def done(self) -> bool:
        """Whether the optimizer has stopped by itself (converged); no more batches."""
        return self._done

    @property
    def pending(self) -> bool:
        """Whether a batch has been asked and not yet told."""
        return self._pending is not None

    # ------------------------------------------------------------------ protocol
    def ask(self) -> FloatArray:
        """Return the next batch of points to evaluate.

        Returns
        -------
        ndarray, shape (N, d)
            Read-only array of points, every one inside the bounds. Until
            :meth:`tell` is called, further calls return the same batch.

        Raises
        ------
        RuntimeError
            If the optimizer is :attr:`done`.
        """
        if self._pending is not None:
            return self._pending
        if self._done:
            raise RuntimeError(
                f"{type(self).__name__}: the optimizer has stopped ({self.message}); "
                "no further batches can be asked"
            )
        X = self._ask()
        np.maximum(X, self.bounds.lower, out=X)
        np.minimum(X, self.bounds.upper, out=X)
        X.setflags(write=False)
        self._pending = X
        return X

    def tell(self, X: ArrayLike, f: ArrayLike, violation: ArrayLike | None = None) -> None:
        """Report the objective values of the batch returned by :meth:`ask`.

        Parameters
        ----------
        X : array_like, shape (N, d)
            The batch returned by the last :meth:`ask` (the same object or an equal
            array).
        f : array_like, shape (N,)
            Objective values; ``nan`` and infinities are allowed and rank worst.
        violation : array_like, shape (N,), optional
            Total normalised constraint violations (``>= 0``, ``0``: feasible) of a
            constrained problem. The points are then ranked feasibility-first by
            Deb's rules: the subclass receives the ranking key of
            :func:`~imptune.optim.feasibility.feasibility_rank` in place of ``f``,
            so every optimizer compares candidates by that order.

        Raises
        ------
        RuntimeError
            If no batch is pending.
        ValueError
            If ``X`` is not the pending batch or ``f`` has the wrong shape.
        """
        pending = self._pending
        if pending is None:
            raise RuntimeError(f"{type(self).__name__}: tell() called without a pending ask()")
        if X is not pending:
            X = np.asarray(X, dtype=float)
            if X.shape != pending.shape or not np.array_equal(X, pending):
                raise ValueError(
                    "tell: X must be the batch returned by the last ask() "
                    f"(shape {pending.shape}), got a different array of shape {X.shape}"
                )
        values = np.asarray(f, dtype=float)
        if values.shape != (pending.shape[0],):
            raise ValueError(
                f"tell: f must have shape ({pending.shape[0]},) to match the batch, got "
                f"shape {values.shape}"
            )
        v = None if violation is None else check_violation(violation, pending.shape[0])
        ranked = feasibility_rank(values, v)
        i = int(np.argmin(ranked))
        if ranked[i] < self._best_rank:
            self._best_rank = float(ranked[i])
            self.best_f = float(values[i])
            self.best_violation = 0.0 if v is None else float(v[i])
            self.best_x = pending[i].copy()
        self._pending = None
        self.nit += 1
        self.nfev += pending.shape[0]
        self._tell(pending, ranked)

    @abc.abstractmethod
    def _ask(self) -> FloatArray:
        """Return a new, writable ``(N, d)`` batch (clipped to the bounds by the caller)."""

    @abc.abstractmethod
    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        """Update the state with the ranking keys ``f`` (smaller is better).

        Unconstrained, ``f`` is the objective with non-finite values mapped to
        ``+inf``; constrained, it is the feasibility-first key of
        :func:`~imptune.optim.feasibility.feasibility_rank`. Only its order may be
        relied on.
        """

    def _finish(self, message: str) -> None:
        """Mark the optimizer as stopped with the given reason."""
        self._done = True
        self.message = message

    def close(self) -> None:  # noqa: B027 - an optional hook, not an abstract method
        """Release resources (worker threads of the scipy bridges); a no-op by default."""

    # ---------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict[str, Any]:
        """Return a snapshot of the complete state, for checkpointing.

        The snapshot is an opaque, picklable dictionary (a deep copy of the
        optimizer's attributes, random generator state included). Loading it into an
        optimizer of the same class with :meth:`load_state_dict` makes it continue
        bit-identically.

        Raises
        ------
        NotImplementedError
            For optimizers with :attr:`supports_state_dict` false.
        """
        if not self.supports_state_dict:
            raise NotImplementedError(
                f"{type(self).__name__} cannot snapshot its state (it drives a library in a "
                "worker thread); resume it by replaying its evaluation history instead, "
                "see imptune.optim.replay and minimize(resume_from=...)"
            )
        return {"optimizer": self.name, "state": copy.deepcopy(self.__dict__)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a snapshot taken by :meth:`state_dict` (options included).

        Raises
        ------
        ValueError
            If the snapshot comes from another optimizer or other bounds.
        """
        if not self.supports_state_dict:
            self.state_dict()  # raises the explanatory NotImplementedError
        if state.get("optimizer") != self.name:
            raise ValueError(
                f"load_state_dict: snapshot of optimizer {state.get('optimizer')!r} cannot be "
                f"loaded into {self.name!r}"
            )
        inner = state["state"]
        if inner["bounds"] != self.bounds:
            raise ValueError("load_state_dict: the snapshot was taken with different bounds")
        self.__dict__.update(copy.deepcopy(inner))
        if self._pending is not None:  # deepcopy made the pending batch writable again
            self._pending.setflags(write=False)

    # --------------------------------------------------------------------- options
    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """Names of the options accepted by the constructor (besides bounds and seed)."""
        return tuple(cls.default_options())

    @classmethod
    def default_options(cls) -> dict[str, Any]:
        """The options accepted by the constructor and their default values."""
        params = inspect.signature(cls.__init__).parameters.values()
        return {
            p.name: p.default
            for p in params
            if p.kind is inspect.Parameter.KEYWORD_ONLY and p.name != "seed"
        }

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(dim={self.dim}, nit={self.nit}, nfev={self.nfev}, "
            f"best_f={self.best_f!r})"
        )


# ------------------------------------------------------------------------ registry
_REGISTRY: dict[str, type[Optimizer]] = {}

_O = TypeVar("_O", bound=type[Optimizer])


def _canonical(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def register_optimizer(name: str) -> Callable[[_O], _O]:
    """Class decorator registering an :class:`Optimizer` subclass under ``name``.

    Parameters
    ----------
    name : str
        Registry name (case-insensitive; underscores are read as hyphens).

    Raises
    ------
    ValueError
        If the name is empty or already registered.
    TypeError
        If the decorated object is not an :class:`Optimizer` subclass.
    """
    if not isinstance(name, str) or not _canonical(name):
        raise ValueError(f"optimizer name must be a non-empty string, got {name!r}")
    key = _canonical(name)

    def decorator(cls: _O) -> _O:
        if not (isinstance(cls, type) and issubclass(cls, Optimizer)):
            raise TypeError(f"register_optimizer expects an Optimizer subclass, got {cls!r}")
        if key in _REGISTRY:
            raise ValueError(
                f"an optimizer named {key!r} is already registered "
                f"({_REGISTRY[key].__module__}.{_REGISTRY[key].__qualname__}); "
                "choose another name"
            )
        cls.name = key
        _REGISTRY[key] = cls
        return cls

    return decorator


def available_optimizers() -> tuple[str, ...]:
    """Names of the registered optimizers, in registration order."""
    return tuple(_REGISTRY)


def get_optimizer_class(name: str) -> type[Optimizer]:
    """Return the class registered under ``name``.

    Raises
    ------
    ValueError
        If no optimizer has that name; the message lists the known names.
    """
    key = _canonical(name) if isinstance(name, str) else name
    try:
        return _REGISTRY[key]  # type: ignore[index]
    except KeyError:
        raise ValueError(
            f"unknown optimizer {name!r}; known optimizers: {', '.join(_REGISTRY)}"
        ) from None


def make_optimizer(
    name: str,
    bounds: BoundsLike,
    *,
    seed: SeedLike = None,
    options: Mapping[str, Any] | None = None,
) -> Optimizer:
    """Build a registered optimizer by name.

    Parameters
    ----------
    name : str
        Registry name, see :func:`available_optimizers`.
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Seed of the random stream.
    options : mapping, optional
        Keyword options of the optimizer class; see its ``default_options()``.

    Returns
    -------
    Optimizer

    Raises
    ------
    ValueError
        For an unknown name (listing the known ones), an unknown option key (naming it
        and the allowed ones) or an invalid option value.
    """
    cls = get_optimizer_class(name)
    options = dict(options or {})
    allowed = cls.option_names()
    for key in options:
        if key not in allowed:
            raise ValueError(
                f"unknown option {key!r} for optimizer {cls.name!r}; allowed options: "
                f"{', '.join(allowed) if allowed else '(none)'}"
            )
    return cls(bounds, seed=seed, **options)


def _options_equal(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Compare two option mappings, array-like values element-wise."""
    if a.keys() != b.keys():
        return False
    return all(_values_equal(a[key], b[key]) for key in a)


def _values_equal(x: Any, y: Any) -> bool:
    if isinstance(x, np.ndarray | list | tuple) or isinstance(y, np.ndarray | list | tuple):
        try:
            return bool(np.array_equal(np.asarray(x), np.asarray(y)))
        except (TypeError, ValueError):
            return False
    return bool(x == y)
