"""imptune: impedance-controlled robots pushing on surfaces, simulated and tuned.

Public API
----------
Robots      : :func:`paper_robot`, :func:`robot_preset`, :class:`RobotModel`
Scenarios   : :func:`load_scenario`, :func:`paper_scenario`, :func:`with_values`
Simulation  : :func:`simulate`, :func:`evaluate`, :class:`SimulationResult`
Tuning      : :func:`minimize` (any registered optimizer), :func:`available_optimizers`,
              :func:`tune` (a scenario's gains, with checkpoints and Dask)
"""

import imptune.numba_setup  # noqa: F401  (first: where kernels are cached)
from imptune.optim import available_optimizers, make_optimizer, minimize
from imptune.robot import RobotModel, inverse_kinematics, paper_robot, reachability, robot_preset
from imptune.scenario import (
    Scenario,
    ScenarioError,
    bundled_scenario,
    load_scenario,
    paper_scenario,
    save_scenario,
    with_values,
)
from imptune.sim import SimulationResult, evaluate, simulate
from imptune.tuning import TuningSettings, tune

__version__ = "0.1.0"

__all__ = [
    "RobotModel",
    "Scenario",
    "ScenarioError",
    "SimulationResult",
    "TuningSettings",
    "__version__",
    "available_optimizers",
    "bundled_scenario",
    "evaluate",
    "inverse_kinematics",
    "load_scenario",
    "make_optimizer",
    "minimize",
    "paper_robot",
    "paper_scenario",
    "reachability",
    "robot_preset",
    "save_scenario",
    "simulate",
    "tune",
    "with_values",
]
