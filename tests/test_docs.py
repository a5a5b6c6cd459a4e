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
    missing = [p for p in field_paths(Scenario) if "." in p and f"`{p}`" not in text]
    assert not missing, f"docs/scenarios.md does not document: {missing}"


def documented_defaults() -> dict[str, object]:
    """``path -> default`` for every row of docs/scenarios.md whose default is a literal."""
    import json
    import re

    out = {}
    for line in DOC.read_text().splitlines():
        m = re.match(r"\| `([a-z_.\[\]]+)` \| (.+?) \|", line)
        if not m:
            continue
        cell = m.group(2).strip().strip("`")
        try:
            out[m.group(1)] = json.loads(cell)
        except ValueError:
            continue  # "none", "required", "every step", ...: checked by hand below
    return out


def test_documented_defaults_are_the_schemas():
    """Each default in docs/scenarios.md is the schema's: changing one is deliberate."""
    from imptune.scenario import schema as S

    models = {
        "robot": S.RobotSpec, "robot.links[i]": S.LinkSpec, "plate": S.PlateSpec,
        "task": S.TaskSpec, "task.segments[i]": S.SegmentSpec,
        "controller": S.ControllerSpec, "simulation": S.SimulationSpec,
        "objective": S.ObjectiveSpec, "tuning": S.TuningSpec,
        "uncertainty": S.UncertaintySpec, "uncertainty.plate": S.PlateUncertainty,
        "sensor": S.SensorSpec, "uncertainty.sensor": S.SensorUncertainty,
        "safety": S.SafetySpec,
    }  # fmt: skip
    documented = documented_defaults()
    assert len(documented) > 40
    for path, value in documented.items():
        owner, _, name = path.rpartition(".")
        field = models[owner].model_fields[name]
        assert field.default == value, f"{path}: schema {field.default!r}, docs {value!r}"
    # the rows whose default is not a literal
    assert S.PlateSpec(model="kelvin-voigt").damping_value == 600.0
    assert S.PlateSpec(model="hunt-crossley").damping_value == 1.0
    assert S.TuningSpec().options == {"n": 10, "m": 7, "e": 4, "nep": 5, "nsp": 3, "ngh": 0.1}
    for path in ("robot.preset", "robot.links", "controller.torque_limits",
                 "objective.sample_period", "objective.t_end"):  # fmt: skip
        owner, _, name = path.rpartition(".")
        assert models[owner].model_fields[name].default is None, path


def test_every_constraint_metric_is_documented():
    from imptune.sim.metrics import METRIC_NAMES, STABILITY_METRICS

    text = DOC.read_text()
    missing = [name for name in METRIC_NAMES + STABILITY_METRICS if f"`{name}`" not in text]
    assert not missing, f"docs/scenarios.md does not list the constraint metrics {missing}"


def test_every_figure_the_docs_show_exists():
    import re

    docs = Path(__file__).resolve().parents[1] / "docs"
    missing = [
        f"{page.name}: {target}"
        for page in docs.glob("*.md")
        for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text())
        if not (page.parent / target).is_file()
    ]
    assert not missing, f"figures shown but not in the tree: {missing}"
