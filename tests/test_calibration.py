"""Calibration recovers known parameters; sensitivity sweeps; the target file is validated."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.scenario import ScenarioError, load_scenario, save_scenario, with_values
from imptune.studies.calibration import CalibrationSpec, calibrate, load_calibration
from imptune.studies.sensitivity import gain_map, sweep_gains

from .messages import field, mentions
from .oracles import eq17

GAINS_A = [238.84, 49.62, 10.66]
GAINS_B = [79.17, 32.41, 6.65]


@pytest.fixture(scope="module")
def quick():
    sc = imptune.paper_scenario()
    # tracked far outside any safety limit: the screen has its own tests (test_safety.py)
    d = {f"task.segments[{k}].duration": 0.5 for k in range(7)}
    return with_values(sc, {**d, "safety.enabled": False})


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
        ("evals = 3\n[[targets]]\ngains=[1,2,3]\nvalue=1\n", field("parameters", "required")),
        (
            '[[parameters]]\npath="plate.stiffness"\nmin=5\nmax=1\n[[targets]]\ngains=[1,2,3]\n'
            "value=1\n",
            field("parameters[0]", "min", "5.0", "max", "1.0"),
        ),
        (
            'optimizer="nope"\n[[parameters]]\npath="plate.stiffness"\nmin=1\nmax=5\n[[targets]]\n'
            "gains=[1,2,3]\nvalue=1\n",
            field("optimizer", "unknown", "'nope'"),
        ),
    ],
)
def test_bad_target_files(tmp_path, text, message):
    path = tmp_path / "t.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        load_calibration(path)


def test_unknown_parameter_path_is_named(quick):
    spec = CalibrationSpec.model_validate(
        {
            "parameters": [{"path": "plate.stiffnes", "min": 1, "max": 5}],
            "targets": [{"gains": GAINS_B, "value": 1.0}],
        }
    )
    with pytest.raises(ScenarioError, match=field("plate.stiffnes", "no such field")):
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
    from imptune.studies.calibration import _expand

    assert _expand(quick, "task.segments[0:3].duration") == [
        f"task.segments[{k}].duration" for k in range(3)
    ]
    assert len(_expand(quick, "task.segments[3:].duration")) == 4
    assert len(_expand(quick, "task.segments[*].duration")) == 7
    with pytest.raises(ScenarioError, match=field("task.segments[9:].duration", "no item")):
        _expand(quick, "task.segments[9:].duration")


def test_parameters_that_cannot_make_a_scenario_fail_before_the_fit(quick):
    spec = CalibrationSpec.model_validate(
        {
            "parameters": [{"path": "objective.sample_period", "min": 0.001, "max": 0.1}],
            "targets": [{"gains": GAINS_B, "value": 1.0}],
        }
    )
    with pytest.raises(ScenarioError, match=field("objective.sample_period", "'sum'")):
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

    from imptune.studies.calibration import Calibrator

    spec = load_calibration(path)
    base = imptune.paper_scenario()
    for combo in itertools.product(*spec.variants.values()):
        variant = with_values(base, dict(zip(spec.variants, combo, strict=True)))
        Calibrator(variant, spec).close()


# -- landscape targets -------------------------------------------------------------


def _landscape_spec(targets, checks=(), evals=2):
    return CalibrationSpec.model_validate(
        {
            "optimizer": "random",
            "evals": evals,
            "parameters": [{"path": "plate.damping", "min": 500, "max": 700}],
            "targets": list(targets),
            "checks": list(checks),
        }
    )


def test_local_minimum_target_is_the_finite_difference_rule(quick):
    from imptune.studies.calibration import Calibrator

    t = {"type": "local-minimum", "gains": GAINS_B, "step": 0.02, "gradient_tol": 0.05}
    cal = Calibrator(quick, _landscape_spec([t]))
    try:
        [(mismatch, rows)] = cal.measure(quick, cal.spec.targets)
    finally:
        cal.close()
    # the oracle: central differences of imptune.evaluate by hand, over the box
    width = np.array(quick.tuning.p_max) - np.array(quick.tuning.p_min)
    h = 0.02 * width
    g = np.array(GAINS_B)
    f0 = imptune.evaluate(quick, [g])[0]
    expected = 0.0
    for j, row in enumerate(rows):
        e = np.zeros(3)
        e[j] = h[j]
        fp, fm = imptune.evaluate(quick, [g + e, g - e])
        grad = (fp - fm) / (2 * h[j]) * width[j] / f0
        curv = (fp - 2 * f0 + fm) / h[j] ** 2 * width[j] ** 2 / f0
        assert row["gradient"] == pytest.approx(grad, rel=1e-12)
        assert row["curvature"] == pytest.approx(curv, rel=1e-12)
        assert row["met"] == (abs(grad) <= 0.05 and curv > 0)
        expected += max(abs(grad) - 0.05, 0.0) ** 2 + min(curv, 0.0) ** 2
    assert mismatch == pytest.approx(expected, rel=1e-12)
    # on the short scenario the paper's optimum is not a minimum in every gain
    assert not all(r["met"] for r in rows) and mismatch > 0


def test_design_target_counts_the_seeded_sobol_points_that_beat_g(quick):
    from scipy.stats import qmc

    from imptune.studies.calibration import Calibrator

    t = {"type": "design-does-not-beat", "gains": GAINS_A, "samples": 32, "seed": 3}
    cal = Calibrator(quick, _landscape_spec([t]))
    try:
        [(mismatch, [row])] = cal.measure(quick, cal.spec.targets)
    finally:
        cal.close()
    X = qmc.scale(
        qmc.Sobol(d=3, scramble=True, seed=3).random(32), quick.tuning.p_min, quick.tuning.p_max
    )
    f = imptune.evaluate(quick, X)
    f0 = imptune.evaluate(quick, [GAINS_A])[0]
    assert row["best_objective"] == f.min()
    assert row["fraction_beating"] == np.mean(f < f0)
    beat = (f0 - f.min()) / f0
    assert row["beat_percent"] == pytest.approx(100 * beat)
    assert mismatch == pytest.approx(max(beat, 0.0) ** 2)
    assert row["met"] == (beat <= 0.0)


def test_optimizer_lands_target_runs_tune_from_each_seed(quick):
    from imptune.studies.calibration import Calibrator
    from imptune.tuning import TuningSettings, tune

    t = {"type": "optimizer-lands", "gains": GAINS_B, "iterations": 2, "seeds": [0, 4],
         "radius": 0.15}  # fmt: skip
    cal = Calibrator(quick, _landscape_spec([t]))
    try:
        [(mismatch, [row])] = cal.measure(quick, cal.spec.targets)
    finally:
        cal.close()
    landings = []
    for seed in (0, 4):
        settings = TuningSettings.from_scenario(quick, "bees", seed, 2)
        landings.append(tune(quick, settings, progress=False, figures=False).x)
    np.testing.assert_array_equal(row["landings"], landings)
    median = np.median(landings, axis=0)
    dist = np.abs(median - GAINS_B) / np.array(GAINS_B)
    np.testing.assert_allclose(row["distance"], dist)
    assert row["met"] == (dist.max() <= 0.15)
    assert mismatch == pytest.approx(max(dist.max() - 0.15, 0.0) ** 2)


def test_landscape_targets_combine_with_value_targets_in_calibrate(quick, tmp_path):
    """A fit with value and landscape targets and checks, end to end through the CLI."""
    target_file = tmp_path / "targets.toml"
    target_file.write_text(f"""
optimizer = "random"
evals = 2
[[parameters]]
path = "plate.damping"
min = 500.0
max = 700.0
[[targets]]
gains = {GAINS_B}
value = 100.0
[[targets]]
type = "local-minimum"
gains = {GAINS_B}
[[checks]]
type = "design-does-not-beat"
gains = {GAINS_B}
samples = 16
percent = 10.0
[[checks]]
type = "optimizer-lands"
gains = {GAINS_B}
iterations = 1
seeds = [0]
[variants]
"robot.gravity" = [[0.0, 0.0, -9.81], [0.0, -9.81, 0.0]]
""")
    scen = tmp_path / "quick.toml"
    save_scenario(quick, scen)
    out = tmp_path / "cal"
    argv = ["calibrate", "-s", str(scen), "-t", str(target_file), "-o", str(out), "--no-progress"]
    assert main(argv) == 0
    results = json.loads((out / "calibration.json").read_text())
    assert len(results) == 2  # both gravity directions
    kinds = [(r["kind"], r["met"] is None) for r in results[0]["table"]]
    # the value target, three local-minimum rows (k, b, i), the two checks
    assert kinds == [("target", True)] + [("target", False)] * 3 + [("check", False)] * 2
    # the loss is the value mismatch plus the local-minimum mismatch, nothing from checks
    best = results[0]
    fitted = with_values(quick, {"robot.gravity": best["variant"]["robot.gravity"],
                                 "plate.damping": best["fitted"]["plate.damping"]})  # fmt: skip
    f = imptune.simulate(fitted, GAINS_B).objective
    value_part = ((f - 100.0) / 100.0) ** 2
    lm = [r for r in best["table"] if r["what"].startswith("local minimum")]
    lm_part = sum(max(abs(r["gradient"]) - 0.05, 0) ** 2 + min(r["curvature"], 0) ** 2 for r in lm)
    assert best["loss"] == pytest.approx(value_part + lm_part, rel=1e-9)
    md = (out / "calibration.md").read_text()
    assert "local minimum at gains" in md and ("met" in md)


@pytest.mark.parametrize(
    ("target", "message"),
    [
        (
            {"type": "optimizer-lands", "gains": GAINS_B, "seeds": [0]},
            field("targets.0.optimizer-lands", "iterations", "evals"),
        ),
        (
            {"type": "optimizer-lands", "gains": GAINS_B, "seeds": [], "evals": 5},
            field("targets.0.optimizer-lands.seeds", "1"),
        ),
        (
            {"type": "local-minimum", "gains": GAINS_B, "step": 0.5},
            field("targets.0.local-minimum.step", "0.25"),
        ),
        (
            {"type": "design-does-not-beat", "gains": GAINS_B, "design": "grid"},
            field("targets.0.design-does-not-beat.design", "'sobol'", "'lhs'"),
        ),
        ({"type": "saddle", "gains": GAINS_B}, field("targets.0", "'saddle'")),
    ],
)
def test_bad_landscape_targets_are_named(target, message):
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match=message):
        _landscape_spec([target])


def test_landscape_targets_that_do_not_fit_the_box_fail_before_the_fit(quick):
    edge = {"type": "local-minimum", "gains": [0.0, 30.0, 5.0]}
    with pytest.raises(
        ScenarioError, match=mentions("local-minimum", "[0.0, 30.0, 5.0]", "tuning.p_min/p_max")
    ):
        calibrate(quick, _landscape_spec([edge]), progress=False)
    # a bad option is named with the target, before the fit
    bad = {"type": "optimizer-lands", "gains": GAINS_B, "evals": 30, "seeds": [0],
           "options": {"nope": 1}}  # fmt: skip
    lands = mentions("optimizer-lands", re.compile(field("options", "unknown", "'nope'")))
    with pytest.raises(ScenarioError, match=lands):
        calibrate(quick, _landscape_spec([bad]), progress=False)
    nine = {"type": "design-does-not-beat", "gains": [1.0] * 9}
    nine_named = mentions("design-does-not-beat", "gains", "9", "tuning.p_min/p_max", "3")
    with pytest.raises(ScenarioError, match=nine_named):
        calibrate(quick, _landscape_spec([nine]), progress=False)
