"""Robots from description files, checked against Pinocchio built from the same file.

The oracle is Pinocchio's own model of the file, reduced to the chain with
``buildReducedModel`` (joints off the chain locked at the neutral
configuration), and its algorithms (``crba``, ``nle``, ``rnea``, ``aba``,
frame Jacobians). Our model is built by :mod:`imptune.robot.description`,
which merges the locked bodies itself, and evaluated by our kernels.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

import imptune  # noqa: E402
from imptune.robot.chain import JointChain, merge_bodies, move_body  # noqa: E402
from imptune.robot.description import (  # noqa: E402
    DESCRIPTION_PRESETS,
    build_pinocchio_model,
    example_robot_data_path,
)
from imptune.robot.model import RobotModel  # noqa: E402
from imptune.robot.presets import paper_robot, planar_2r, puma560  # noqa: E402
from imptune.scenario import ScenarioError, with_values  # noqa: E402

from .messages import field, mentions  # noqa: E402

DATA = Path(__file__).parent / "data" / "robots"
TOL = 1e-9
TOOL = np.array([0.01, -0.02, 0.05])


def reduced_oracle(full, robot: RobotModel, base: str, tip: str):
    """Pinocchio's chain model (other joints locked), its data and the tool frame id."""
    keep = {full.getJointId(n) for n in robot.joint_names}
    lock = [j for j in range(1, full.njoints) if j not in keep]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full.copy()
    fid = model.getFrameId(tip)
    fr = model.frames[fid]
    tool = pin.SE3(np.eye(3), np.asarray(robot.tool))
    tid = model.addFrame(
        pin.Frame("imptune_tool", fr.parentJoint, fid, fr.placement * tool, pin.FrameType.OP_FRAME)
    )
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    world_base = data.oMf[model.getFrameId(base)]
    return model, data, tid, world_base


def pin_q(model, q):
    """Pinocchio configuration of chain angles (unbounded joints take cos, sin)."""
    out = []
    for j in range(1, model.njoints):
        v = q[model.joints[j].idx_v]
        out += [np.cos(v), np.sin(v)] if model.joints[j].nq == 2 else [v]
    return np.array(out)


def agreement(robot: RobotModel, full, base: str, tip: str, n_states: int = 25, seed: int = 0):
    """Largest |ours - Pinocchio| of each quantity over random states (base frame)."""
    model, data, tid, wMb = reduced_oracle(full, robot, base, tip)
    bMw = wMb.inverse()
    Rbw = bMw.rotation
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.position_limits[:, 0]), robot.position_limits[:, 0], -np.pi)
    hi = np.where(np.isfinite(robot.position_limits[:, 1]), robot.position_limits[:, 1], np.pi)
    worst: dict[str, float] = {}

    def note(key, ours, theirs):
        scale = max(1.0, float(np.abs(theirs).max()))
        worst[key] = max(worst.get(key, 0.0), float(np.abs(ours - theirs).max()) / scale)

    for _ in range(n_states):
        q = rng.uniform(lo, hi)
        qd, qdd, tau = rng.normal(size=(3, robot.n_joints)) * [[2.0], [3.0], [10.0]]
        qp = pin_q(model, q)
        pin.framesForwardKinematics(model, data, qp)
        pose = bMw * data.oMf[tid]
        note("fk", robot.fk(q), pose.translation)
        note("orientation", robot.tip_pose(q)[:3, :3], pose.rotation)
        J = pin.computeFrameJacobian(model, data, qp, tid, pin.LOCAL_WORLD_ALIGNED)
        note("jacobian", robot.spatial_jacobian(q), np.vstack([Rbw @ J[:3], Rbw @ J[3:]]))
        M = pin.crba(model, data, qp)
        note("mass_matrix", robot.mass_matrix(q), np.triu(M) + np.triu(M, 1).T)
        note("bias_forces", robot.bias_forces(q, qd), pin.nle(model, data, qp, qd))
        note("gravity", robot.gravity(q), pin.computeGeneralizedGravity(model, data, qp))
        note(
            "inverse_dynamics",
            robot.inverse_dynamics(q, qd, qdd),
            pin.rnea(model, data, qp, qd, qdd),
        )
        note(
            "forward_dynamics",
            robot.forward_dynamics(q, qd, tau),
            pin.aba(model, data, qp, qd, tau),
        )
    return worst


@pytest.mark.parametrize("name", sorted(DESCRIPTION_PRESETS))
def test_presets_agree_with_pinocchio_on_random_states(name):
    relative, base, tip = DESCRIPTION_PRESETS[name]
    robot = imptune.robot_preset(name).with_changes(tool=TOOL)
    full = build_pinocchio_model(example_robot_data_path(relative))
    worst = agreement(robot, full, base, tip)
    assert max(worst.values()) < TOL, worst
    assert robot.joint_names == tuple(full.names[1 : robot.n_joints + 1])


def test_panda_and_ur5_carry_their_files_limits_and_damping():
    panda = imptune.robot_preset("panda")
    assert panda.n_joints == 7 and panda.tip_frame == "panda_hand_tcp"
    np.testing.assert_array_equal(panda.effort_limit, [87, 87, 87, 87, 12, 12, 12])
    np.testing.assert_array_equal(panda.velocity_limit, [2.175] * 4 + [2.61] * 3)
    np.testing.assert_array_equal(panda.position_limits[3], [-3.0718, -0.0698])
    np.testing.assert_array_equal(panda.damping, [0.003] * 7)
    ur5 = imptune.robot_preset("ur5")
    assert ur5.n_joints == 6 and ur5.joint_names[0] == "shoulder_pan_joint"
    np.testing.assert_array_equal(ur5.effort_limit, [150, 150, 150, 28, 28, 28])
    # the fingers (locked) ride on the hand: total mass is every link past the base
    full = build_pinocchio_model(example_robot_data_path(DESCRIPTION_PRESETS["panda"][0]))
    moving = sum(full.inertias[j].mass for j in range(1, full.njoints))
    assert panda.mass.sum() == pytest.approx(moving, rel=1e-14)


@pytest.mark.parametrize(
    "base, tip",
    [("base_link", "tcp"), ("link1", "link3"), ("base_link", "link2"), ("sensor", "tcp")],
)
def test_a_branched_urdf_with_prismatic_and_skew_joints_agrees_with_pinocchio(base, tip):
    file = DATA / "branchy.urdf"
    # the sensor is fixed to link 1, off the path to the tcp: a base there is asked for
    allow = ["base-off-path"] if base == "sensor" else []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore" if allow else "error")
        robot = imptune.load_robot(file, base=base, tip=tip, tool=TOOL, allow=allow)
    worst = agreement(robot, build_pinocchio_model(file), base, tip)
    assert max(worst.values()) < TOL, worst


def test_branched_urdf_chain_and_file_data():
    robot = imptune.load_robot(DATA / "branchy.urdf", base="base_link", tip="tcp")
    assert robot.joint_names == ("j1", "j2", "j3")
    np.testing.assert_array_equal(robot.chain.kind, [0, 0, 1])
    np.testing.assert_allclose(robot.chain.axis[1], [0.6, 0.8, 0.0])
    np.testing.assert_array_equal(robot.position_limits[1], [-np.inf, np.inf])  # continuous
    np.testing.assert_array_equal(robot.position_limits[2], [-0.1, 0.2])
    np.testing.assert_array_equal(robot.damping, [0.2, 0.0, 3.0])
    np.testing.assert_array_equal(robot.effort_limit, [40, 30, 100])
    # link 1 carries the fixed sensor and the locked side branch
    assert robot.mass[0] == pytest.approx(2.0 + 0.4 + 0.7, rel=1e-15)
    assert robot.mass[2] == pytest.approx(0.6 + 0.1, rel=1e-15)


def test_mjcf_file_agrees_with_pinocchio_and_carries_armature_damping_ranges():
    file = DATA / "arm3.xml"
    robot = imptune.load_robot(file, base="base", tip="flange", tool=TOOL)
    np.testing.assert_array_equal(robot.armature, [0.01, 0.02, 0.05])
    np.testing.assert_array_equal(robot.damping, [0.5, 0.1, 0.0])
    np.testing.assert_array_equal(robot.position_limits, [[-2, 2], [-1.5, 1.5], [-0.05, 0.1]])
    np.testing.assert_array_equal(robot.chain.kind, [0, 0, 1])
    worst = agreement(robot, build_pinocchio_model(file), "base", "flange")
    assert max(worst.values()) < TOL, worst


def dh_model_as_urdf(robot: RobotModel) -> str:
    """A URDF of a chain model, written from its placements and link data."""
    ch = robot.chain

    def text(v):
        return " ".join(repr(float(x)) for x in v)

    def origin(T):
        rpy = pin.rpy.matrixToRpy(T[:3, :3])
        return f'<origin xyz="{text(T[:3, 3])}" rpy="{text(rpy)}"/>'

    def se3(R, p):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        return T

    parts = ['<?xml version="1.0"?>', '<robot name="from_chain">', '<link name="link0"/>']
    placement = robot.base
    for i in range(robot.n_joints):
        P = se3(ch.placement_R[i], ch.placement_p[i])
        # link i's frame in the URDF is joint i's moving frame: F_{i+1} P_i^-1
        c, I = move_body(robot.com[i], robot.inertia[i], P[:3, :3], P[:3, 3])
        parts.append(
            f'<joint name="j{i + 1}" type="continuous"><parent link="link{i}"/>'
            f'<child link="link{i + 1}"/>{origin(placement)}'
            f'<axis xyz="{text(ch.axis[i])}"/></joint>'
        )
        inertia = " ".join(
            f'{k}="{float(I[a, b])!r}"'
            for k, (a, b) in zip(
                ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
                ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)),
                strict=True,
            )
        )
        parts.append(
            f'<link name="link{i + 1}"><inertial><origin xyz="{text(c)}"/>'
            f'<mass value="{float(robot.mass[i])!r}"/><inertia {inertia}/></inertial></link>'
        )
        placement = P
    parts.append(
        f'<joint name="tip_joint" type="fixed"><parent link="link{robot.n_joints}"/>'
        f'<child link="tip"/>{origin(placement)}</joint><link name="tip"/></robot>'
    )
    return "\n".join(parts)


@pytest.mark.parametrize("make", [paper_robot, planar_2r, puma560], ids=lambda f: f.__name__)
def test_dh_presets_agree_with_the_general_model_from_a_file(make, tmp_path):
    """Our D-H path and the general chain loaded from a URDF of the same arm agree."""
    dh_robot = make().with_changes(tool=TOOL)
    file = tmp_path / "arm.urdf"
    file.write_text(dh_model_as_urdf(dh_robot))
    general = imptune.load_robot(file, base="link0", tip="tip", tool=TOOL)
    assert general.dh is None and dh_robot.dh is not None
    rng = np.random.default_rng(3)
    n = dh_robot.n_joints
    for _ in range(20):
        q, qd, qdd = rng.uniform(-3, 3, (3, n))
        pairs = [
            (dh_robot.tip_pose(q), general.tip_pose(q)),
            (dh_robot.spatial_jacobian(q), general.spatial_jacobian(q)),
            (dh_robot.mass_matrix(q), general.mass_matrix(q)),
            (dh_robot.bias_forces(q, qd), general.bias_forces(q, qd)),
            (dh_robot.inverse_dynamics(q, qd, qdd), general.inverse_dynamics(q, qd, qdd)),
        ]
        for a, b in pairs:
            np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * max(1.0, np.abs(a).max()))
    # and Pinocchio from the same file agrees with both
    worst = agreement(general, build_pinocchio_model(file), "link0", "tip")
    assert max(worst.values()) < TOL, worst


def test_merge_bodies_matches_pinocchio_inertia_sum():
    rng = np.random.default_rng(5)
    total = pin.Inertia.Zero()
    masses, coms, inertias = [], [], []
    for _ in range(4):
        A = rng.normal(size=(3, 3))
        I = A @ A.T * 0.01
        m, c = rng.uniform(0.1, 3.0), rng.normal(size=3)
        total += pin.Inertia(m, c, I)
        masses.append(m)
        coms.append(c)
        inertias.append(I)
    m, c, I = merge_bodies(masses, coms, inertias)
    assert m == pytest.approx(total.mass, rel=1e-14)
    np.testing.assert_allclose(c, total.lever, rtol=0, atol=1e-14)
    np.testing.assert_allclose(I, total.inertia, rtol=0, atol=1e-13)


def test_the_paper_arm_from_a_urdf_simulates_like_the_dh_preset(tmp_path):
    """Not D-H shaped to the planner: generic kernel path, same run as the closed form."""
    from imptune.sim import kernel as Kn
    from imptune.sim.plan import prepare

    file = tmp_path / "paper.urdf"
    file.write_text(dh_model_as_urdf(paper_robot()))
    # the paper's waypoints as projected onto the RRR workspace (only D-H arms project);
    # elbow down: the numeric IK a general chain gets lands on that branch from its start
    paper = imptune.paper_scenario()
    dh_scenario = with_values(
        paper, {"task.waypoints": prepare(paper).waypoints.tolist(), "task.elbow": "down"}
    )
    urdf_scenario = with_values(
        dh_scenario, {"robot": {"file": str(file), "base_link": "link0", "tip_link": "tip"}}
    )
    assert prepare(dh_scenario).plan.dynamics == Kn.CLOSED_FORM
    assert prepare(urdf_scenario).plan.dynamics == Kn.GENERIC
    np.testing.assert_allclose(prepare(urdf_scenario).q_d, prepare(dh_scenario).q_d, atol=1e-12)
    gains = [4000.0, 60.0, 0.0]
    a, b = imptune.simulate(dh_scenario, gains), imptune.simulate(urdf_scenario, gains)
    assert not a.diverged and not b.diverged
    assert b.objective == pytest.approx(a.objective, rel=1e-8)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-8)


@pytest.mark.parametrize(
    "robot, message",
    [
        ({"file": "missing.urdf"}, field("robot.file", "missing.urdf")),
        (
            {"file": str(DATA / "arm3.xml"), "tip_link": "hand"},
            field("robot.tip_link", "unknown", "'hand'", "flange"),
        ),
        (
            {"file": str(DATA / "arm3.xml"), "base_link": "nope"},
            field("robot.base_link", "'nope'", "base, link1, link2, slider, flange"),
        ),
        (
            {"file": str(DATA / "branchy.urdf"), "base_link": "aux", "tip_link": "tcp"},
            field("robot.base_link", "'aux'", "'tcp'"),
        ),
        ({"preset": "panda", "tip_link": "panda_hand"}, field("robot", "'tip_link'", "'file'")),
        (
            {"file": str(DATA / "arm3.xml"), "preset": "ur5"},
            field("robot", "'preset'", "'links'", "'file'"),
        ),
    ],
)
def test_bad_robot_fields_are_named(robot, message):
    from imptune.scenario.build import build_robot

    with pytest.raises(ScenarioError, match=message):
        build_robot(with_values(imptune.paper_scenario(), {"robot": robot}).robot)


def test_a_relative_robot_file_is_read_from_the_scenarios_folder(tmp_path, monkeypatch):
    import shutil

    from imptune.scenario.build import build_robot
    from imptune.scenario.loader import load_scenario, save_scenario

    shutil.copy(DATA / "arm3.xml", tmp_path / "arm3.xml")
    s = with_values(
        imptune.paper_scenario(), {"robot": {"file": "arm3.xml", "tip_link": "flange"}}
    )
    save_scenario(s, tmp_path / "s.toml")
    monkeypatch.chdir(DATA.parent)  # somewhere else
    loaded = load_scenario(tmp_path / "s.toml")
    assert Path(loaded.robot.file) == (tmp_path / "arm3.xml").resolve()
    assert build_robot(loaded.robot).n_joints == 3


def test_chain_rejects_bad_axes_and_kinds():
    eye = np.tile(np.eye(3), (1, 1, 1))
    with pytest.raises(ValueError, match=field("axis", "unit vector", "[2.]")):
        JointChain(np.array([0]), [[0.0, 0.0, 2.0]], [0.0], eye, [[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match=field("kind", "0", "revolute", "1", "prismatic")):
        JointChain(np.array([2]), [[0.0, 0.0, 1.0]], [0.0], eye, [[0.0, 0.0, 0.0]])


def test_missing_robots_extra_is_named(monkeypatch):
    import importlib.metadata
    import sys

    from imptune.robot import description
    from imptune.scenario.build import build_robot

    def missing(name):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(ImportError, match=r'pip install "imptune\[robots\]"'):
        description.example_robot_data_path("panda_description/urdf/panda.urdf")
    scenario = with_values(imptune.paper_scenario(), {"robot": {"preset": "panda"}})
    with pytest.raises(ScenarioError, match=field("robot.preset", "example-robot-data")):
        build_robot(scenario.robot)
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # import fails as if not installed
    with pytest.raises(ImportError, match=mentions("Pinocchio", "not installed")):
        description.import_pinocchio()
