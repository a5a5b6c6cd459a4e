"""Robot kinematics and dynamics against Pinocchio, the trace formulation and physics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from imptune.robot import lagrange_euler as le
from imptune.robot.model import RobotModel
from imptune.robot.presets import PRESETS, paper_robot

from .messages import field
from .pinocchio_oracle import to_pinocchio

TOL = 1e-9


def with_armature(robot: RobotModel) -> RobotModel:
    return robot.with_changes(armature=np.linspace(0.01, 0.03, robot.n_joints))


ROBOTS = {name: make() for name, make in PRESETS.items()}
ROBOTS["paper+armature"] = with_armature(paper_robot())
ROBOTS["paper+tilted-base"] = paper_robot().with_changes(
    base=np.block(
        [
            [pin.utils.rotate("y", 0.3), np.array([[0.1], [-0.2], [0.05]])],
            [np.zeros((1, 3)), np.ones((1, 1))],
        ]
    ),
    tool=np.array([0.05, 0.0, 0.0]),
)


def random_states(robot: RobotModel, n: int = 10, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (
            rng.uniform(-np.pi, np.pi, robot.n_joints),
            rng.normal(0, 2, robot.n_joints),
            rng.normal(0, 5, robot.n_joints),
        )


@pytest.fixture(params=sorted(ROBOTS), scope="module")
def robot_pin(request):
    robot = ROBOTS[request.param]
    model, fid = to_pinocchio(robot)
    return robot, model, model.createData(), fid


def test_kinematics_match_pinocchio(robot_pin):
    robot, model, data, fid = robot_pin
    for q, _, _ in random_states(robot):
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(robot.fk(q), data.oMf[fid].translation, atol=TOL)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(robot.jacobian(q), J, atol=TOL)


def test_dynamics_match_pinocchio(robot_pin):
    robot, model, data, _ = robot_pin
    for q, qd, qdd in random_states(robot):
        np.testing.assert_allclose(
            robot.inverse_dynamics(q, qd, qdd), pin.rnea(model, data, q, qd, qdd), atol=TOL
        )
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(robot.mass_matrix(q), M, atol=TOL)
        np.testing.assert_allclose(robot.bias_forces(q, qd), pin.nle(model, data, q, qd), atol=TOL)
        np.testing.assert_allclose(
            robot.gravity(q), pin.computeGeneralizedGravity(model, data, q), atol=TOL
        )
        tau = pin.rnea(model, data, q, qd, qdd)
        if np.linalg.cond(M) < 1e8:
            np.testing.assert_allclose(
                robot.forward_dynamics(q, qd, tau),
                pin.aba(model, data, q, qd, tau),
                atol=TOL * max(1.0, np.linalg.cond(M) * 1e-6),
            )


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_trace_formulation_matches_rnea(name):
    """The paper's Lagrange-Euler reference (eqs. 4-8) and the compiled RNEA agree."""
    robot = ROBOTS[name]
    for q, qd, qdd in random_states(robot, n=4, seed=1):
        np.testing.assert_allclose(
            le.inverse_dynamics_le(robot, q, qd, qdd),
            robot.inverse_dynamics(q, qd, qdd),
            atol=TOL,
        )
        M, _, g = le.lagrange_euler_terms(robot, q, qd)
        np.testing.assert_allclose(M, robot.mass_matrix(q), atol=TOL)
        np.testing.assert_allclose(g, robot.gravity(q), atol=TOL)
        np.testing.assert_allclose(le.end_point_le(robot, q), robot.fk(q), atol=TOL)


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_identities(name):
    """Mass-matrix columns are inverse dynamics with unit accelerations; Jacobian is d(fk)/dq."""
    robot = ROBOTS[name]
    n = robot.n_joints
    for q, qd, _ in random_states(robot, n=4, seed=2):
        h = robot.bias_forces(q, qd)
        cols = np.array([robot.inverse_dynamics(q, qd, e) - h for e in np.eye(n)]).T
        np.testing.assert_allclose(cols, robot.mass_matrix(q), atol=TOL)
        eps = 1e-6
        fd = np.array(
            [(robot.fk(q + eps * e) - robot.fk(q - eps * e)) / (2 * eps) for e in np.eye(n)]
        ).T
        np.testing.assert_allclose(robot.jacobian(q), fd, atol=1e-8)
        # Jdot qd from a finite difference of J along qd
        Jd = (robot.jacobian(q + eps * qd) - robot.jacobian(q - eps * qd)) / (2 * eps)
        np.testing.assert_allclose(robot.jacobian_dot_qd(q, qd), Jd @ qd, atol=1e-6)


def test_paper_equations_13_and_14():
    """FK and Jacobian of the paper robot equal the paper's closed forms (eqs. 13-14)."""
    robot = paper_robot()
    d1, L2, L3 = 0.2625, 1.0, 1.0
    for q, _, _ in random_states(robot, n=10, seed=3):
        t1, t2, t3 = q
        c, s = np.cos, np.sin
        r = (L2 + L3 * c(t3)) * c(t2) - L3 * s(t2) * s(t3)
        x = np.array([r * c(t1), r * s(t1), (L2 + L3 * c(t3)) * s(t2) + L3 * c(t2) * s(t3) + d1])
        np.testing.assert_allclose(robot.fk(q), x, atol=1e-12)
        rz = (L2 + L3 * c(t3)) * s(t2) + L3 * c(t2) * s(t3)
        J = np.array(
            [
                [-r * s(t1), -rz * c(t1), -(c(t2) * s(t3) + c(t3) * s(t2)) * L3 * c(t1)],
                [r * c(t1), -rz * s(t1), -(c(t2) * s(t3) + c(t3) * s(t2)) * L3 * s(t1)],
                [0.0, r, (-s(t2) * s(t3) + c(t2) * c(t3)) * L3],
            ]
        )
        np.testing.assert_allclose(robot.jacobian(q), J, atol=1e-12)


def test_paper_robot_statics():
    """Gravity torques of the stretched horizontal arm equal the hand-computed moments."""
    robot = paper_robot()
    g, m, L = 9.81, 5.0, 1.0
    tau = robot.gravity(np.array([0.3, 0.0, 0.0]))
    # joint 2 carries link 2 (COM at L/2) and link 3 (COM at 3L/2); joint 3 carries link 3
    np.testing.assert_allclose(tau, [0.0, m * g * (L / 2 + 3 * L / 2), m * g * L / 2], atol=1e-12)
    # a static end-point force F is held by tau = J^T F, and with gravity the sum
    q = np.array([0.2, 0.4, -0.9])
    F = np.array([3.0, -2.0, 50.0])
    qdd = robot.forward_dynamics(q, np.zeros(3), robot.gravity(q) - robot.jacobian(q).T @ F)
    # the arm accelerates as if pushed by -F: check with Pinocchio's external-force ABA
    pmodel, fid = to_pinocchio(robot)
    data = pmodel.createData()
    pin.framesForwardKinematics(pmodel, data, q)
    fext = [pin.Force.Zero() for _ in range(pmodel.njoints)]
    jid = pmodel.frames[fid].parentJoint
    oMj = data.oMi[jid]
    f_world_at_point = pin.Force(-F, np.cross(data.oMf[fid].translation, -F))
    fext[jid] = oMj.actInv(f_world_at_point)
    tau = robot.gravity(q)
    np.testing.assert_allclose(qdd, pin.aba(pmodel, data, q, np.zeros(3), tau, fext), atol=1e-9)


def test_slender_rods_need_link1_inertia():
    """With I1 = 0 the arm pointing straight up has a singular mass matrix (reading note 6)."""
    up = np.array([0.0, np.pi / 2, 0.0])
    slender = paper_robot(link1_radius=0.0)
    assert abs(np.linalg.det(slender.mass_matrix(up))) < 1e-12
    with pytest.raises(ValueError, match=field("forward_dynamics", "singular")):
        slender.forward_dynamics(up, np.zeros(3), np.zeros(3))
    assert np.linalg.det(paper_robot().mass_matrix(up)) > 1e-6


@pytest.mark.parametrize("name", ["paper", "puma560", "planar-2r"])
def test_energy_is_conserved_without_control(name):
    """Free motion under gravity conserves kinetic plus potential energy (RK4, 0.1 ms)."""
    robot = ROBOTS[name]
    rng = np.random.default_rng(4)
    q = rng.uniform(-1, 1, robot.n_joints)
    qd = rng.normal(0, 1, robot.n_joints)
    zero = np.zeros(robot.n_joints)

    def f(q, qd):
        return qd, robot.forward_dynamics(q, qd, zero)

    def energy(q, qd):
        return robot.kinetic_energy(q, qd) + robot.potential_energy(q)

    e0 = energy(q, qd)
    dt = 1e-4
    for _ in range(3000):
        k1 = f(q, qd)
        k2 = f(q + dt / 2 * k1[0], qd + dt / 2 * k1[1])
        k3 = f(q + dt / 2 * k2[0], qd + dt / 2 * k2[1])
        k4 = f(q + dt * k3[0], qd + dt * k3[1])
        q = q + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        qd = qd + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    assert abs(energy(q, qd) - e0) < 1e-7 * max(1.0, abs(e0))
    assert np.abs(qd).max() > 0.1  # it really moved


def test_model_validation_names_the_field():
    good = paper_robot()
    with pytest.raises(ValueError, match=field("mass", ">= 0")):
        good.with_changes(mass=np.array([5.0, -1.0, 5.0]))
    with pytest.raises(ValueError, match=field("inertia[1]", "semi-definite")):
        bad = good.inertia.copy()
        bad[1] = -np.eye(3)
        good.with_changes(inertia=bad)
    with pytest.raises(ValueError, match=field("dh", "(n, 4)", "(3, 3)")):
        good.with_changes(dh=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=field("q", "(3,)", "(4,)")):
        good.fk(np.zeros(4))
    assert not good.dh.flags.writeable


def test_paper_equation_15_is_jacobian_transpose():
    """Eq. 15 (impedance torques), with the grouping the PDF conversion lost, is J^T F."""
    robot = paper_robot()
    c, s = np.cos, np.sin
    L2 = L3 = 1.0
    rng = np.random.default_rng(5)
    for _ in range(10):
        t1, t2, t3 = q = rng.uniform(-2, 2, 3)
        Fx, Fy, Fz = F = rng.normal(size=3)
        r = (L2 + L3 * c(t3)) * c(t2) - L3 * s(t2) * s(t3)
        te1 = -r * (-Fy * c(t1) + Fx * s(t1))
        te2 = (
            (-(L2 + L3 * c(t3)) * Fx * c(t1) - Fy * L2 * s(t1) - Fy * L3 * c(t3) * s(t1)) * s(t2)
            - Fz * L3 * s(t3) * s(t2)
            - (-Fz * L2 - Fz * L3 * c(t3) + Fx * L3 * c(t1) * s(t3) + Fy * L3 * s(t1) * s(t3))
            * c(t2)
        )
        a = Fx * c(t1) + Fy * s(t1)
        te3 = -((a * c(t3) + Fz * s(t3)) * s(t2) + (a * s(t3) - Fz * c(t3)) * c(t2)) * L3
        np.testing.assert_allclose(robot.jacobian(q).T @ F, [te1, te2, te3], atol=1e-12)
