"""MuJoCo as an oracle: the exported scenario runs our controller and task like our kernel.

The MJCF comes from the scenario's objects (imptune.bridges.mujoco_export) and is
compiled by MuJoCo; MuJoCo does the kinematics, dynamics, contact and
integration of the closed loop (imptune.bridges.mujoco_run). The kernel runs reuse
configurations other tests compile (the paper arm's closed form on a plane,
sphere and cylinder; the Panda of tests/test_null_space.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import imptune
from imptune.bridges.mujoco_export import (
    MIN_MOMENT,
    SURFACE_GEOM,
    TOOL_SITE,
    compile_mjcf,
    export_prepared,
    scene_xml,
)
from imptune.bridges.mujoco_run import _full_mass_matrix as full_mass_matrix
from imptune.bridges.mujoco_run import compare, run_mujoco
from imptune.cli import main
from imptune.infra.errors import InputError
from imptune.robot import lagrange_euler as le
from imptune.robot.chain import JointChain
from imptune.robot.model import RobotModel
from imptune.scenario import save_scenario, with_values
from imptune.scenario.schema import PlateSpec
from imptune.sim import kernel as Kn
from imptune.sim.plan import prepare, true_surface
from imptune.sim.reference import angular_jacobian
from tests.messages import field
from tests.test_surfaces import CYLINDER, SPHERE, curved

mujoco = pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parents[1]
PANDA = ROOT / "examples" / "panda-press.toml"
PANDA_WIPE = ROOT / "examples" / "panda-wipe.toml"
PLANE = true_surface(PlateSpec())


def random_rotation(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def random_robot(seed: int = 0) -> RobotModel:
    """Mixed revolute/prismatic joints, skew axes, offsets, armature, damping, base, tool."""
    rng = np.random.default_rng(seed)
    kind = np.array([0, 1, 0, 0, 1, 0])
    n = kind.size
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    chain = JointChain(
        kind, axis, rng.uniform(-1, 1, n), np.array([random_rotation(rng) for _ in range(n)]),
        rng.uniform(-0.3, 0.3, (n, 3)),
    )  # fmt: skip
    inertia = []
    for _ in range(n):
        R = random_rotation(rng)
        inertia.append(R @ np.diag(rng.uniform(0.01, 0.05, 3) + 0.03) @ R.T)
    base = np.eye(4)
    base[:3, :3], base[:3, 3] = random_rotation(rng), [0.1, -0.2, 0.3]
    return RobotModel(
        name="random", chain=chain, mass=rng.uniform(0.5, 3.0, n), com=rng.normal(0, 0.1, (n, 3)),
        inertia=np.array(inertia), armature=rng.uniform(0.0, 0.1, n),
        damping=rng.uniform(0.0, 0.5, n), base=base, tool=[0.02, -0.01, 0.12],
        gravity_vector=[0.3, -0.2, -9.81],
    )  # fmt: skip


def panda_robot():
    try:
        return imptune.robot_preset("panda")
    except ImportError:
        pytest.skip("example-robot-data (the robots extra) is not installed")


@pytest.mark.parametrize("which", ["random", "paper", "panda"])
def test_mujoco_compiles_our_chain_into_the_same_kinematics_and_dynamics(which):
    robot = {"random": random_robot, "paper": imptune.paper_robot, "panda": panda_robot}[which]()
    n = robot.n_joints
    rng = np.random.default_rng(1)
    qpos0 = rng.uniform(-1, 1, n)
    xml, _ = scene_xml("t", robot, PLANE, 1e-3, Kn.SEMI_IMPLICIT_EULER, qpos0, None,
                       np.full(n, np.inf))  # fmt: skip
    model = compile_mjcf(xml)
    data = mujoco.MjData(model)
    np.testing.assert_array_equal(model.qpos0, qpos0)  # the joints' ref is the reference pose
    np.testing.assert_allclose(model.dof_armature, robot.armature, rtol=1e-15)
    np.testing.assert_allclose(model.dof_damping, robot.damping, rtol=1e-15)
    np.testing.assert_allclose(model.opt.gravity, robot.gravity_vector, rtol=1e-15)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TOOL_SITE)
    J, Jr, M = np.zeros((3, n)), np.zeros((3, n)), np.zeros((n, n))
    # a zero axial moment of a slender rod is written as MIN_MOMENT (MuJoCo needs > 0)
    atol = 1e-9 + 10 * MIN_MOMENT
    for _ in range(10):
        q, qd = rng.uniform(-2, 2, n), rng.normal(size=n)
        data.qpos[:], data.qvel[:] = q, qd
        mujoco.mj_forward(model, data)
        mujoco.mj_jacSite(model, data, J, Jr, site)
        full_mass_matrix(mujoco, model, data, M)
        np.testing.assert_allclose(data.site_xpos[site], robot.fk(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(J, robot.jacobian(q), rtol=0, atol=1e-12)
        # the site's axes are the tool frame that orientation impedance acts on
        T = le.world_transforms(robot, q)
        np.testing.assert_allclose(data.site_xmat[site].reshape(3, 3), T[-1][:3, :3], atol=1e-12)
        np.testing.assert_allclose(Jr, angular_jacobian(robot, T), rtol=0, atol=1e-12)
        np.testing.assert_allclose(M, robot.mass_matrix(q), rtol=0, atol=atol)
        np.testing.assert_allclose(data.qfrc_bias, robot.bias_forces(q, qd), rtol=0, atol=atol)
        np.testing.assert_allclose(data.qfrc_passive, -robot.damping * qd, rtol=0, atol=1e-12)


def cartesian_probe() -> RobotModel:
    """Three slides along x, y, z: the tool point is the joint vector."""
    eye = np.tile(np.eye(3), (3, 1, 1))
    chain = JointChain(np.ones(3, int), np.eye(3), np.zeros(3), eye, np.zeros((3, 3)))
    return RobotModel(name="xyz", chain=chain, mass=np.ones(3), com=np.zeros((3, 3)),
                      inertia=np.tile(0.01 * np.eye(3), (3, 1, 1)))  # fmt: skip


@pytest.mark.parametrize(
    "spec",
    [
        {"point": [0.1, 0.2, 0.25], "normal": [0.2, -0.1, 1.0]},
        {"shape": "sphere", "center": [0.1, 0.0, -1.0], "radius": 1.3},
        {"shape": "cylinder", "center": [0.0, 0.4, -0.9], "axis": [1, 1, 0], "radius": 1.2},
        {"shape": "sphere", "center": [0.1, 0.0, -1.0], "radius": 1.3, "true_offset": 0.01},
    ],
    ids=["tilted-plane", "sphere", "cylinder", "offset-sphere"],
)
def test_mujoco_contact_distance_and_normal_are_our_depth_and_normal(spec):
    from imptune.sim.reference import surface_depth_normal

    surface = true_surface(PlateSpec(**spec))
    probe = cartesian_probe()
    xml, _ = scene_xml("t", probe, surface, 1e-3, Kn.SEMI_IMPLICIT_EULER, np.zeros(3), None,
                       np.full(3, np.inf))  # fmt: skip
    model = compile_mjcf(xml)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    seen = 0
    for _ in range(20):
        p = rng.uniform([-0.3, -0.3, 0.2], [0.3, 0.3, 0.32])
        depth, normal = surface_depth_normal(surface, p)
        data.qpos[:] = p
        mujoco.mj_forward(model, data)
        if depth < -1e-9:
            assert data.ncon == 0
            continue
        seen += 1
        assert data.ncon == 1
        con = data.contact[0]
        # the contact frame's normal points from geom1 to geom2
        sign = 1.0 if model.geom(con.geom1).name == SURFACE_GEOM else -1.0
        assert con.dist == pytest.approx(-depth, abs=1e-12)
        np.testing.assert_allclose(sign * con.frame[:3], normal, atol=1e-12)
    assert seen >= 3


def assert_agrees(comparison, objective_tol=0.005, force_tol=0.01):
    """The issue's tolerances: objective within 0.5 %, force peak within 1 %."""
    assert not comparison.diverged
    assert comparison.relative("objective") < objective_tol, comparison.table()
    assert comparison.relative("force_peak") < force_tol, comparison.table()
    assert comparison.relative("rms_position_error") < 1e-3, comparison.table()


@pytest.mark.parametrize("name", ["paper", "paper-calibrated"])
def test_the_paper_scenario_runs_in_mujoco_as_in_our_kernel(name):
    """The whole task: three legs pushing 50 N (first contact at t = 0), lift-off, free motion.

    paper uses the desired-path inverse dynamics, paper-calibrated gravity
    compensation from MuJoCo's own bias forces.
    """
    c = compare(name)
    assert c.steps == prepare(imptune.bundled_scenario(name)).n_steps
    assert c.ours["force_peak"] > 50.0  # it pushed
    assert_agrees(c)


def test_the_panda_scenario_runs_in_mujoco_as_in_our_kernel():
    """7 joints, null-space posture control, joint damping (applied explicitly)."""
    panda_robot()
    c = compare(imptune.load_scenario(PANDA))
    assert c.ours["force_peak"] > 20.0
    assert_agrees(c)


@pytest.mark.parametrize("law", ["variable-impedance", "admittance", "hybrid", "force-tracking"])
def test_every_law_runs_in_mujoco_as_in_our_kernel(law):
    """The paper task's first leg (0.6 s: first contact, pushing 50 N) under each other law,
    its step the kernel's own on MuJoCo's state, the force-reading laws reading MuJoCo's
    contact force at the step's start (measured: within 0.012 % in the objective, 0.0034 %
    in the force peak; a reading one step late is 2-4 % off in the peak)."""
    from imptune.scenario import scenario_from_dict
    from tests.test_controllers import paper_dict

    c = compare(scenario_from_dict(paper_dict(law=law)), duration=0.6)
    assert c.ours["force_peak"] > 40.0  # it pushed
    assert_agrees(c, objective_tol=1e-3, force_tol=5e-4)


def test_orientation_and_joint_limit_torques_run_in_mujoco_as_in_our_kernel():
    """The Panda wiping with its tool along the table's normal, joint-limit springs engaged.

    The orientation torque acts on MuJoCo's tool-site rotation and angular
    Jacobian, the limit springs on MuJoCo's joints; frictionless (the
    export's contact has no friction) and half a second.
    """
    panda_robot()
    wipe = with_values(imptune.load_scenario(PANDA_WIPE), {"plate.friction": 0.0})
    assert wipe.controller.orientation == "surface-normal"
    assert wipe.controller.null_space_stiffness > 0
    limits = {
        "controller.joint_limit_stiffness": 20.0,
        "controller.joint_limit_damping": 2.0,
        "controller.joint_limit_margin": 1.0,
        "controller.velocity_limit_damping": 1.0,
    }
    free, held = (compare(with_values(wipe, v), duration=0.5) for v in ({}, limits))
    assert_agrees(free)
    assert_agrees(held)
    # the springs acted (joint 4 comes within 1 rad of its limit): a different run
    assert held.ours["objective"] > 10 * free.ours["objective"]


@pytest.mark.parametrize(
    "surface, values",
    [
        (SPHERE, {"controller.feedforward": "measured"}),  # MuJoCo's M qdd_d + bias
        (CYLINDER, {"task.force_method": "virtual-trajectory", "plate.true_offset": 0.003}),
    ],
    ids=["sphere-measured-feedforward", "cylinder-virtual-trajectory-offset"],
)
def test_curved_surfaces_run_in_mujoco_as_in_our_kernel(surface, values):
    c = compare(with_values(curved(surface, duration=0.3), values), [238.84, 49.62, 10.66])
    assert c.ours["force_peak"] > 50.0
    assert_agrees(c)


def test_the_impedance_is_part_of_the_mapping():
    """Away from MuJoCo's impedance floor the run leaves our plate law (a check that can fail)."""
    sc = imptune.paper_scenario()
    prepared = prepare(sc)
    gains = np.repeat(sc.controller.gains, 3)
    steps = 1500  # first contact and 1.5 s of pushing
    floor = run_mujoco(prepared, gains, steps)
    scene = export_prepared(prepared, joint_damping=False, impedance=0.05)
    stiff = run_mujoco(prepared, gains, steps, scene=scene)
    ours = imptune.simulate(sc)
    w = prepared.plan.objective
    f_des = prepared.plan.task.f_des[:steps]
    ours_obj = np.sum(w.w_pos[:steps] * np.sum((ours.x_desired - ours.x)[:steps] ** 2, axis=1))
    ours_obj += np.sum(w.w_force[:steps] * (ours.normal_force[:steps] - f_des) ** 2)
    assert floor.objective == pytest.approx(ours_obj, rel=5e-4)
    assert abs(stiff.objective / ours_obj - 1) > 0.02


def test_a_scene_with_damped_joints_is_refused_by_the_run():
    panda_robot()
    prepared = prepare(imptune.load_scenario(PANDA))
    with pytest.raises(InputError, match=field("scene", "joint_damping=False")):
        run_mujoco(prepared, np.ones(9), 1, scene=export_prepared(prepared))


def test_mujoco_export_writes_a_model_mujoco_compiles(tmp_path, capsys):
    out = tmp_path / "paper.xml"
    assert main(["mujoco-export", "paper", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    model = mujoco.MjModel.from_xml_path(str(out))
    assert model.njnt == 3 and model.nu == 3 and model.opt.timestep == 1e-3
    surface = model.geom(SURFACE_GEOM)
    scene = export_prepared(prepare(imptune.paper_scenario()))
    np.testing.assert_array_equal(surface.solref, scene.contact.solref)
    assert surface.solimp[0] == 1e-4 and surface.condim == 1
    assert f"solref {scene.contact.solref[0]!r}" in printed
    # a finished file is never replaced without --overwrite
    before = out.read_text()
    assert main(["mujoco-export", "paper", "--out", str(out)]) == 2
    assert "error: --out:" in capsys.readouterr().err and out.read_text() == before


def test_mujoco_check_prints_both_side_by_side(capsys):
    assert (
        main(["mujoco-check", "paper", "--duration", "0.5", "--gains", "238.84,49.62,10.66"]) == 0
    )
    out = capsys.readouterr().out
    assert "500 steps" in out
    for label in ("objective (eq. 17)", "force peak [N]", "RMS position error [m]"):
        assert label in out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["mujoco-check", "paper", "--duration", "-1"], "error: --duration: must be > 0"),
        (["mujoco-check", "paper", "--gains", "1,2"], "error: --gains:"),
        (["mujoco-export", "paper", "--out", "model.txt"], "error: --out: expected an .xml"),
        (["mujoco-check", "nope"], "error: no bundled scenario 'nope'"),
    ],
)
def test_bad_flags_are_named(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    "values, field",
    [
        ({"plate.friction": 0.3}, "plate.friction"),
        ({"plate.model": "hunt-crossley", "plate.damping": 1.0}, "plate.model"),
        ({"simulation.integrator": "rk4"}, "simulation.integrator"),
    ],
)
def test_what_mujoco_cannot_match_is_named(values, field, tmp_path, capsys):
    path = tmp_path / "s.toml"
    save_scenario(with_values(imptune.paper_scenario(), values), path)
    assert main(["mujoco-check", str(path), "--duration", "0.01"]) == 2
    assert f"error: {field}: must be" in capsys.readouterr().err


def test_missing_mujoco_is_one_error_line(monkeypatch, capsys):
    import sys

    monkeypatch.setitem(sys.modules, "mujoco", None)  # import fails as if not installed
    assert main(["mujoco-check", "paper"]) == 2
    assert (
        'error: MuJoCo is not installed; install the mujoco extra: pip install "imptune[mujoco]"'
        in (capsys.readouterr().err)
    )


def test_a_diverging_run_is_reported_on_both_sides(capsys):
    argv = ["mujoco-check", "paper", "--gains", "1e7,0,0", "--duration", "1"]
    assert main(argv) == 1
    out = capsys.readouterr().out
    assert "note: imptune: a joint exceeded simulation.max_joint_speed" in out
    assert "note: MuJoCo: a joint exceeded simulation.max_joint_speed at step 5" in out
    # both at the same step: the same penalty
    assert "objective (eq. 17)" in out and " 0.0000%" in out.split("objective (eq. 17)")[1][:60]
