"""Calibration recovers known parameters; sensitivity sweeps; the target file is validated."""

from __future__ import annotations

import json

import numpy as np
import pytest

import imptune
from imptune.calibration import CalibrationSpec, calibrate, load_calibration
from imptune.cli import main
from imptune.scenario import ScenarioError, load_scenario, save_scenario, with_values
from imptune.sensitivity import gain_map, sweep_gains

from .oracles import eq17

GAINS_A = [238.84, 49.62, 10.66]
GAINS_B = [79.17, 32.41, 6.65]


@pytest.fixture(scope="module")
def quick():
    sc = imptune.paper_scenario()
    return with_values(sc, {f"task.segments[{k}].duration": 0.5 for k in range(7)})


def test_calibration_recovers_a_known_plate(quick, tmp_path):
    """Targets made with a known plate (k = 3e4 N/m) are fitted back from k = 1e5."""
    truth = with_values(quick, {"plate.stiffness": 3.0e4})
    ra, rb = imptune.simulate(truth, GAINS_A), imptune.simulate(truth, GAINS_B)
    target_file = tmp_path / "targets.toml"
    target_file.write_text(f"""
optimizer = "cmaes"
evals = 60
seed = 1
[[parameters]]
path = "plate.stiffness"
min = 1.0e4
max = 1.0e6
scale = "log"
[[targets]]
gains = {GAINS_A}
value = {ra.objective!r}
[[targets]]
gains = {GAINS_B}
value = {rb.objective!r}
[[checks]]
gains = {GAINS_B}
quantity = "force_peak_max_n"
value = {rb.metrics["force_peak_max_n"]!r}
""")
    scen = tmp_path / "quick.toml"
    save_scenario(quick, scen)
    out = tmp_path / "cal"
    assert (
        main(
            ["calibrate", "-s", str(scen), "-t", str(target_file), "-o", str(out), "--no-progress"]
        )
        == 0
    )
    fitted = load_scenario(out / "calibrated.toml")
    assert fitted.plate.stiffness == pytest.approx(3.0e4, rel=0.05)
    table = json.loads((out / "calibration.json").read_text())[0]["table"]
    assert all(abs(r["error_percent"]) < 1.0 for r in table if r["kind"] == "target")
    assert [r["kind"] for r in table] == ["target", "target", "check"]


def test_variants_are_ranked(quick):
    spec = CalibrationSpec.model_validate(
        {
            "optimizer": "random",
            "evals": 4,
            "parameters": [{"path": "plate.damping", "min": 100, "max": 1000}],
            "targets": [{"gains": GAINS_B, "value": imptune.simulate(quick, GAINS_B).objective}],
            "variants": {"objective.position_unit": ["mm", "m"]},
        }
    )
    res = calibrate(quick, spec, progress=False)["results"]
    assert res[0]["variant"]["objective.position_unit"] == "m"
    assert res[0]["loss"] <= res[1]["loss"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("evals = 3\n[[targets]]\ngains=[1,2,3]\nvalue=1\n", "parameters"),
        (
            '[[parameters]]\npath="plate.stiffness"\nmin=5\nmax=1\n[[targets]]\ngains=[1,2,3]\n'
            "value=1\n",
            "min (5.0) must be < max (1.0)",
        ),
        (
            'optimizer="nope"\n[[parameters]]\npath="plate.stiffness"\nmin=1\nmax=5\n[[targets]]\n'
            "gains=[1,2,3]\nvalue=1\n",
            "unknown 'nope'",
        ),
    ],
)
def test_bad_target_files(tmp_path, text, message):
    path = tmp_path / "t.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_calibration(path)


def test_unknown_parameter_path_is_named(quick):
    spec = CalibrationSpec.model_validate(
        {
            "parameters": [{"path": "plate.stiffnes", "min": 1, "max": 5}],
            "targets": [{"gains": GAINS_B, "value": 1.0}],
        }
    )
    with pytest.raises(ScenarioError, match=r"plate\.stiffnes"):
        calibrate(quick, spec, progress=False)


def test_sensitivity_wiring_sweeps_and_map(quick):
    """Wiring: the sweeps and the map call evaluate (numbers in the next test)."""
    sw = sweep_gains(quick, GAINS_B, factors=(0.5, 1.0, 2.0))
    base = imptune.evaluate(quick, [GAINS_B])[0]
    assert sw["k"][1] == base and sw["b"][1] == base
    k, b, J = gain_map(quick, GAINS_B[2], n=5)
    assert J.shape == (5, 5) and np.all(np.isfinite(J))
    assert J[2, 2] == imptune.evaluate(quick, [[k[2], b[2], GAINS_B[2]]])[0]


def test_sensitivity_numbers_are_eq17_of_the_scaled_gains(quick):
    """Numbers: each swept value is eq. 17 recomputed from the run with that gain scaled."""
    sw = sweep_gains(quick, GAINS_B, factors=(0.5, 2.0))
    for j, name in enumerate("kbi"):
        for f, value in zip((0.5, 2.0), sw[name]):
            g = np.array(GAINS_B)
            g[j] *= f
            r = imptune.simulate(quick, g)
            assert not r.diverged
            assert value == pytest.approx(sum(eq17(quick, r)), rel=1e-9)
    assert len({v for vals in sw.values() for v in vals}) == 6


def test_parameter_paths_take_slices(quick):
    from imptune.calibration import _expand

    assert _expand(quick, "task.segments[0:3].duration") == [
        f"task.segments[{k}].duration" for k in range(3)
    ]
    assert len(_expand(quick, "task.segments[3:].duration")) == 4
    assert len(_expand(quick, "task.segments[*].duration")) == 7
    with pytest.raises(ScenarioError, match="selects no item"):
        _expand(quick, "task.segments[9:].duration")


def test_parameters_that_cannot_make_a_scenario_fail_before_the_fit(quick):
    spec = CalibrationSpec.model_validate(
        {
            "parameters": [{"path": "objective.sample_period", "min": 0.001, "max": 0.1}],
            "targets": [{"gains": GAINS_B, "value": 1.0}],
        }
    )
    with pytest.raises(ScenarioError, match="sample_period: only used with reduction = 'sum'"):
        calibrate(quick, spec, progress=False)


@pytest.mark.parametrize(
    "path",
    sorted(
        (__import__("pathlib").Path(__file__).resolve().parents[1] / "calibration").glob("*.toml")
    ),
    ids=lambda p: p.stem,
)
def test_shipped_calibration_files_are_valid(path):
    """Every target file in calibration/ loads, and its parameters fit the paper scenario."""
    import itertools

    from imptune.calibration import Calibrator

    spec = load_calibration(path)
    base = imptune.paper_scenario()
    for combo in itertools.product(*spec.variants.values()):
        variant = with_values(base, dict(zip(spec.variants, combo, strict=True)))
        Calibrator(variant, spec).close()
