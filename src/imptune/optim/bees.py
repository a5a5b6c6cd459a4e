"""The standard Bees Algorithm as an ask/tell optimizer.

This is the Bees Algorithm of Pham et al. (2006), with the neighbourhood shrinking
and site abandonment procedures of Pham & Castellani (2009):

1. ``n`` scout bees are placed at random in the box and evaluated. By default the
   initial scouts form a Latin hypercube sample (each variable's range is cut into
   ``n`` equal strata, each stratum holds one scout, placed uniformly within it);
   ``init="uniform"`` gives the classic independent uniform placement. The Latin
   hypercube costs nothing extra and measurably helps at equal budget (see
   ``docs/optimizers.md``).
2. The ``m`` best points become *selected sites*; the best ``e`` of them are *elite*.
3. Each iteration recruits ``nep`` foragers on every elite site and ``nsp`` on every
   other selected site, sampled uniformly in the site's patch (clipped to the
   bounds), and sends ``n - m`` new scouts to random points of the whole box.
4. A site moves to its best forager if that forager is strictly better; otherwise
   it keeps its centre, its patch shrinks (neighbourhood shrinking) and its
   stagnation counter grows. After ``stlim`` consecutive iterations without
   improvement a site is abandoned (site abandonment).
5. The ``m`` sites of the next iteration are the best of the updated sites and the
   new scouts, abandoned sites ranking last.

Patch size: ``ngh`` is a *fraction of each variable's range*. A site's patch is the
box of half-width ``ngh * (p_max - p_min)`` around the site, per dimension, so
``ngh = 0.1`` is a patch a fifth of the search range wide. Shrinking multiplies a
site's ``ngh`` by ``shrink_factor``; an improving site keeps its (possibly shrunk)
patch; a new site starts from the initial ``ngh``.

Abandonment: an abandoned site ranks below every other candidate in step 5, so it
is replaced by one of the scouts of the same iteration. If more sites are abandoned
at once than there are scouts (``n - m``), the surplus keep their slot for one more
iteration, during which their foragers are spread uniformly over the whole box
instead of the patch, and the best of them founds a new site (fresh patch, counter
reset) whatever its value. The best point ever found is never lost: the optimizer
reports the best of all evaluations, not only of the current sites.

Evaluation count: the first batch has ``n`` points; every further batch has exactly
``n - m + e * nep + (m - e) * nsp`` (32 with the defaults). The batch is ordered
elite foragers first (site by site, best site first), then the other foragers, then
the scouts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import check_bool, check_int, check_real
from .base import BoundsLike, FloatArray, Optimizer, SeedLike, register_optimizer

__all__ = ["BeesAlgorithm", "BeesSites"]


@dataclass(frozen=True)
class BeesSites:
    """A copy of the current selected sites, best first.

    Attributes
    ----------
    x : ndarray, shape (m, d)
        Site centres.
    f : ndarray, shape (m,)
        Their objective values (non-finite values read as ``inf``).
    ngh : ndarray, shape (m,)
        Current patch size of each site, as a fraction of each variable's range.
    stagnation : ndarray, shape (m,)
        Consecutive iterations without improvement.
    abandoned : ndarray, shape (m,)
        Sites abandoned with no scout left to replace them: their foragers scout the
        whole box at the next iteration.
    """

    x: FloatArray
    f: FloatArray
    ngh: FloatArray
    stagnation: np.ndarray
    abandoned: np.ndarray


@register_optimizer("bees")
class BeesAlgorithm(Optimizer):
    """The standard Bees Algorithm (Pham et al. 2006; Pham & Castellani 2009).

    Parameters
    ----------
    bounds : BoundsLike
        The search box ``p_min <= x <= p_max``.
    seed : SeedLike
        Seed of the random stream.
    n : int, default 10
        Number of scout bees; the first batch has ``n`` points. ``n >= m``.
    m : int, default 7
        Number of selected sites, ``1 <= m <= n``.
    e : int, default 4
        Number of elite sites among them, ``1 <= e <= m``.
    nep : int, default 5
        Foragers recruited on each elite site, ``>= 1``.
    nsp : int, default 3
        Foragers recruited on each other selected site, ``>= 1``.
    ngh : float, default 0.1
        Initial patch size as a fraction of each variable's range, in ``(0, 1]``:
        the patch half-width is ``ngh * (p_max - p_min)``.
    shrinking : bool, default True
        Enable neighbourhood shrinking.
    shrink_factor : float, default 0.8
        Factor in ``(0, 1]`` applied to a site's ``ngh`` after an iteration in which
        none of its foragers improved on it (0.8 as in Pham & Castellani 2009).
    abandonment : bool, default True
        Enable site abandonment.
    stlim : int, default 10
        Stagnation limit ``>= 1``: a site is abandoned after ``stlim`` consecutive
        iterations without improvement. With the default shrinking the patch is then
        ``0.8**10 ~ 0.11`` of its initial size.
    init : {"lhs", "uniform"}, default "lhs"
        Placement of the ``n`` initial scouts: a Latin hypercube sample, or
        independent uniform points. Later scouts are always independent uniform.

    Raises
    ------
    ValueError
        If a parameter is outside its allowed range.

    Notes
    -----
    The defaults are the parameters of Table 3 of the reference paper. See the module
    docstring for the precise semantics of shrinking and abandonment.
    """

    def __init__(
        self,
        bounds: BoundsLike,
        *,
        seed: SeedLike = None,
        n: int = 10,
        m: int = 7,
        e: int = 4,
        nep: int = 5,
        nsp: int = 3,
        ngh: float = 0.1,
        shrinking: bool = True,
        shrink_factor: float = 0.8,
        abandonment: bool = True,
        stlim: int = 10,
        init: str = "lhs",
    ) -> None:
        super().__init__(bounds, seed=seed)
        self.n = check_int("n (number of scouts)", n, minimum=1)
        self.m = check_int(f"m (selected sites, at most n={self.n})", m, minimum=1,
                           maximum=self.n)
        self.e = check_int(f"e (elite sites, at most m={self.m})", e, minimum=1, maximum=self.m)
        self.nep = check_int("nep (foragers per elite site)", nep, minimum=1)
        self.nsp = check_int("nsp (foragers per other selected site)", nsp, minimum=1)
        self.ngh = check_real("ngh (patch size as a fraction of the range)", ngh,
                              low=0.0, high=1.0, low_open=True)
        self.shrinking = check_bool("shrinking", shrinking)
        self.shrink_factor = check_real("shrink_factor", shrink_factor, low=0.0, high=1.0,
                                        low_open=True)
        self.abandonment = check_bool("abandonment", abandonment)
        self.stlim = check_int("stlim (stagnation limit)", stlim, minimum=1)
        if init not in ("lhs", "uniform"):
            raise ValueError(f"init must be 'lhs' or 'uniform', got {init!r}")
        self.init = init

        m, e = self.m, self.e
        self._n_elite_rows = e * self.nep
        self._n_forager_rows = self._n_elite_rows + (m - e) * self.nsp
        # Row r of a batch belongs to site _row_site[r]; index m stands for "whole box"
        # (the scouts).
        counts = np.array([self.nep] * e + [self.nsp] * (m - e) + [self.n - m])
        self._row_site = np.repeat(np.arange(m + 1), counts)
        self._elite_offsets = np.arange(e) * self.nep
        self._other_offsets = self._n_elite_rows + np.arange(m - e) * self.nsp
        # Per-site sampling boxes, the last row being the whole search box.
        self._centres = np.empty((m + 1, self.dim))
        self._halves = np.empty((m + 1, self.dim))
        self._centres[m] = self.bounds.centre
        self._halves[m] = 0.5 * self.bounds.width
        # Site state (None until the first population has been told).
        self._x: FloatArray | None = None
        self._f = np.empty(0)
        self._ngh = np.empty(0)
        self._stag = np.empty(0, dtype=np.int64)
        self._abandoned = np.empty(0, dtype=bool)

    # ------------------------------------------------------------------ counts
    @property
    def initial_evaluations(self) -> int:
        """Size of the first batch, ``n``."""
        return self.n

    @property
    def evaluations_per_iteration(self) -> int:
        """Size of every later batch, ``n - m + e*nep + (m - e)*nsp``."""
        return self._n_forager_rows + self.n - self.m

    @property
    def sites(self) -> BeesSites | None:
        """A copy of the current sites, best first (``None`` before the first tell)."""
        if self._x is None:
            return None
        return BeesSites(
            x=self._x.copy(),
            f=self._f.copy(),
            ngh=self._ngh.copy(),
            stagnation=self._stag.copy(),
            abandoned=self._abandoned.copy(),
        )

    # ---------------------------------------------------------------- protocol
    def _ask(self) -> FloatArray:
        if self._x is None:
            return self.bounds.lower + self._initial_sample() * self.bounds.width
        m = self.m
        centres, halves = self._centres, self._halves
        centres[:m] = self._x
        np.multiply(self._ngh[:, None], self.bounds.width, out=halves[:m])
        if self._abandoned.any():  # re-seeded slots scout the whole box
            centres[:m][self._abandoned] = centres[m]
            halves[:m][self._abandoned] = halves[m]
        rows = self._row_site
        X = self.rng.uniform(-1.0, 1.0, size=(rows.size, self.dim))
        X *= halves.take(rows, axis=0)
        X += centres.take(rows, axis=0)
        return X

    def _initial_sample(self) -> FloatArray:
        """The initial scouts in the unit cube, shape ``(n, d)``."""
        n, d = self.n, self.dim
        if self.init == "uniform":
            return self.rng.random((n, d))
        strata = self.rng.permuted(np.tile(np.arange(n), (d, 1)), axis=1).T
        return (strata + self.rng.random((n, d))) / n

    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        m, n = self.m, self.n
        if self._x is None:  # the first population: the m best scouts become sites
            order = np.argsort(f, kind="stable")[:m]
            self._x = X.take(order, axis=0)
            self._f = f.take(order)
            self._ngh = np.full(m, self.ngh)
            self._stag = np.zeros(m, dtype=np.int64)
            self._abandoned = np.zeros(m, dtype=bool)
            return

        # Best forager of every site; a site moves there only if strictly better
        # (or unconditionally if it was re-seeded by scouting).
        n_elite, n_forager = self._n_elite_rows, self._n_forager_rows
        best_rows = np.concatenate((
            f[:n_elite].reshape(self.e, self.nep).argmin(axis=1) + self._elite_offsets,
            f[n_elite:n_forager].reshape(m - self.e, self.nsp).argmin(axis=1)
            + self._other_offsets,
        ))
        forager_f = f.take(best_rows)
        reseeded = self._abandoned
        moved = forager_f < self._f
        any_reseeded = bool(reseeded.any())
        if any_reseeded:
            moved |= reseeded
        stayed = ~moved

        # Candidates for the next sites: the m updated sites, then the n - m scouts.
        cand_x = np.empty((n, self.dim))
        cand_x[:m] = self._x
        np.copyto(cand_x[:m], X.take(best_rows, axis=0), where=moved[:, None])
        cand_x[m:] = X[n_forager:]
        cand_f = np.empty(n)
        cand_f[:m] = self._f
        np.copyto(cand_f[:m], forager_f, where=moved)
        cand_f[m:] = f[n_forager:]
        cand_ngh = np.full(n, self.ngh)
        cand_ngh[:m] = self._ngh
        if self.shrinking:
            cand_ngh[:m][stayed] *= self.shrink_factor
        if any_reseeded:
            cand_ngh[:m][reseeded] = self.ngh
        cand_stag = np.zeros(n, dtype=np.int64)
        cand_stag[:m] = self._stag
        cand_stag[:m] += 1
        cand_stag[:m][moved] = 0
        cand_abandoned = np.zeros(n, dtype=bool)
        if self.abandonment:
            np.greater_equal(cand_stag[:m], self.stlim, out=cand_abandoned[:m])

        # Next sites: the m best candidates, abandoned sites ranking last.
        if cand_abandoned.any():
            order = np.lexsort((cand_f, cand_abandoned))[:m]
        else:
            order = np.argsort(cand_f, kind="stable")[:m]
        self._x = cand_x.take(order, axis=0)
        self._f = cand_f.take(order)
        self._ngh = cand_ngh.take(order)
        self._stag = cand_stag.take(order)
        self._abandoned = cand_abandoned.take(order)
