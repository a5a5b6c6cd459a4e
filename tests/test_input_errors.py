"""Bad input: one clear message naming the field, never a traceback or a silent result."""

from __future__ import annotations

import json

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.scenario import ScenarioError, with_values
from imptune.studies.calibration import CalibrationSpec
from imptune.tuning import TuningSettings, tune

from .messages import field

OPT = [79.17, 32.41, 6.65]


@pytest.fixture(scope="module")
def paper():
    return imptune.paper_scenario()


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"plate.normal": [0, 0, -1]}, field("task.waypoints[4]", "inside")),
        ({"plate.point": [0, 0, 0.5]}, field("task.waypoints[0]", "250.0 mm", "inside")),
        ({"objective.t_start": 20.0}, field("objective.t_start", "<", "14 s")),
        (
            {"task.segments[0].duration": 0.0005},
            field("task.segments[0].duration", ">=", "simulation.dt"),
        ),
        (
            {"objective.reduction": "sum", "objective.sample_period": 30.0},
            field("objective.sample_period", "14 s"),
        ),
    ],
)
def test_inconsistent_scenarios_are_rejected(paper, changes, message):
    with pytest.raises(ScenarioError, match=message):
        imptune.simulate(with_values(paper, changes), OPT)


def test_stiff_contact_is_noted(paper):
    r = imptune.simulate(with_values(paper, {"plate.stiffness": 1e8}), OPT)
    assert any("plate contact is stiff" in n for n in r.notes)
    assert not any("stiff" in n for n in imptune.simulate(paper, OPT).notes)


def test_hunt_crossley_has_its_own_damping_default(paper):
    d = imptune.scenario.scenario_to_dict(paper)
    d["plate"] = {"model": "hunt-crossley", "stiffness": 3e6}
    sc = imptune.scenario.scenario_from_dict(d)
    assert sc.plate.damping_value == 1.0
    assert imptune.bundled_scenario("paper").plate.damping_value == 600.0


def test_api_errors(paper):
    assert imptune.evaluate(paper, np.zeros((0, 3))).shape == (0,)
    with pytest.raises(ValueError, match=field("workers", "integer", "1.7")):
        imptune.evaluate(paper, [OPT], workers=1.7)
    with pytest.raises(ValueError, match=field("gains", "'abc'")):
        imptune.simulate(paper, "abc")
    with pytest.raises(ScenarioError, match=field("task.segments[-1].duration", "no such field")):
        with_values(paper, {"task.segments[-1].duration": 1.0})
    r = tune("paper", TuningSettings.from_scenario(paper, iterations=1), progress=False)
    assert r.optimize.nfev == 10


def test_json_outputs_are_strict(paper, tmp_path):
    """A run that never touches the plate has NaN force metrics: written as null."""
    lifted = with_values(paper, {"plate.point": [0, 0, -1.0]})
    r = imptune.simulate(lifted, OPT)
    assert np.isnan(r.metrics["force_peak_max_n"])
    r.save(tmp_path, figures=False)
    text = (tmp_path / "summary.json").read_text()
    assert "NaN" not in text and json.loads(text)["metrics"]["force_peak_max_n"] is None


def test_calibration_spec_errors():
    base = {"parameters": [{"path": "plate.damping", "min": 1, "max": 5}]}
    target = {"gains": OPT, "value": 1.0}
    with pytest.raises(ValueError, match=field("quantity", "unknown", "'peak'")):
        CalibrationSpec.model_validate({**base, "targets": [target],
                                        "checks": [{**target, "quantity": "peak"}]})  # fmt: skip
    with pytest.raises(ValueError, match=field("variants.plate.model", "at least one")):
        CalibrationSpec.model_validate({**base, "targets": [target],
                                        "variants": {"plate.model": []}})  # fmt: skip
    with pytest.raises(ValueError, match=field("gains", "3", "9", "4")):
        CalibrationSpec.model_validate({**base, "targets": [{**target, "gains": [1, 2, 3, 4]}]})


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["sensitivity", "--gains", "1,1,1,2,2,2,3,3,3"], "sensitivity takes three values"),
        (["sensitivity", "--grid", "1"], "--grid: must be >= 2"),
        (["reproduce", "--iterations", "0"], "--iterations: must be >= 1"),
        (["compare", "--optimizers", ""], "--optimizers: none given"),
        (["optimize", "--workers", "0", "--iterations", "1"], "--workers: must be >= 1"),
        (["optimize", "--dask", "local", "--workers", "0", "--iterations", "1"], "--workers"),
        (["simulate", "--out", "/dev/null/x"], "error: "),
    ],
)
def test_cli_errors(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_resume_errors(tmp_path, capsys):
    run = tmp_path / "run"
    # one iteration on the paper scenario finds nothing that passes the screen (status 3):
    # the folder still holds a finished run to resume
    assert main(["optimize", "--iterations", "1", "--out", str(run), "--no-progress"]) == 3
    capsys.readouterr()
    assert main(["optimize", "--resume", str(run), "--seed", "3"]) == 2
    assert "drop --optimizer, --seed and --options" in capsys.readouterr().err
    (run / "checkpoint.pkl").write_bytes(b"not a pickle")
    assert main(["optimize", "--resume", str(run), "--iterations", "2"]) == 2
    assert "checkpoint.pkl is not a readable checkpoint" in capsys.readouterr().err
    (run / "run.json").write_text('{"x": 1}')
    assert main(["optimize", "--resume", str(run), "--iterations", "2"]) == 2
    assert "is not a saved run" in capsys.readouterr().err
