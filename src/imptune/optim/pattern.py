"""Hooke-Jeeves pattern search (Hooke & Jeeves 1961), with box bounds.

A derivative-free local method, written as a state machine so that it fits the
ask/tell protocol: every batch is a single point, because each trial depends on the
outcome of the previous one.

* *Exploratory move* around a point ``x``: for each variable ``i`` in turn, try
  ``x + h_i e_i``; if it is not strictly better, try ``x - h_i e_i``; keep whichever
  improved (the next variable is explored from the updated point).
* *Pattern move*: after an exploratory move around the base point ``b`` found a
  better point ``x``, ``x`` becomes the new base and the search jumps to
  ``p = x + (x - b_old)``, explores around ``p``, and keeps going in that direction as
  long as the exploration around the pattern point beats the base. When it does not,
  the search returns to an exploratory move around the base.
* When an exploratory move around the base fails, every step is multiplied by
  ``reduction``; the search stops when the steps, as fractions of the variables'
  ranges, are all below ``tol``.

Bounds: trial points are clipped to the box; a trial that clipping maps back onto
the current point is skipped (not evaluated).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import check_real
from .base import (
    BoundsLike,
    FloatArray,
    Optimizer,
    SeedLike,
    check_start_point,
    register_optimizer,
)

__all__ = ["HookeJeeves"]


@register_optimizer("hooke-jeeves")
class HookeJeeves(Optimizer):
    """Hooke-Jeeves pattern search inside a box.

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Unused (the method is deterministic); accepted for interface uniformity.
    x0 : array_like of shape (d,), optional
        Starting point, inside the bounds. Default: the centre of the box.
    step : float, default 0.1
        Initial step of every variable, as a fraction of its range, in ``(0, 1]``.
    reduction : float, default 0.5
        Factor applied to the steps after a failed exploration, in ``(0, 1)``.
    tol : float, default 1e-6
        The search stops when every step, as a fraction of its range, is below
        ``tol`` (``tol > 0``).

    Raises
    ------
    ValueError
        If a parameter is outside its allowed range or ``x0`` is outside the bounds.
    """

    def __init__(
        self,
        bounds: BoundsLike,
        *,
        seed: SeedLike = None,
        x0: ArrayLike | None = None,
        step: float = 0.1,
        reduction: float = 0.5,
        tol: float = 1e-6,
    ) -> None:
        super().__init__(bounds, seed=seed)
        self.x0 = check_start_point(self.bounds, x0)
        self.step = check_real("step (fraction of the range)", step, low=0.0, high=1.0,
                               low_open=True)
        self.reduction = check_real("reduction", reduction, low=0.0, high=1.0,
                                    low_open=True, high_open=True)
        self.tol = check_real("tol", tol, low=0.0, high=1.0, low_open=True)
        self._h = self.step * self.bounds.width
        self._base_x = self.x0.copy()
        self._base_f = np.inf
        # Current exploratory move: kind ("base" or "pattern"), point, value, variable
        # index and sign of the next probe.
        self._kind = "base"
        self._x = self.x0.copy()
        self._fx = np.inf
        self._i = 0
        self._sign = 1.0
        # The next point to evaluate and what it is for ("init", "pattern", "probe").
        self._trial: FloatArray | None = self.x0.copy()
        self._role = "init"

    @property
    def steps(self) -> FloatArray:
        """Current step of every variable, in units of the variable."""
        return self._h.copy()

    def _ask(self) -> FloatArray:
        assert self._trial is not None
        return self._trial[None, :].copy()

    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        x, fx = X[0], float(f[0])
        if self._role == "init":
            self._base_x, self._base_f = x.copy(), fx
            self._begin("base", x, fx)
        elif self._role == "pattern":
            self._begin("pattern", x, fx)
        elif fx < self._fx:  # successful probe: keep it, go to the next variable
            self._x, self._fx = x.copy(), fx
            self._i, self._sign = self._i + 1, 1.0
        else:
            self._next_direction()
        self._schedule()

    def _begin(self, kind: str, x: FloatArray, fx: float) -> None:
        self._kind, self._x, self._fx = kind, x.copy(), fx
        self._i, self._sign = 0, 1.0

    def _next_direction(self) -> None:
        if self._sign > 0:
            self._sign = -1.0
        else:
            self._i, self._sign = self._i + 1, 1.0

    def _schedule(self) -> None:
        """Advance the state machine to the next point worth evaluating."""
        lower, upper, d = self.bounds.lower, self.bounds.upper, self.dim
        while True:
            if self._i < d:
                i = self._i
                trial = self._x.copy()
                trial[i] = min(max(trial[i] + self._sign * self._h[i], lower[i]), upper[i])
                if trial[i] != self._x[i]:
                    self._trial, self._role = trial, "probe"
                    return
                self._next_direction()
                continue
            # The exploratory move is complete.
            if self._fx < self._base_f:  # success: new base, then a pattern move
                old = self._base_x
                self._base_x, self._base_f = self._x.copy(), self._fx
                pattern = np.clip(2.0 * self._base_x - old, lower, upper)
                if not np.array_equal(pattern, self._base_x):
                    self._trial, self._role = pattern, "pattern"
                    return
                self._begin("base", self._base_x, self._base_f)
            elif self._kind == "pattern":  # the pattern move failed: explore the base
                self._begin("base", self._base_x, self._base_f)
            else:  # exploration around the base failed: refine the steps
                self._h = self._h * self.reduction
                if np.max(self._h / self.bounds.width) < self.tol:
                    self._trial = None
                    self._finish(f"all steps below tol={self.tol:g} of the range")
                    return
                self._begin("base", self._base_x, self._base_f)

