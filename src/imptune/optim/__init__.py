"""Black-box optimizers over box bounds, behind one ask/tell interface.

Quick start::

    from imptune.optim import minimize

    result = minimize(lambda x: float((x**2).sum()), [(-5, 5)] * 3, "bees", seed=1,
                      max_evals=2000)
    result.x, result.fun, result.history.best_per_iteration

Registered optimizers (see :func:`available_optimizers`): ``"bees"`` (the Bees
Algorithm, :class:`BeesAlgorithm`), ``"random"``, ``"pso"``, ``"de"`` (scipy),
``"cmaes"`` (cma), ``"nelder-mead"`` (scipy), ``"hooke-jeeves"`` and ``"tpe"``
(Bayesian optimisation with Optuna's TPE sampler, optional extra ``imptune[bayes]``).
"""

from .base import (
    Bounds,
    BoundsLike,
    NonFinitePenalty,
    Optimizer,
    SeedLike,
    as_bounds,
    as_generator,
    available_optimizers,
    get_optimizer_class,
    make_optimizer,
    register_optimizer,
)
from .bees import BeesAlgorithm, BeesSites
from .cmaes import CMAES
from .feasibility import INFEASIBLE_FLOOR, Evaluated, deb_better, feasibility_rank
from .minimize import DEFAULT_MAX_ITER, minimize, replay, restore_optimizer
from .pattern import HookeJeeves
from .random_search import RandomSearch
from .result import Checkpoint, History, IterationState, OptimizeResult
from .scipy_bridge import DifferentialEvolution, NelderMead
from .swarm import ParticleSwarm
from .tpe import OptunaTPE

__all__ = [
    "CMAES",
    "DEFAULT_MAX_ITER",
    "INFEASIBLE_FLOOR",
    "BeesAlgorithm",
    "BeesSites",
    "Bounds",
    "BoundsLike",
    "Checkpoint",
    "DifferentialEvolution",
    "Evaluated",
    "History",
    "HookeJeeves",
    "IterationState",
    "NelderMead",
    "NonFinitePenalty",
    "OptimizeResult",
    "Optimizer",
    "OptunaTPE",
    "ParticleSwarm",
    "RandomSearch",
    "SeedLike",
    "as_bounds",
    "as_generator",
    "available_optimizers",
    "deb_better",
    "feasibility_rank",
    "get_optimizer_class",
    "make_optimizer",
    "minimize",
    "register_optimizer",
    "replay",
    "restore_optimizer",
]
