"""The scenario reference (docs/scenarios.md) names every field of the schema."""

from __future__ import annotations

import typing
from pathlib import Path

from pydantic import BaseModel

from imptune.scenario.schema import Scenario

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


def field_paths(model: type[BaseModel], prefix: str = "") -> list[str]:
    out = []
    for name, f in model.model_fields.items():
        path = prefix + name
        sub, is_list = None, False
        for a in (f.annotation, *typing.get_args(f.annotation)):
            for b in (a, *typing.get_args(a)):
                if isinstance(b, type) and issubclass(b, BaseModel):
                    sub = b
                if typing.get_origin(b) is list:
                    is_list = True
        if sub is None or is_list:
            out.append(path)
        if sub is not None:
            out += field_paths(sub, path + ("[i]." if is_list else "."))
    return out


def test_every_scenario_field_is_documented():
    text = DOC.read_text()
    missing = [
        p for p in field_paths(Scenario) if "." in p and f"`{p}`" not in text
    ]
    assert not missing, f"docs/scenarios.md does not document: {missing}"


def test_every_constraint_metric_is_documented():
    from imptune.sim.metrics import METRIC_NAMES

    text = DOC.read_text()
    missing = [name for name in METRIC_NAMES if f"`{name}`" not in text]
    assert not missing, f"docs/scenarios.md does not list the constraint metrics {missing}"
