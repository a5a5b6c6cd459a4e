"""Feasibility-first ranking of constrained evaluations (Deb's rules), as one scalar key.

A constrained evaluation is a pair ``(f, v)``: the objective ``f`` and the total
normalised constraint violation ``v >= 0`` (``0`` means feasible). Deb's rules
(K. Deb, "An efficient constraint handling method for genetic algorithms",
Comput. Methods Appl. Mech. Eng. 186, 2000) order two candidates so that

1. a feasible one beats an infeasible one,
2. of two infeasible ones, the one with less violation wins,
3. of two feasible ones, the one with the lower objective wins.

That is the lexicographic order of ``(v, f)``. Every optimizer of the family
compares candidates through one scalar, its ranking key; :func:`feasibility_rank`
maps ``(f, v)`` to a scalar whose order *is* Deb's order, so our own optimizers
(Bees, PSO, random search, Hooke-Jeeves) and the library ones whose comparison we
cannot change (scipy's DE and Nelder-Mead, pycma) all rank by Deb's rules. This is
an encoding of the order, not a penalty: no weight trades objective for violation.

The key is

* ``f`` for a feasible candidate (``v == 0``), unchanged, so an unconstrained run is
  bit-identical with or without this module;
* ``INFEASIBLE_FLOOR * (1 + log1p(v))`` for an infeasible one (``v > 0``);
* ``+inf`` (ranks worst, as every optimizer already treats it) when ``f`` is not
  finite, or is feasible but not below ``INFEASIBLE_FLOOR``.

Why it is order-preserving: every feasible key is a finite ``f < INFEASIBLE_FLOOR``
and every infeasible key is ``>= INFEASIBLE_FLOOR``, so rule 1 holds; ``log1p`` is
increasing, so rule 2 holds; feasible keys are the objective itself, so rule 3
holds. The only loss is floating-point resolution among infeasible candidates:
two violations closer than about ``1e-16 * (1 + log1p(v))`` may tie. Infeasible
keys stay below ``INFEASIBLE_FLOOR * (2 + log(float max)) < 1e103`` (an infinite
violation included), so libraries that do arithmetic on values never overflow
(:class:`~imptune.optim.base.NonFinitePenalty` doubles the worst one; scipy's DE
squares them in its ``std`` test). Objective values of ``1e100`` or more are far
outside any physical range; a feasible one is treated as non-finite. Those
libraries use values arithmetically only in stopping tests (Nelder-Mead's
``fatol``, CMA-ES's ``tolfun``), which an infeasible simplex or population simply
never passes.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "INFEASIBLE_FLOOR",
    "Evaluated",
    "deb_better",
    "feasibility_rank",
    "running_best",
]

FloatArray = NDArray[np.float64]

INFEASIBLE_FLOOR = 1e100
"""Smallest ranking key of an infeasible candidate; feasible objectives must lie below."""

_LOG_FLOAT_MAX = math.log(np.finfo(float).max)  # log1p of any finite violation is below


class Evaluated(NamedTuple):
    """What a constrained batch evaluator returns: objectives and violations.

    Attributes
    ----------
    f : array_like, shape (N,)
        Objective values (``nan``/``inf`` allowed; they rank worst).
    violation : array_like, shape (N,)
        Total normalised constraint violation of each point, ``>= 0`` (``0``:
        feasible). ``nan`` is read as ``+inf`` (a limit that cannot be checked is not
        met).
    """

    f: ArrayLike
    violation: ArrayLike


def check_violation(violation: ArrayLike, n: int) -> FloatArray:
    """Return ``violation`` as a float array of shape ``(n,)``, ``nan`` read as ``+inf``.

    Raises
    ------
    ValueError
        On a wrong shape or a negative value.
    """
    v = np.asarray(violation, dtype=float).reshape(-1)
    if v.shape != (n,):
        raise ValueError(
            f"violation must have shape ({n},) to match the batch, got {v.size} values"
        )
    v = np.where(np.isnan(v), np.inf, v)
    if np.any(v < 0):
        raise ValueError(f"violation must be >= 0 (0 means feasible), got {v[v < 0][0]!r}")
    return v


def feasibility_rank(f: ArrayLike, violation: ArrayLike | None = None) -> FloatArray:
    """The ranking key of evaluations under Deb's rules (see the module docstring).

    Parameters
    ----------
    f : array_like, shape (N,)
        Objective values.
    violation : array_like, shape (N,), optional
        Total normalised violations (``>= 0``). ``None``: unconstrained, the key is
        ``f`` with non-finite values mapped to ``+inf``.

    Returns
    -------
    ndarray, shape (N,)
        Smaller is better; ``+inf`` ranks worst.
    """
    values = np.asarray(f, dtype=float).reshape(-1)
    finite = np.isfinite(values)
    if violation is None:
        return np.where(finite, values, np.inf)
    v = check_violation(violation, values.size)
    feasible = v == 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        spread = np.where(np.isfinite(v), np.log1p(v), _LOG_FLOAT_MAX + 1.0)
    infeasible_key = INFEASIBLE_FLOOR * (1.0 + spread)
    key = np.where(feasible, values, infeasible_key)
    usable = finite & (~feasible | (values < INFEASIBLE_FLOOR))
    return np.where(usable, key, np.inf)


def deb_better(f_a: float, v_a: float, f_b: float, v_b: float) -> bool:
    """Whether ``(f_a, v_a)`` beats ``(f_b, v_b)`` under Deb's rules (strictly).

    The plain statement of the rules, kept beside the scalar key so tests can check
    that the key orders every pair the same way.
    """
    if not math.isfinite(f_a):
        return False
    if not math.isfinite(f_b):
        return True
    feasible_a, feasible_b = v_a == 0.0, v_b == 0.0
    if feasible_a != feasible_b:
        return feasible_a
    if feasible_a:
        return f_a < f_b
    return v_a < v_b


def running_best(rank: ArrayLike) -> NDArray[np.int64]:
    """Index of the best evaluation so far after each one (``-1`` before any finite key).

    Ties keep the earlier evaluation, as :meth:`Optimizer.tell` does.
    """
    r = np.asarray(rank, dtype=float)
    if r.size == 0:
        return np.empty(0, dtype=np.int64)
    previous = np.concatenate(([np.inf], np.minimum.accumulate(r)[:-1]))
    improved = r < previous
    return np.maximum.accumulate(np.where(improved, np.arange(r.size), -1))
