"""Closed-loop simulation: plan, compiled kernel, NumPy reference, results."""

from imptune.sim.plan import Prepared, prepare, prepare_world
from imptune.sim.result import SimulationResult
from imptune.sim.rollout import evaluate, evaluate_worlds, simulate

__all__ = [
    "Prepared",
    "SimulationResult",
    "evaluate",
    "evaluate_worlds",
    "prepare",
    "prepare_world",
    "simulate",
]
