"""Scenarios: the validated description of robot, plate, task, controller and run."""

from imptune.scenario.loader import (
    ScenarioError,
    as_scenario,
    bundled_scenario,
    bundled_scenarios,
    get_value,
    load_scenario,
    paper_scenario,
    save_scenario,
    scenario_from_dict,
    scenario_to_dict,
    with_values,
)
from imptune.scenario.schema import Scenario

__all__ = [
    "Scenario",
    "ScenarioError",
    "as_scenario",
    "bundled_scenario",
    "bundled_scenarios",
    "get_value",
    "load_scenario",
    "paper_scenario",
    "save_scenario",
    "scenario_from_dict",
    "scenario_to_dict",
    "with_values",
]
