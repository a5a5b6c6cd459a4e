"""Export and the safety screen: refusals, --accept-unsafe, the verdicts in the file, and
what the scenario simulated besides k, b, i (orientation, null space) in franka_ros and
ros2 admittance terms.

The paper arm's runs take well under a second; the Panda's use the generic kernel
(compiled once, about 90 s, then cached).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

import imptune
from imptune.bridges.export import FRANKA_RANGES, apparent_inertia, export_gains
from imptune.cli import main
from imptune.infra.errors import InputError
from imptune.safety import screen_gains
from imptune.scenario import scenario_to_dict, with_values
from imptune.scenario.loader import save_scenario

from .messages import field

PAPER = "paper-calibrated"
GOOD = [170.0, 29.0, 0.0]  # passes paper-calibrated's screen
BAD = [1.173, 7.693, 3.395]  # eq. 17's own optimum there: 309 mm RMS, 2 elbow flips, 322 N
# the Panda examples' own gains (they pass the screen: 1.1 and 2.1 mm RMS), and one
# scalar stiffness franka_ros can take (b = 2 sqrt(k), within its 0..400 N/m)
PANDA_GAINS = [800.0, 800.0, 400.0, 60.0, 60.0, 40.0, 5.0, 5.0, 2.0]
FRANKA_GAINS = [400.0, 40.0, 0.0]


@pytest.fixture(scope="module")
def bad_report():
    report, _ = screen_gains(PAPER, BAD)
    assert not report.passed
    return report


def results_file(path, gains, scenario, **extra):
    data = {
        "best_gains": list(gains),
        "objective": 1.0,
        "feasible": True,
        "constraints": [],
        "scenario": scenario_to_dict(imptune.bundled_scenario(scenario)),
        **extra,
    }
    path.write_text(json.dumps(data))
    return path


def run(argv, capsys):
    status = main(["export", *argv])
    out = capsys.readouterr()
    return status, out.out, out.err


# -- refusals -----------------------------------------------------------------------------
def test_gains_that_fail_the_screen_are_refused_naming_each_failed_check(bad_report):
    with pytest.raises(InputError) as err:
        export_gains(BAD, "yaml", scenario=imptune.bundled_scenario(PAPER))
    assert err.value.argument == "gains"
    for check in bad_report.failed:
        assert f"  {check.name}: {check.detail}" in err.value.message
    assert "accept_unsafe" in err.value.message


def test_a_failed_run_results_json_is_refused_and_accept_unsafe_says_so(tmp_path, capsys):
    """A real optimize run where no point passes (an RMS limit of 1 mm) exits 3; its
    results.json (recommended: false) is refused by --results, exported with
    --accept-unsafe, and the file says at its top what it failed."""
    strict = with_values(
        imptune.bundled_scenario(PAPER),
        {"safety.rms_position_error_m": 0.001, "safety.candidates": 2, "safety.refine_evals": 0},
    )
    save_scenario(strict, tmp_path / "strict.toml")
    optimize = ["optimize", "--scenario", str(tmp_path / "strict.toml"), "--optimizer",
                "random", "--evals", "6", "--out", str(tmp_path / "run"), "--no-figures",
                "--no-progress", "--workers", "1"]  # fmt: skip
    assert main(optimize) == 3
    data = json.loads((tmp_path / "run" / "results.json").read_text())
    assert data["recommended"] is False and not data["screen"]["passed"]
    capsys.readouterr()

    status, out, err = run(["--results", str(tmp_path / "run"), "--format", "json"], capsys)
    assert status == 2 and out == ""
    assert _error_line(err).startswith("error: --results: the run recommends no gains")
    failed = [c for c in data["screen"]["checks"] if c["verdict"] == "fail"]
    assert {c["name"] for c in failed} >= {"rms_position_error"}
    for c in failed:
        assert f"  {c['name']}: {c['detail']}" in err
    assert err.rstrip().endswith("export anyway with --accept-unsafe")
    # every refusal in one error, the screen's first: to franka_ros this position-only run
    # would also get a rotational spring it never simulated
    status, _, err = run(["--results", str(tmp_path / "run"), "--format", "franka"], capsys)
    assert status == 2 and _error_line(err).startswith(
        "error: --results: the run recommends no gains"
    )
    assert "\nalso refused:\n  controller.orientation: franka_ros' controller" in err

    out_file = tmp_path / "unsafe.json"
    argv = ["--results", str(tmp_path / "run"), "--format", "json", "--out", str(out_file)]
    status, out, err = run([*argv, "--accept-unsafe"], capsys)
    assert status == 0 and "warning: UNSAFE (--accept-unsafe)" in err
    meta = json.loads(out_file.read_text())["imptune"]
    assert meta["notes"][0].startswith("UNSAFE: exported with accept_unsafe")
    assert meta["feasible"] is False  # results.json says "feasible": True (no limits)
    assert meta["screen"]["passed"] is False and meta["unsafe"]
    assert meta["run_warnings"] == data["warnings"] and data["warnings"]

    yaml_file = tmp_path / "unsafe.yaml"
    argv = ["--results", str(tmp_path / "run"), "--format", "yaml", "--out", str(yaml_file)]
    assert run([*argv, "--accept-unsafe"], capsys)[0] == 0
    text = yaml_file.read_text()
    assert text.startswith("# UNSAFE: exported with accept_unsafe")
    assert "# safety screen: FAIL: rms_position_error" in text
    assert "# feasible: False (fails the safety screen: rms_position_error" in text
    for w in data["warnings"]:
        assert f"# run warning: {w}\n" in text


def test_gains_without_a_scenario_are_not_called_screened(capsys):
    status, out, err = run(["--gains", "100,20,0", "--format", "yaml"], capsys)
    assert status == 2 and out == ""
    assert _error_line(err).startswith(
        "error: --gains: the gains are not screened: give --scenario"
    )
    status, out, err = run(["--gains", "100,20,0", "--format", "yaml", "--accept-unsafe"], capsys)
    assert status == 0
    assert "# safety screen: NOT SCREENED" in out and "# feasible: unknown" in out
    assert "UNSAFE: the gains are not screened" in out


def test_old_results_json_without_a_screen_is_screened_by_a_run(tmp_path, capsys):
    old = results_file(tmp_path / "old.json", BAD, PAPER)  # before the screen: no such keys
    status, _, err = run(["--results", str(old), "--format", "yaml"], capsys)
    assert status == 2 and _error_line(err).startswith(
        "error: --results: the gains fail the safety screen"
    )
    assert "a run of these gains on scenario 'paper-calibrated'" in err
    good = results_file(tmp_path / "good.json", GOOD, PAPER)
    status, out, err = run(["--results", str(good), "--format", "yaml"], capsys)
    assert status == 0
    assert "# safety screen: PASS (a run of these gains on scenario 'paper-calibrated')" in out
    assert "# feasible: True" in out


def test_a_stored_report_is_used_only_for_the_gains_it_screened(tmp_path, capsys, bad_report):
    # a passing report of other gains does not vouch for BAD: the export screens BAD itself
    passing = [{**c.to_dict(), "verdict": "pass"} for c in bad_report.checks]
    other = {**bad_report.to_dict(), "passed": True, "gains": GOOD, "checks": passing}
    path = results_file(tmp_path / "r.json", BAD, PAPER, screen=other, recommended=True)
    status, _, err = run(["--results", str(path), "--format", "yaml"], capsys)
    assert status == 2 and "a run of these gains on scenario" in err


def test_accept_unsafe_exports_and_the_file_says_it_failed(bad_report):
    sc = imptune.bundled_scenario(PAPER)
    exported = export_gains(BAD, "yaml", scenario=sc, accept_unsafe=True)
    assert exported.feasible is False and exported.screen["passed"] is False
    lines = exported.text.splitlines()
    assert lines[0] == "# UNSAFE: exported with accept_unsafe (--accept-unsafe) despite:"
    for check in bad_report.failed:
        assert f"# UNSAFE: {check.name}: {check.detail}" in lines
        assert any(line.startswith(f"#   FAIL        {check.name}") for line in lines)
    assert yaml.safe_load(exported.text)["stiffness"]["x"] == BAD[0]  # still exported


def test_verdicts_in_each_format(bad_report):
    """Comments in YAML and Python files, keys under "imptune" in JSON."""
    sc = imptune.bundled_scenario(PAPER)
    screen = bad_report.to_dict()
    for fmt in ("ros2-admittance", "isaaclab", "yaml"):
        text = export_gains(BAD, fmt, scenario=sc, screen=screen, accept_unsafe=True).text
        assert "# safety screen: FAIL: " + ", ".join(c.name for c in bad_report.failed) in text
        assert "# feasible: False" in text
    for fmt in ("robosuite", "json"):
        meta = json.loads(
            export_gains(BAD, fmt, scenario=sc, screen=screen, accept_unsafe=True).text
        )["imptune"]
        assert meta["feasible"] is False and meta["screen"]["passed"] is False
        # strict JSON: a margin nothing measured is null, not NaN
        assert [c["name"] for c in meta["screen"]["checks"]] == [c.name for c in bad_report.checks]
        torque = next(c for c in meta["screen"]["checks"] if c["name"] == "joint_torque")
        assert torque["verdict"] == "not checked" and torque["margin"] is None


def test_feasible_is_false_when_the_scenario_limits_are_missed(bad_report):
    sc = imptune.bundled_scenario(PAPER)
    passing, _ = screen_gains(PAPER, GOOD)
    missed = export_gains(GOOD, "yaml", scenario=sc, screen=passing, constraints_met=False)
    assert missed.feasible is False
    assert "# feasible: False (misses the scenario's [[objective.constraints]]" in missed.text
    assert export_gains(GOOD, "yaml", scenario=sc, screen=passing).feasible is True


# -- what the scenario simulated ------------------------------------------------------------
def test_a_position_only_run_gets_no_invented_rotational_spring(capsys):
    """panda-press is position only: franka_ros' rotational_stiffness would be a spring the
    run never simulated. Refused; accepted, written loudly, and the null space is the
    scenario's 20 N m/rad, not franka's default."""
    argv = ["--scenario", "examples/panda-press.toml", "--gains", "400,40,0", "--format", "franka"]
    status, out, err = run(argv, capsys)
    assert status == 2 and out == ""
    # a first compile's notice may come first, on lines of its own
    error = _error_line(err)
    assert error.startswith("error: controller.orientation: ") and "rotational_stiffness" in err
    status, out, err = run([*argv, "--accept-unsafe"], capsys)
    assert status == 0
    params = yaml.safe_load(out)
    assert params["nullspace_stiffness"] == 20.0  # the example's null_space_stiffness
    invented = "# WARNING: rotational_stiffness = 10 N m/rad is the controller's default"
    assert f"{invented} and was NEVER SIMULATED" in out
    assert "# safety screen: PASS (a run of these gains on scenario 'panda-press')" in out
    # franka damps its null space at 2 sqrt(20); the example simulated 3
    assert f"2 sqrt(nullspace_stiffness) = {2 * math.sqrt(20):.4g} N m s/rad" in out


def test_panda_example_to_ros2_admittance_says_what_it_cannot_carry():
    sc = imptune.load_scenario("examples/panda-press.toml")
    exported = export_gains(PANDA_GAINS, "ros2-admittance", scenario=sc)
    assert exported.feasible is True and exported.screen["passed"] is True
    rms = next(c for c in exported.screen["checks"] if c["name"] == "rms_position_error")
    assert rms["value"] < 0.002  # 1.1 mm
    a = yaml.safe_load(exported.text)["admittance_controller"]["ros__parameters"]["admittance"]
    assert a["selected_axes"] == [True, True, True, False, False, False]
    text = " ".join(exported.warnings)
    assert "no null-space posture control" in text and "null_space_stiffness = 20" in text
    assert "rx, ry, rz are not selected" in text
    assert "# WARNING: ros2_controllers' admittance_controller has no null-space" in exported.text


@pytest.fixture(scope="module")
def wipe20():
    """panda-wipe (surface-normal orientation, posture control) with a rotational spring
    inside franka_ros' range."""
    sc = imptune.load_scenario("examples/panda-wipe.toml")
    return with_values(sc, {"controller.orientation_stiffness": 20.0})


def test_orientation_and_null_space_go_to_franka(wipe20):
    exported = export_gains(FRANKA_GAINS, "franka", scenario=wipe20)
    params = yaml.safe_load(exported.text)
    assert params == {
        "translational_stiffness": 400.0,
        "rotational_stiffness": 20.0,  # controller.orientation_stiffness
        "nullspace_stiffness": 20.0,  # controller.null_space_stiffness
    }
    assert exported.screen["passed"] and exported.unsafe == []
    text = " ".join(exported.warnings)
    # franka fixes both dampers at 2 sqrt(K); the scenario simulated 3 N m s/rad for each
    assert "2 sqrt(rotational_stiffness) = 8.944 N m s/rad" in text
    assert "2 sqrt(nullspace_stiffness) = 8.944 N m s/rad" in text
    assert "'surface-normal') is not a parameter" in text  # its target: /equilibrium_pose


def test_orientation_axes_go_to_ros2_admittance():
    sc = imptune.load_scenario("examples/panda-wipe.toml")  # K = 50 N m/rad, D = 3 N m s/rad
    exported = export_gains(PANDA_GAINS, "ros2-admittance", scenario=sc)
    a = yaml.safe_load(exported.text)["admittance_controller"]["ros__parameters"]["admittance"]
    inertia = apparent_inertia(sc)
    assert a["selected_axes"] == [True] * 6
    assert a["stiffness"][3:] == [50.0] * 3
    np.testing.assert_allclose(a["mass"][3:], inertia)
    # the admittance's own definition zeta = D / (2 sqrt(M S)) gives back the simulated D
    D = np.array(a["damping_ratio"][3:]) * 2 * np.sqrt(np.array(a["mass"][3:]) * 50.0)
    np.testing.assert_allclose(D, 3.0)
    assert np.all((inertia > 0.001) & (inertia < 1.0))  # a wrist's inertia [kg m^2]
    per_axis = with_values(sc, {"controller.orientation_stiffness": [50.0, 50.0, 20.0]})
    with pytest.raises(InputError) as err:
        export_gains(PANDA_GAINS, "ros2-admittance", scenario=per_axis)
    assert err.value.argument == "controller.orientation_stiffness"


# -- the target's own ranges ------------------------------------------------------------------
def test_franka_ranges_are_those_of_compliance_param_cfg():
    # franka_ros 0.10, franka_example_controllers/cfg/compliance_param.cfg
    assert FRANKA_RANGES == {
        "translational_stiffness": (0.0, 400.0, "N/m"),
        "rotational_stiffness": (0.0, 30.0, "N m/rad"),
        "nullspace_stiffness": (0.0, 100.0, "N m/rad"),
    }


def test_franka_refuses_values_outside_its_ranges(capsys):
    sc = imptune.load_scenario("examples/panda-wipe.toml")  # orientation_stiffness = 50
    status, out, err = run(
        ["--scenario", "examples/panda-wipe.toml", "--gains", "400,40,0", "--format", "franka"],
        capsys,
    )
    assert status == 2 and out == ""
    assert _error_line(err).startswith(
        "error: controller.orientation_stiffness: rotational_stiffness = 50 "
    )
    assert "range 0..30 N m/rad" in err
    with pytest.raises(
        InputError, match=field("gains", "translational_stiffness", "900", "0..400")
    ):
        export_gains([900.0, 60.0, 0.0], "franka", scenario=sc)
    stiff_posture = with_values(sc, {"controller.orientation_stiffness": 20.0,
                                     "controller.null_space_stiffness": 150.0})  # fmt: skip
    with pytest.raises(InputError) as e:
        export_gains(FRANKA_GAINS, "franka", scenario=stiff_posture)
    assert e.value.argument == "controller.null_space_stiffness"
    assert "nullspace_stiffness = 150 N m/rad" in e.value.message and "0..100" in e.value.message
    # accepted: written as simulated, the file says it is outside the range
    accepted = export_gains([900.0, 60.0, 0.0], "franka", scenario=sc, accept_unsafe=True)
    assert yaml.safe_load(accepted.text)["rotational_stiffness"] == 50.0
    assert "# UNSAFE: rotational_stiffness = 50 N m/rad is outside" in accepted.text
    assert "# UNSAFE: translational_stiffness = 900 N/m is outside" in accepted.text


def _error_line(err: str) -> str:
    """The first line of the error (a compile notice may precede it on stderr)."""
    return next(line for line in err.splitlines() if line.startswith("error: "))
