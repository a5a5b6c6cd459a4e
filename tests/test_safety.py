"""The safety screen: what it rejects, what it passes, and the paths that must use it.

Both directions are tested: gains the project's own checks reject (eq. 17's
degenerate optimum, a free-leg impact, a diverging run, a growing mode) fail,
and the shipped Panda and UR5 examples' gains, which track within about a
millimetre and stay stable, pass every check.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.safety import CHECKS, screen, select
from imptune.safety.screen import METRIC_CHECKS
from imptune.scenario import save_scenario
from imptune.scenario.loader import as_scenario, with_values
from imptune.scenario.schema import SafetySpec
from imptune.sim.metrics import run_metrics

DEGENERATE = (2.50, 3.66, 1.26)  # eq. 17's optimum on paper-calibrated (docs/reproduction.md)
INITIAL = (238.84, 49.62, 10.66)
PAPER_OPTIMUM = (79.17, 32.41, 6.65)


def verdicts(report):
    return {c.name: c.verdict for c in report.checks}


@pytest.fixture(scope="module")
def calibrated():
    return as_scenario("paper-calibrated")


def test_the_degenerate_optimum_fails_path_flips_and_stability(calibrated):
    rep = screen(imptune.simulate(calibrated, DEGENERATE))
    v = verdicts(rep)
    assert not rep.passed
    assert v["rms_position_error"] == "fail"  # 286 mm against the paper task's 250 mm
    assert v["elbow_flips"] == "fail"  # 2 against 1
    assert v["stability"] == "fail"  # a growing mode held for 5 s
    stab = next(c for c in rep.checks if c.name == "stability")
    assert stab.value > calibrated.safety.stability_growth and stab.margin < 0
    assert "rms_position_error" in rep.why() and "stability" in rep.verdict


def test_the_papers_gains_pass_the_paper_limits_and_fail_the_generic_ones(calibrated):
    r = imptune.simulate(calibrated, PAPER_OPTIMUM)
    assert screen(r).passed
    generic = verdicts(screen(r, SafetySpec()))
    assert generic["rms_position_error"] == "fail"  # 26.6 mm > 20 mm
    assert generic["elbow_flips"] == "fail" and generic["singularity"] == "fail"
    # the scenario says why its limits are loose
    assert "paper" in calibrated.safety.reason


def test_an_impact_on_a_free_leg_fails_the_force_check(calibrated):
    """k = 0 slams the plate on a free leg: eq. 17 does not count it, the screen does."""
    r = imptune.simulate(calibrated, (0.0, 3.66, 1.26))
    assert r.metrics["max_normal_force_n"] > 1000.0 > r.metrics["force_peak_max_n"]
    check = screen(r, checks=("contact_force",)).checks[0]
    assert check.verdict == "fail" and "(free)" in check.detail
    assert check.limit == pytest.approx(1.5 * 50.0)


def test_a_diverged_run_fails(calibrated):
    stiff = with_values(calibrated, {"plate.stiffness": 1e10})
    r = imptune.simulate(stiff, INITIAL)
    assert r.diverged
    v = verdicts(screen(r))
    assert v["divergence"] == "fail" and v["stability"] == "fail"


def test_a_growing_mode_at_the_end_of_a_leg_is_weighed_by_the_time_left():
    """(150, 60, 5) on paper: radius 1.00018 only at t = 5.999 s, the last step of a leg."""
    from imptune.sim.stability import stability

    sc = as_scenario("paper")
    r = imptune.simulate(sc, (150.0, 60.0, 5.0))
    cert = stability(sc, r.gains, stiffness_limit=False, check_steps=False, result=r,
                     backend="kernel")  # fmt: skip
    assert max(p.spectral_radius for p in cert.points) > 1.0001
    check = screen(r, checks=("stability",)).checks[0]
    assert check.verdict == "pass" and check.value < 1.01
    # the same radius held for the whole segment would fail: a stricter bound shows it
    strict = screen(r, SafetySpec(stability_growth=1.0), checks=("stability",)).checks[0]
    assert strict.verdict == "fail"


def test_checks_without_a_limit_are_not_checked_by_name(calibrated):
    rep = screen(imptune.simulate(calibrated, INITIAL))
    v = verdicts(rep)
    # the paper's arm has no torque, speed or position limits
    assert v["joint_torque"] == v["joint_speed"] == v["joint_position"] == "not checked"
    assert all(name in v for name in CHECKS)


def test_the_certificate_says_not_certified_for_a_surface_it_does_not_handle():
    sc = as_scenario("examples/polishing-dome.toml")
    check = screen(imptune.simulate(sc), checks=("stability",)).checks[0]
    assert check.verdict == "not checked" and "not certified" in check.detail
    assert "surface.shape" in check.detail


@pytest.mark.parametrize(
    "example", ["examples/panda-press.toml", "examples/ur5-tilted-plate.toml"]
)
def test_the_shipped_arm_examples_pass_every_check(example):
    sc = as_scenario(example)
    rep = screen(imptune.simulate(sc))
    assert rep.passed, rep.lines()
    v = verdicts(rep)
    # real arms have limits, so these are checked, not skipped
    for name in ("joint_torque", "joint_speed", "joint_position", "stability"):
        assert v[name] == "pass"


def test_a_torque_limit_is_enforced_with_its_margin():
    sc = as_scenario("examples/panda-press.toml")
    r = imptune.simulate(sc)
    ratio = r.metrics["max_torque_limit_ratio"]
    assert 0.3 < ratio < 0.6  # 38.8 N m of the 87 N m limit
    tight = screen(r, SafetySpec(torque_fraction=ratio / 2), checks=("joint_torque",)).checks[0]
    assert tight.verdict == "fail" and tight.margin == pytest.approx(ratio / 2 - ratio)


def test_max_normal_force_counts_every_step():
    t = np.arange(6) * 0.1
    x = np.zeros((6, 3))
    f = np.array([0.0, 30.0, 50.0, 0.0, 400.0, 0.0])  # 400 N on a free leg
    contact = np.array([True, True, True, False, False, False])
    m = run_metrics(t, x, x, f, np.full(6, 50.0) * contact, contact, contact, 0.1)
    assert m["max_normal_force_n"] == 400.0 and m["force_peak_max_n"] == 50.0


def test_select_skips_a_failing_best_point(calibrated):
    """The search's best fails; the next point in the ranking that passes is recommended."""
    X = np.array([DEGENERATE, PAPER_OPTIMUM, INITIAL])
    f = np.array([602.0, 3366.0, 6598.0])
    sc = with_values(calibrated, {"safety.refine_evals": 0})
    sel = select(sc, X, f, None, X[0], workers=1)
    assert sel.passed and np.array_equal(sel.x, X[1]) and sel.objective == 3366.0
    assert not sel.best_report.passed and sel.replaced_best
    assert sel.rejected[0]["gains"] == list(DEGENERATE)


def test_select_reports_nothing_passing(calibrated):
    sc = with_values(calibrated, {"safety.refine_evals": 0})
    X = np.array([DEGENERATE, (0.0, 3.66, 1.26)])
    sel = select(sc, X, np.array([602.0, 700.0]), None, X[0], workers=1)
    assert not sel.passed and not sel.report.passed
    assert np.array_equal(sel.x, X[0])


def test_select_honours_the_scenarios_own_limits(calibrated):
    """A point that passes the screen but breaks a user limit is not recommended."""
    sc = with_values(calibrated, {"safety.refine_evals": 0})
    X = np.array([PAPER_OPTIMUM, INITIAL])
    sel = select(sc, X, np.array([3366.0, 6598.0]), np.array([0.5, 0.0]), X[1], workers=1)
    assert np.array_equal(sel.x, X[1])


@pytest.fixture(scope="module")
def short_task(tmp_path_factory):
    """paper-calibrated on a short run, so a tuning takes seconds."""
    sc = as_scenario("paper-calibrated")
    sc = with_values(sc, {f"task.segments[{k}].duration": 1.0 for k in range(7)})
    path = tmp_path_factory.mktemp("scen") / "short.toml"
    save_scenario(sc, path)
    return sc, path


def test_optimize_recommends_a_screened_point_or_exits_3(short_task, tmp_path, capsys):
    sc, path = short_task
    out = tmp_path / "run"
    argv = ["optimize", "-s", str(path), "--iterations", "3", "--out", str(out), "--no-progress"]
    code = main(argv)
    printed = capsys.readouterr()
    res = json.loads((out / "results.json").read_text())
    assert res["screen"] is not None and "checks" in res["screen"]
    assert res["recommended"] is res["screen"]["passed"]
    assert "safety screen:" in printed.out
    if res["recommended"]:
        assert code == 0
        r = imptune.simulate(sc, res["best_gains"])
        assert screen(r).passed
    else:
        assert code == 3 and "no searched point passes the safety screen" in printed.err
        assert "better than" not in printed.out


def test_optimize_never_calls_a_diverged_point_better(tmp_path, capsys):
    """Every candidate diverges on a 1e10 N/m plate: no improvement is claimed."""
    sc = as_scenario("paper-calibrated")
    sc = with_values(
        sc,
        {"plate.stiffness": 1e10, "safety.refine_evals": 20,
         **{f"task.segments[{k}].duration": 0.5 for k in range(7)}},
    )  # fmt: skip
    path = tmp_path / "stiff.toml"
    save_scenario(sc, path)
    argv = ["optimize", "-s", str(path), "--iterations", "1", "--out", str(tmp_path / "r")]
    code = main([*argv, "--no-progress"])
    text = capsys.readouterr().out
    assert code == 3
    assert "better than" not in text
    assert "divergence" in text and "FAIL" in text


def test_the_screen_can_be_turned_off_and_says_so(short_task, tmp_path, capsys):
    sc, _ = short_task
    off = with_values(sc, {"safety.enabled": False})
    path = tmp_path / "off.toml"
    save_scenario(off, path)
    out = tmp_path / "run"
    argv = ["optimize", "-s", str(path), "--iterations", "2", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    assert "not screened" in capsys.readouterr().out
    assert json.loads((out / "results.json").read_text())["screen"] is None


def test_compare_laws_ranks_screened_runs_and_warns(short_task, tmp_path, capsys):
    _, path = short_task
    out = tmp_path / "laws"
    argv = ["compare", "-s", str(path), "--laws", "impedance,admittance", "--seeds", "1",
            "--evals", "20", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    data = json.loads((out / "compare-laws.json").read_text())
    assert "warnings" in data and set(data["screen_of_best"]) == {"impedance", "admittance"}
    # the ranking puts laws whose runs pass the screen first
    passes = {law: sum(v) for law, v in data["feasible"].items()}
    first = data["ranking"][0]
    assert passes[first] == max(passes.values())
    for law, rep in data["screen_of_best"].items():
        if not rep["passed"]:
            assert any(w.startswith(f"{law}: NO RUN FOUND GAINS") for w in data["warnings"])


def test_metric_checks_need_no_linearisation(calibrated):
    rep = screen(imptune.simulate(calibrated, INITIAL), checks=METRIC_CHECKS)
    assert "stability" not in verdicts(rep)
    assert all(math.isfinite(c.value) or c.verdict != "pass" for c in rep.checks)


def test_a_robust_tuning_whose_worlds_diverge_is_not_recommended(tmp_path, capsys):
    """One world of [uncertainty] on a 1e10 N/m plate diverges at every gain vector."""
    sc = as_scenario("paper-calibrated")
    sc = with_values(
        sc,
        {
            **{f"task.segments[{k}].duration": 0.5 for k in range(7)},
            "uncertainty": {
                "plate": {"stiffness": {"log_uniform": [1e9, 1e10]}},
                "samples": 2,
                "reduce": "worst",
            },
        },
    )
    path = tmp_path / "worlds.toml"
    save_scenario(sc, path)
    out = tmp_path / "run"
    argv = ["optimize", "-s", str(path), "--iterations", "1", "--out", str(out), "--no-progress"]
    assert main(argv) == 3
    text = capsys.readouterr().out
    assert "worlds_divergence" in text and "better than" not in text
    res = json.loads((out / "results.json").read_text())
    checks = {c["name"]: c["verdict"] for c in res["screen"]["checks"]}
    assert checks["worlds_divergence"] == "fail" and res["recommended"] is False
