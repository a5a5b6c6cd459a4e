"""CMA-ES through the ``cma`` package, with IPOP restarts.

The optimizer wraps :class:`cma.CMAEvolutionStrategy` and its own ask/tell
interface. A batch is one CMA-ES generation.

* The search runs in the unit cube (``x = p_min + u * (p_max - p_min)``), so
  ``sigma0`` is a fraction of every variable's range and badly scaled boxes need no
  tuning; cma's ``BoundTransform`` keeps every sample in ``[0, 1]``.
* Randomness: cma samples through its ``randn`` option, which is set to the
  optimizer's own :class:`numpy.random.Generator` (cma's ``seed`` option is set to
  ``nan`` so that cma never touches numpy's global random state). This is what makes
  runs reproducible and checkpoints (which contain the generator) resumable.
  Mirrored sampling is disabled (``CMA_mirrors=0``) because cma draws its stochastic
  rounding from the global generator; it only matters for populations below 6.
* Non-finite values are replaced by a finite penalty
  (:class:`~imptune.optim.base.NonFinitePenalty`) before being told to cma.
* When cma's own termination criteria fire (``tolx``, ``tolfun``, ...), the strategy
  is restarted from a new uniform random point with the population multiplied by
  ``incpopsize`` (IPOP-CMA-ES, Auger & Hansen 2005), up to ``restarts`` times; then
  the optimizer is done.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # cma imports scipy.stats and matplotlib: about 0.9 s, only when used
    import cma

from ._validation import check_int, check_real
from .base import (
    BoundsLike,
    FloatArray,
    NonFinitePenalty,
    Optimizer,
    SeedLike,
    check_start_point,
    register_optimizer,
)

__all__ = ["CMAES"]

_MANAGED_OPTIONS = ("bounds", "seed", "randn", "popsize", "verbose", "verb_log", "verb_disp")


class _GeneratorRandn:
    """cma's ``randn(*shape)`` drawing from a numpy Generator (picklable)."""

    __slots__ = ("rng",)

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, *shape: int) -> FloatArray:
        return self.rng.standard_normal(shape)

    def __getstate__(self) -> tuple[np.random.Generator]:
        return (self.rng,)

    def __setstate__(self, state: tuple[np.random.Generator]) -> None:
        (self.rng,) = state


@register_optimizer("cmaes")
class CMAES(Optimizer):
    """CMA-ES (``cma.CMAEvolutionStrategy``) with bounds and IPOP restarts.

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Seed of the random stream (also drives cma's sampling).
    x0 : array_like of shape (d,), optional
        Initial mean, inside the bounds. Default: a uniform random point of the box.
        Restarts always start from a uniform random point.
    sigma0 : float, default 0.25
        Initial step size as a fraction of each variable's range, in ``(0, 1]``.
    popsize : int, optional
        Population (batch) size of the first run, ``>= 2``. Default: cma's
        ``4 + floor(3 ln d)``.
    restarts : int, default 9
        Maximum number of IPOP restarts, ``>= 0`` (as ``cma.fmin``'s usual advice for
        multimodal functions); ``0`` stops at the first convergence.
    incpopsize : float, default 2
        Population multiplier applied at each restart, ``>= 1``.
    cma_options : mapping, optional
        Further :class:`cma.CMAOptions` (e.g. ``{"tolfun": 1e-9}``). The options
        managed by this wrapper (bounds, seed, randn, popsize, verbosity) are rejected.

    Raises
    ------
    ValueError
        If a parameter is outside its allowed range.

    Notes
    -----
    cma does not search in 1-D (its bound handling fails on the first tell for
    about half the seeds), so a 1-D box is searched in 2-D with a second,
    dummy coordinate that the objective never sees.
    """

    def __init__(
        self,
        bounds: BoundsLike,
        *,
        seed: SeedLike = None,
        x0: ArrayLike | None = None,
        sigma0: float = 0.25,
        popsize: int | None = None,
        restarts: int = 9,
        incpopsize: float = 2,
        cma_options: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(bounds, seed=seed)
        self.x0 = None if x0 is None else check_start_point(self.bounds, x0)
        self.sigma0 = check_real("sigma0 (fraction of the range)", sigma0, low=0.0, high=1.0,
                                 low_open=True)
        self.popsize = None if popsize is None else check_int("popsize", popsize, minimum=2)
        self.restarts = check_int("restarts", restarts, minimum=0)
        self.incpopsize = check_real("incpopsize", incpopsize, low=1.0)
        extra = dict(cma_options or {})
        for key in extra:
            if key in _MANAGED_OPTIONS:
                raise ValueError(
                    f"cma_options: {key!r} is managed by the wrapper; allowed are the other "
                    f"cma.CMAOptions (not {', '.join(_MANAGED_OPTIONS)})"
                )
        self.cma_options = extra
        self.restarts_done = 0
        self._penalty = NonFinitePenalty()
        u0 = self.rng.random(self.dim) if self.x0 is None else self.bounds.to_unit(self.x0)
        u0 = self._padded(u0)
        self._es = self._new_strategy(u0, self.popsize)
        self._first_popsize = int(self._es.popsize)
        self._solutions: list[FloatArray] | None = None

    @property
    def strategy(self) -> cma.CMAEvolutionStrategy:
        """The current ``cma.CMAEvolutionStrategy`` (in unit-cube coordinates)."""
        return self._es

    def _padded(self, u: FloatArray) -> FloatArray:
        """``u`` with the dummy coordinate of a 1-D search (see Notes)."""
        return np.append(u, 0.5) if self.dim == 1 else u

    def _new_strategy(self, u0: FloatArray, popsize: int | None) -> cma.CMAEvolutionStrategy:
        opts: dict[str, Any] = {
            "bounds": [0.0, 1.0],
            "seed": np.nan,
            "randn": _GeneratorRandn(self.rng),
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
            "maxiter": np.inf,
            "maxfevals": np.inf,
            "CMA_mirrors": 0,
        }
        opts.update(self.cma_options)
        if popsize is not None:
            opts["popsize"] = popsize
        import cma

        return cma.CMAEvolutionStrategy(np.asarray(u0, dtype=float), self.sigma0, opts)

    def _ask(self) -> FloatArray:
        self._solutions = self._es.ask()
        u = np.asarray(self._solutions)[:, : self.dim]
        return self.bounds.lower + u * self.bounds.width

    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        self._es.tell(self._solutions, self._penalty(f))
        self._solutions = None
        stop = self._es.stop()
        if not stop:
            return
        if self.restarts_done >= self.restarts:
            reasons = ", ".join(str(k) for k in stop)
            self._finish(f"cma stopped ({reasons}) after {self.restarts_done} restarts")
            return
        self.restarts_done += 1
        popsize = round(self._first_popsize * self.incpopsize**self.restarts_done)
        self._es = self._new_strategy(self._padded(self.rng.random(self.dim)), popsize)
