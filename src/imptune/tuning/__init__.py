"""Tuning the gains of a scenario: evaluators (local, Dask) and the run loop."""

from imptune.tuning.evaluators import DaskEvaluator, LocalEvaluator, make_evaluator
from imptune.tuning.folder import load_checkpoint, load_history
from imptune.tuning.run import TuningResult, TuningSettings, tune

__all__ = [
    "DaskEvaluator",
    "LocalEvaluator",
    "TuningResult",
    "TuningSettings",
    "load_checkpoint",
    "load_history",
    "make_evaluator",
    "tune",
]
