"""Tuning the gains of a scenario: evaluators (local, Dask) and the run loop."""

from imptune.tuning.evaluators import DaskEvaluator, LocalEvaluator, make_evaluator
from imptune.tuning.run import TuningResult, TuningSettings, tune

__all__ = [
    "DaskEvaluator",
    "LocalEvaluator",
    "TuningResult",
    "TuningSettings",
    "make_evaluator",
    "tune",
]
