"""Bayesian optimisation: Optuna's TPE sampler behind the ask/tell interface.

Optuna is an optional dependency (``pip install "imptune[bayes]"``); the optimizer
is always registered, so a scenario naming it validates, and building it without
Optuna raises a :class:`ValueError` that says how to install it.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ._validation import check_bool, check_int
from .base import BoundsLike, FloatArray, NonFinitePenalty, Optimizer, SeedLike, register_optimizer

__all__ = ["OptunaTPE"]

INSTALL_HINT = 'the "tpe" optimizer needs Optuna: pip install "imptune[bayes]" (or optuna)'


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:
        raise ValueError(INSTALL_HINT) from None
    # one line per trial at INFO would flood a tuning run's output
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


@register_optimizer("tpe")
class OptunaTPE(Optimizer):
    """Tree-structured Parzen estimator (Optuna's ``TPESampler``) through ``study.ask/tell``.

    Each batch is ``batch_size`` trials asked together; with ``batch_size > 1`` the
    sampler's constant liar keeps the points of one batch apart. The values Optuna
    sees are the ranking keys of :meth:`Optimizer.tell` (so a constrained problem is
    ranked by Deb's rules, see :mod:`imptune.optim.feasibility`), with non-finite
    values replaced by a finite penalty
    (:class:`~imptune.optim.base.NonFinitePenalty`). TPE ranks trials into a good
    and a bad group by their values, so only the order of the keys matters.

    Resume is by replay (:attr:`supports_state_dict` is false): the sampler is
    seeded from ``seed``, so the same seed and the same told values give the same
    points.

    Parameters
    ----------
    bounds : BoundsLike
        The search box.
    seed : SeedLike
        Seed of the random stream; the sampler's integer seed is drawn from it.
    batch_size : int, default 1
        Trials per batch, ``>= 1``.
    n_startup_trials : int, default 10
        Random trials before TPE takes over, ``>= 1``.
    multivariate : bool, default True
        Model the joint density of the variables (Optuna's multivariate TPE), not
        each variable on its own.

    Raises
    ------
    ValueError
        If Optuna is not installed, or a parameter is outside its allowed range.
    """

    supports_state_dict = False

    def __init__(
        self,
        bounds: BoundsLike,
        *,
        seed: SeedLike = None,
        batch_size: int = 1,
        n_startup_trials: int = 10,
        multivariate: bool = True,
    ) -> None:
        super().__init__(bounds, seed=seed)
        self.batch_size = check_int("batch_size", batch_size, minimum=1)
        self.n_startup_trials = check_int("n_startup_trials", n_startup_trials, minimum=1)
        self.multivariate = check_bool("multivariate", multivariate)
        optuna = _optuna()
        with warnings.catch_warnings():  # multivariate and constant_liar are "experimental"
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            sampler = optuna.samplers.TPESampler(
                seed=int(self.rng.integers(2**31 - 1)),
                n_startup_trials=self.n_startup_trials,
                multivariate=self.multivariate,
                constant_liar=self.batch_size > 1,
            )
        self._study = optuna.create_study(direction="minimize", sampler=sampler)
        self._space = {
            f"x{j}": optuna.distributions.FloatDistribution(float(lo), float(hi))
            for j, (lo, hi) in enumerate(zip(self.bounds.lower, self.bounds.upper, strict=True))
        }
        self._trials: list[Any] = []
        self._penalty = NonFinitePenalty()

    def _ask(self) -> FloatArray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", category=UserWarning)  # experimental features
            self._trials = [self._study.ask(self._space) for _ in range(self.batch_size)]
        return np.array([[t.params[f"x{j}"] for j in range(self.dim)] for t in self._trials])

    def _tell(self, X: FloatArray, f: FloatArray) -> None:
        for trial, value in zip(self._trials, self._penalty(f), strict=True):
            self._study.tell(trial, float(value))
        self._trials = []

    def __getstate__(self) -> dict[str, Any]:
        raise TypeError(
            "OptunaTPE holds an Optuna study and is not pickled; checkpoint the evaluation "
            "history and resume by replay instead (imptune.optim.replay, "
            "minimize(resume_from=...))"
        )
