"""Particle swarm optimisation (global-best topology, inertia weight).

The standard inertia-weight PSO (Shi & Eberhart 1998) with the parameter set of
Clerc & Kennedy (2002): inertia ``w = 0.7298`` and acceleration coefficients
``c1 = c2 = 1.49618``, the inertia-weight form of the constriction coefficient
``chi = 0.7298`` with ``phi = 4.1``. Every particle is attracted by its personal best
and by the best point of the whole swarm (gbest topology). Velocity update, per
dimension, with fresh uniform ``r1, r2`` in ``[0, 1)``::

    v <- w v + c1 r1 (pbest - x) + c2 r2 (gbest - x)
    x <- x + v

Velocities are clamped to ``vmax`` times each variable's range. A particle leaving
the box is put back on the boundary and the offending velocity component is set to
zero ("absorbing walls"). Initial positions are uniform in the box and initial
velocities are half the difference between a second uniform point and the
position (as in SPSO 2007). One batch is the whole swarm.
"""

from __future__ import annotations

import numpy as np

from ._validation import check_int, check_real
from .base import BoundsLike, FloatArray, Optimizer, SeedLike, register_optimizer

__all__ = ["ParticleSwarm"]


@register_optimizer("pso")
class ParticleSwarm(Optimizer):
    """Inertia-weight particle swarm optimisation with a global-best topology.

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Seed of the random stream.
    swarm_size : int, default 20
        Number of particles, ``>= 2``; also the batch size.
    w : float, default 0.7298
        Inertia weight, in ``[0, 1)``.
    c1 : float, default 1.49618
        Cognitive (personal best) acceleration coefficient, ``>= 0``.
    c2 : float, default 1.49618
        Social (global best) acceleration coefficient, ``>= 0``.
    vmax : float or None, default 0.5
        Velocity clamp as a fraction of each variable's range, in ``(0, 1]``;
        ``None`` disables clamping (the walls still bound the positions).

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
        swarm_size: int = 20,
        w: float = 0.7298,
        c1: float = 1.49618,
        c2: float = 1.49618,
        vmax: float | None = 0.5,
    ) -> None:
        super().__init__(bounds, seed=seed)
        self.swarm_size = check_int("swarm_size", swarm_size, minimum=2)
        self.w = check_real("w (inertia weight)", w, low=0.0, high=1.0, high_open=True)
        self.c1 = check_real("c1", c1, low=0.0)
        self.c2 = check_real("c2", c2, low=0.0)
        self.vmax = (
            None
            if vmax is None
            else check_real("vmax (fraction of the range)", vmax, low=0.0, high=1.0,
                            low_open=True)
        )
        self._x: FloatArray | None = None
        self._v: FloatArray | None = None
        self._pbest_x: FloatArray | None = None
        self._pbest_f: FloatArray | None = None

    def _ask(self) -> FloatArray:
        lower, width = self.bounds.lower, self.bounds.width
        shape = (self.swarm_size, self.dim)
        if self._x is None:
            x = lower + self.rng.random(shape) * width
            self._v = 0.5 * (lower + self.rng.random(shape) * width - x)
            self._x = x
            return x.copy()
        assert self._v is not None and self._pbest_x is not None and self._pbest_f is not None
        x = self._x
        gbest = self._pbest_x[int(np.argmin(self._pbest_f))]
        r1 = self.rng.random(shape)
        r2 = self.rng.random(shape)
        v = self.w * self._v + self.c1 * r1 * (self._pbest_x - x) + self.c2 * r2 * (gbest - x)
        if self.vmax is not None:
            vlim = self.vmax * width
            np.clip(v, -vlim, vlim, out=v)
        x = x + v
        outside = (x < lower) | (x > self.bounds.upper)
        if outside.any():
            np.clip(x, lower, self.bounds.upper, out=x)
            v[outside] = 0.0
        self._x, self._v = x, v
        return x.copy()

    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        if self._pbest_f is None:
            self._pbest_x = X.copy()
            self._pbest_f = f.copy()
            return
        assert self._pbest_x is not None
        better = f < self._pbest_f
        self._pbest_x[better] = X[better]
        self._pbest_f[better] = f[better]
