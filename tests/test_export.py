"""Export of tuned gains: each target's damping convention, round trips, the CLI."""

from __future__ import annotations

import ast
import json

import numpy as np
import pytest
import yaml

import imptune
from imptune.bridges.export import FORMATS, Gains, apparent_mass, export_gains, read_gains
from imptune.cli import main
from imptune.infra.errors import InputError
from imptune.scenario.build import build_robot, reachable_waypoints

from .messages import field, mentions

MASS = np.array([3.1, 2.4, 5.0])


def convert(gains, fmt, **kw):
    """The conversion alone: gains without a scenario are not screened, so this needs
    ``accept_unsafe`` (tests/test_export_screen.py checks the screen's refusals)."""
    return export_gains(gains, fmt, accept_unsafe=True, **kw)


# fields of Isaac Lab's OperationalSpaceControllerCfg (isaaclab/controllers/
# operational_space_cfg.py)
ISAACLAB_FIELDS = {
    "class_type", "target_types", "motion_control_axes_task", "contact_wrench_control_axes_task",
    "inertial_dynamics_decoupling", "partial_inertial_dynamics_decoupling",
    "gravity_compensation", "impedance_mode", "motion_stiffness_task",
    "motion_damping_ratio_task", "motion_stiffness_limits_task",
    "motion_damping_ratio_limits_task", "contact_wrench_stiffness_task", "nullspace_control",
    "nullspace_stiffness", "nullspace_damping_ratio",
}  # fmt: skip


def per_axis(seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate((rng.uniform(20, 300, 3), rng.uniform(1, 60, 3), np.zeros(3)))


@pytest.mark.parametrize("fmt", ["ros2-admittance", "robosuite", "isaaclab", "yaml", "json"])
def test_round_trip_returns_our_stiffness_and_damping(fmt):
    g = per_axis()
    exported = convert(g, fmt, mass=MASS)
    back = read_gains(exported.text, fmt, mass=MASS)
    np.testing.assert_allclose(back.K, g[0:3], rtol=1e-12)
    np.testing.assert_allclose(back.B, g[3:6], rtol=1e-12)


def test_plain_formats_keep_the_integral_gain():
    g = per_axis(1)
    g[6:9] = [1.5, 2.5, 3.5]
    for fmt in ("yaml", "json"):
        back = read_gains(convert(g, fmt).text, fmt)
        np.testing.assert_array_equal(back.I, g[6:9])
        assert convert(g, fmt).warnings == []


def test_conventions_reproduce_our_force_law():
    """Each target's own formula, applied to the exported numbers, gives K e + B v."""
    g = Gains.from_vector(per_axis(2))
    e, v = np.array([0.01, -0.02, 0.005]), np.array([0.3, 0.1, -0.2])
    ours = g.K * e + g.B * v
    ros = convert(g, "ros2-admittance", mass=MASS).parameters
    a = ros["admittance_controller"]["ros__parameters"]["admittance"]
    M, S, zeta = (np.array(a[k][:3]) for k in ("mass", "stiffness", "damping_ratio"))
    D = zeta * 2 * np.sqrt(M * S)  # zeta = D / (2 sqrt(M S))
    np.testing.assert_allclose(S * e + D * v, ours)
    rs = convert(g, "robosuite", mass=MASS).parameters
    kp, dr = np.array(rs["kp"]), np.array(rs["damping_ratio"])
    kd = 2 * np.sqrt(kp) * dr  # robosuite osc.py
    np.testing.assert_allclose(MASS * (kp * e + kd * v), ours)  # force = Lambda (kp e + kd v)
    il = convert(g, "isaaclab").parameters
    assert il["inertial_dynamics_decoupling"] is False
    p = np.array(il["motion_stiffness_task"][:3])
    d = 2 * np.sqrt(p) * np.array(il["motion_damping_ratio_task"][:3])  # Isaac Lab's d_gains
    np.testing.assert_allclose(p * e + d * v, ours)


def test_franka_keeps_k_and_reports_its_fixed_damping():
    critical = convert([100.0, 20.0, 0.0], "franka")  # b = 2 sqrt(k) exactly
    assert critical.parameters["translational_stiffness"] == 100.0
    assert not any("damping" in w for w in critical.warnings)
    back = read_gains(critical.text, "franka")
    np.testing.assert_allclose(back.K, 100.0)
    np.testing.assert_allclose(back.B, 20.0)
    other = convert([100.0, 40.0, 5.0], "franka")
    text = " ".join(other.warnings)
    assert "2 sqrt(K) = 20 N s/m" in text and "b = 40" in text and "integral" in text
    assert "# WARNING: franka_ros fixes the damping" in other.text
    np.testing.assert_allclose(read_gains(other.text, "franka").B, 20.0)  # franka's own
    with pytest.raises(
        InputError, match=field("gains", "translational_stiffness", "900", "0..400")
    ):
        export_gains([900.0, 60.0, 0], "franka")
    over = convert([900.0, 60.0, 0], "franka")  # accepted: said in the file
    assert "# UNSAFE: translational_stiffness = 900 N/m is outside" in over.text
    with pytest.raises(ValueError, match=mentions("translational_stiffness", "per axis")):
        convert(per_axis(), "franka")


def test_integral_gain_is_dropped_with_a_warning_in_the_file():
    g = [150.0, 30.0, 6.0]
    for fmt in ("franka", "ros2-admittance", "robosuite", "isaaclab"):
        exported = convert(g, fmt, mass=MASS)
        assert any("no integral term" in w for w in exported.warnings), fmt
        assert "no integral term" in exported.text, fmt
        assert np.all(read_gains(exported.text, fmt, mass=MASS).I == 0.0)


def test_files_are_valid_for_their_targets():
    g = per_axis(3)
    ros = yaml.safe_load(convert(g, "ros2-admittance", mass=MASS).text)
    a = ros["admittance_controller"]["ros__parameters"]["admittance"]
    assert a["selected_axes"] == [True, True, True, False, False, False]
    for key in ("mass", "stiffness", "damping_ratio"):
        assert len(a[key]) == 6
    assert min(a["mass"]) >= 0.0001 and max(a["stiffness"]) <= 1e8  # its validation bounds
    tree = ast.parse(convert(g, "isaaclab").text)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
    assert {kw.arg for kw in calls[0].keywords} <= ISAACLAB_FIELDS
    rs = json.loads(convert(g, "robosuite", mass=MASS).text)
    assert rs["type"] == "OSC_POSITION" and len(rs["kp"]) == 3
    franka = yaml.safe_load(convert([100.0, 20.0, 0.0], "franka").text)
    assert set(franka) == {"translational_stiffness", "rotational_stiffness",
                           "nullspace_stiffness"}  # fmt: skip


def test_apparent_mass_matches_pinocchio():
    pin = pytest.importorskip("pinocchio")
    from tests.pinocchio_oracle import to_pinocchio

    sc = imptune.bundled_scenario("paper-calibrated")
    robot = build_robot(sc.robot)
    model, fid = to_pinocchio(robot)
    data = model.createData()
    points, _ = reachable_waypoints(sc, robot)
    q = imptune.inverse_kinematics(robot, points[0], sc.task.elbow)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    expected = 1.0 / np.diag(J @ np.linalg.solve(M, J.T))
    np.testing.assert_allclose(apparent_mass(sc), expected, rtol=1e-9)


def test_bad_export_input_is_a_clear_error():
    with pytest.raises(InputError, match=field("format", "unknown", "'abb'", "franka")):
        export_gains([1, 1, 0], "abb")
    with pytest.raises(ValueError, match=field("format", "robosuite", "mass")):
        export_gains([1, 1, 0], "robosuite")
    with pytest.raises(InputError, match=field("mass", "positive", "[-1.0, -1.0, -1.0]")):
        export_gains([1, 1, 0], "robosuite", mass=[-1.0])
    with pytest.raises(ValueError, match=field("isaaclab", "damping ratio")):
        export_gains([0.0, 5.0, 0.0], "isaaclab")
    assert set(FORMATS) == {"franka", "ros2-admittance", "robosuite", "isaaclab", "yaml", "json"}


def test_export_cli_from_results(tmp_path, capsys):
    results = tmp_path / "results.json"
    sc = imptune.bundled_scenario("paper-calibrated")
    results.write_text(
        json.dumps(
            {
                "best_gains": [170.0] * 3 + [29.0] * 3 + [0.0] * 3,
                "objective": 4065.7,
                "feasible": True,
                "scenario": imptune.scenario.scenario_to_dict(sc),
            }
        )
    )
    out = tmp_path / "admittance.yaml"
    argv = ["export", "--results", str(results), "--format", "ros2-admittance", "--out", str(out)]
    assert main(argv) == 0
    back = read_gains(out.read_text(), "ros2-admittance")
    np.testing.assert_allclose(back.K, 170.0)
    np.testing.assert_allclose(back.B, 29.0)
    assert "feasible: True" in out.read_text()
    assert main(["export", "--gains", "100,20,1", "--format", "franka", "--accept-unsafe"]) == 0
    captured = capsys.readouterr()
    assert "translational_stiffness: 100.0" in captured.out
    assert (
        "warning: franka_ros CartesianImpedanceExampleController has no integral" in captured.err
    )
    assert main(["export", "--format", "json"]) == 2
    assert "exactly one of --results FILE or --gains" in capsys.readouterr().err
    assert main(["export", "--results", str(tmp_path / "nope.json"), "--format", "json"]) == 2
    assert "--results: no such file" in capsys.readouterr().err
    # the library names its arguments (mass, results), the command line its flags
    bad = tmp_path / "other.json"
    bad.write_text("{}")
    for argv, message in (
        (["--gains", "1,1,0", "--format", "robosuite", "--mass", "-1"], "error: --mass: expected"),
        (
            ["--gains", "1,1,0", "--format", "robosuite", "--mass", "1_0"],
            "error: --mass: expected",
        ),
        (["--results", str(bad), "--format", "json"], "error: --results: not an imptune"),
        (["--gains", "1,1,0", "--format", "json", "--out", str(tmp_path)], "is a folder"),
    ):
        assert main(["export", *argv]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (argv, err)


# per-axis gains all different (integral included), masses all different, chosen so that
# every exported number is a round figure by hand:
# zeta = b / (2 sqrt(k m)) = 40 / (2 sqrt(1600)), 15 / (2 sqrt(625)), 24 / (2 sqrt(144))
HAND_K, HAND_B, HAND_I = [400.0, 250.0, 90.0], [40.0, 15.0, 24.0], [1.5, 2.5, 3.5]
HAND_MASS = [4.0, 2.5, 1.6]
HAND_ZETA = [0.5, 0.3, 1.0]


@pytest.mark.parametrize("fmt", ["yaml", "json"])
def test_plain_formats_write_the_mass_and_damping_ratio_by_their_formula(fmt):
    exported = convert(HAND_K + HAND_B + HAND_I, fmt, mass=HAND_MASS)
    p = yaml.safe_load(exported.text) if fmt == "yaml" else json.loads(exported.text)
    assert p["stiffness"] == dict(zip("xyz", HAND_K))
    assert p["damping"] == dict(zip("xyz", HAND_B))
    assert p["integral"] == dict(zip("xyz", HAND_I))
    assert p["apparent_mass"] == dict(zip("xyz", HAND_MASS))
    for a, zeta in zip("xyz", HAND_ZETA):
        assert p["damping_ratio"][a] == pytest.approx(zeta, rel=1e-12), a
    assert p["units"] == {"stiffness": "N/m", "damping": "N s/m", "integral": "N/(m s)",
                          "mass": "kg"}  # fmt: skip
    assert p["controller"].startswith("imptune impedance: F = k (x_r - p) + b (xd_d - v)")
    # no mass, no ratio: neither is written rather than a guess
    bare = convert(HAND_K + HAND_B + HAND_I, fmt).parameters
    assert "apparent_mass" not in bare and "damping_ratio" not in bare


def test_each_target_number_by_hand():
    """ros2 admittance: M = m, S = k, zeta; robosuite: kp = k / m, zeta; Isaac Lab:
    p = k, zeta = b / (2 sqrt(k)); the rotation axes of a position-only export."""
    g = HAND_K + HAND_B + HAND_I
    a = convert(g, "ros2-admittance", mass=HAND_MASS).parameters
    a = a["admittance_controller"]["ros__parameters"]["admittance"]
    assert a["mass"] == [*HAND_MASS, 1.0, 1.0, 1.0]
    assert a["stiffness"] == [*HAND_K, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(a["damping_ratio"], [*HAND_ZETA, 1.0, 1.0, 1.0], rtol=1e-12)
    assert a["selected_axes"] == [True, True, True, False, False, False]
    rs = convert(g, "robosuite", mass=HAND_MASS).parameters
    np.testing.assert_allclose(rs["kp"], [100.0, 100.0, 56.25], rtol=1e-12)
    np.testing.assert_allclose(rs["damping_ratio"], HAND_ZETA, rtol=1e-12)
    il = convert(g, "isaaclab").parameters
    assert il["motion_stiffness_task"] == [*HAND_K, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(
        il["motion_damping_ratio_task"],
        [1.0, 15.0 / (2 * 250.0**0.5), 24.0 / (2 * 90.0**0.5), 1.0, 1.0, 1.0], rtol=1e-12,
    )  # fmt: skip
    assert il["motion_control_axes_task"] == [1, 1, 1, 0, 0, 0]


#: what each target's file fixes whatever the gains (the target's config, not a formula)
CONSTANTS = {
    "robosuite": {
        "type": "OSC_POSITION", "input_max": 1, "input_min": -1,
        "output_max": [0.05, 0.05, 0.05], "output_min": [-0.05, -0.05, -0.05],
        "impedance_mode": "fixed", "kp_limits": [0.0, 300.0], "damping_ratio_limits": [0, 10],
        "position_limits": None, "orientation_limits": None, "uncouple_pos_ori": True,
        "input_type": "delta", "input_ref_frame": "base", "interpolation": None,
        "ramp_ratio": 0.2,
    },
    "isaaclab": {
        "target_types": ["pose_abs"], "impedance_mode": "fixed",
        "inertial_dynamics_decoupling": False, "partial_inertial_dynamics_decoupling": False,
        "gravity_compensation": True, "nullspace_control": "none",
    },
}  # fmt: skip


@pytest.mark.parametrize("fmt", sorted(CONSTANTS))
def test_the_targets_fixed_settings(fmt):
    p = convert(HAND_K + HAND_B + HAND_I, fmt, mass=HAND_MASS).parameters
    for key, value in CONSTANTS[fmt].items():
        assert p[key] == value, key


def test_franka_without_a_scenario_writes_its_own_defaults():
    p = convert([100.0, 20.0, 0.0], "franka").parameters
    # franka_example_controllers' cfg/compliance_param.cfg defaults
    assert p == {"translational_stiffness": 100.0, "rotational_stiffness": 10.0,
                 "nullspace_stiffness": 0.5}  # fmt: skip


PASSING = {"passed": True, "checks": [{"name": "given", "verdict": "pass", "detail": "test"}]}


@pytest.fixture(scope="module")
def wipe_per_axis():
    """panda-wipe (orientation on, posture control) with every simulated gain different."""
    from imptune.scenario import with_values

    sc = imptune.load_scenario("examples/panda-wipe.toml")
    return with_values(sc, {
        "controller.orientation_stiffness": [30.0, 40.0, 5.0],
        "controller.orientation_damping": None,
        "controller.orientation_damping_ratio": 0.7,
        "controller.null_space_stiffness": [10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 22.0],
        "controller.null_space_damping": [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0],
    })  # fmt: skip


@pytest.mark.parametrize("fmt", ["yaml", "json"])
def test_plain_formats_write_what_the_run_simulated(wipe_per_axis, fmt):
    exported = export_gains(HAND_K + HAND_B + HAND_I, fmt, scenario=wipe_per_axis,
                            screen=PASSING)  # fmt: skip
    p = yaml.safe_load(exported.text) if fmt == "yaml" else json.loads(exported.text)
    s = p["simulated"]
    assert s["orientation"] == "surface-normal"
    assert s["orientation_stiffness"] == [30.0, 40.0, 5.0]
    # no damping given: the scenario's own rule 2 zeta sqrt(K), zeta = 0.7
    np.testing.assert_allclose(
        s["orientation_damping"], [1.4 * 30**0.5, 1.4 * 40**0.5, 1.4 * 5**0.5], rtol=1e-12
    )
    assert s["null_space_stiffness"] == [10.0, 12.0, 14.0, 16.0, 18.0, 20.0, 22.0]
    assert s["null_space_damping"] == [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
    # the apparent mass is the scenario's, and the ratio follows it
    m = apparent_mass(wipe_per_axis)
    np.testing.assert_allclose(list(p["apparent_mass"].values()), m, rtol=1e-12)
    zeta = np.array(HAND_B) / (2 * np.sqrt(np.array(HAND_K) * m))
    np.testing.assert_allclose(list(p["damping_ratio"].values()), zeta, rtol=1e-12)


def test_the_header_reports_the_gains_and_mass_it_converted():
    """The notes (comments, or ``imptune.notes`` in JSON) carry the numbers as given."""
    g = HAND_K + HAND_B + HAND_I
    meta = json.loads(convert(g, "robosuite", mass=HAND_MASS).text)["imptune"]
    assert "apparent end-point mass x, y, z = 4, 2.5, 1.6 kg (given by --mass)" in meta["notes"]
    ours = "our gains: k = 400, 250, 90 N/m; b = 40, 15, 24 N s/m; i = 1.5, 2.5, 3.5 N/(m s)"
    assert ours in meta["notes"]
    assert (
        len(meta["warnings"]) == 1
        and "i = 1.5, 2.5, 3.5 N/(m s) is dropped" in (meta["warnings"][0])
    )
    assert meta["unsafe"][0].startswith("the gains are not screened")
    assert meta["run_warnings"] == [] and meta["screen"] is None and meta["feasible"] is None
    text = convert(g, "yaml", mass=HAND_MASS).text
    assert f"# {ours}\n" in text


def test_the_warnings_and_refusals_carry_their_numbers():
    # robosuite's kp over its default limits, to 4 decimals: 1000 / 3 = 333.3333
    rs = convert([1000.0, 60.0, 0.0], "robosuite", mass=[3.0, 4.0, 5.0])
    assert any("kp = [333.3333, 250.0, 200.0] exceeds" in w for w in rs.warnings)
    # franka's range: dynamic_reconfigure would clamp 900 N/m to the top of 0..400
    with pytest.raises(InputError, match=field("gains", "900", "400")):
        export_gains([900.0, 60.0, 0.0], "franka")
    # isotropic: one value per gain for x, y and z (any difference is not)
    assert Gains.from_vector([100.0, 20.0, 1.0]).isotropic
    assert not Gains.from_vector([100.0] * 3 + [10.0, 11.0, 10.0] + [1.0] * 3).isotropic


@pytest.mark.parametrize(
    ("stiffness", "damping", "acts"), [(5.0, 0.0, True), (0.0, 2.0, True), (0.0, 0.0, False)]
)
def test_posture_control_is_said_when_either_gain_acts(stiffness, damping, acts):
    """A null-space spring or damper alone is posture control the admittance cannot carry."""
    from imptune.scenario import with_values

    sc = with_values(imptune.load_scenario("examples/panda-press.toml"), {
        "controller.null_space_stiffness": stiffness, "controller.null_space_damping": damping,
    })  # fmt: skip
    exported = export_gains([400.0, 40.0, 0.0], "ros2-admittance", scenario=sc, screen=PASSING)
    said = any("no null-space posture control" in w for w in exported.warnings)
    assert said is acts


def test_the_apparent_mass_with_orientation_on_is_taken_on_the_simulated_joint_path(
    wipe_per_axis,
):
    """With orientation control on, the pose at the contact waypoint is the desired joint
    path's there (it turns the tool as simulated), not a position-only inverse kinematics."""
    from imptune.sim.plan import prepare

    sc = wipe_per_axis
    prepared = prepare(sc)
    first = next(k for k, seg in enumerate(sc.task.segments) if seg.contact)
    t = sum(seg.duration for seg in sc.task.segments[:first])
    q = prepared.q_d[int(np.argmin(np.abs(prepared.path.t - t)))]
    J, M = prepared.robot.jacobian(q), prepared.robot.mass_matrix(q)
    expected = 1.0 / np.diag(J @ np.linalg.inv(M) @ J.T)
    np.testing.assert_allclose(apparent_mass(sc), expected, rtol=1e-10)
    W = prepared.robot.spatial_jacobian(q)[3:]
    from imptune.bridges.export import apparent_inertia

    np.testing.assert_allclose(apparent_inertia(sc), 1.0 / np.diag(W @ np.linalg.inv(M) @ W.T),
                               rtol=1e-10)  # fmt: skip
