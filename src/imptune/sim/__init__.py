"""Closed-loop simulation: plan, compiled kernel, NumPy reference, results."""

from imptune.sim.plan import Prepared, prepare
from imptune.sim.result import SimulationResult
from imptune.sim.rollout import evaluate, simulate

__all__ = ["Prepared", "SimulationResult", "evaluate", "prepare", "simulate"]
