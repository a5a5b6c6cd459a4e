"""Closed-form RRR dynamics against Pinocchio, and the fast rollout against the generic one."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import imptune
from imptune.robot import closed_form_rrr as cf
from imptune.robot import kernels as RK
from imptune.robot.model import RobotModel
from imptune.robot.presets import paper_robot, planar_2r, puma560
from imptune.scenario import with_values
from imptune.sim import kernel as Kn
from imptune.sim.plan import gains_to_axes, prepare

from .pinocchio_oracle import to_pinocchio

TOL = 1e-9
PAPER_INITIAL = [238.84, 49.62, 10.66]


def random_inertia(rng: np.random.Generator, scale: float = 0.2) -> np.ndarray:
    """A full (non-diagonal) inertia tensor with principal moments in (0.01, scale)."""
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q @ np.diag(rng.uniform(0.01, scale, 3)) @ Q.T


def random_base(rng: np.random.Generator, tilt: float = 0.5) -> np.ndarray:
    base = np.eye(4)
    w = rng.normal(0, tilt, 3)
    base[:3, :3] = pin.exp3(w)
    base[:3, 3] = rng.normal(0, 0.3, 3)
    return base


def random_rrr(seed: int, general: bool = False) -> RobotModel:
    """A random arm of the paper's structure, or (``general``) any arm with alpha2 = 0.

    Full inertia tensors, COMs off every axis, armature, a tilted base, a tool
    offset in all three directions, joint offsets and an off-axis gravity.
    """
    rng = np.random.default_rng(seed)
    dh = np.zeros((3, 4))
    dh[:, 0] = [0.0, *rng.uniform(0.3, 1.2, 2)]
    dh[:, 1] = [np.pi / 2, 0.0, 0.0]
    dh[0, 2] = rng.uniform(0.1, 0.5)
    dh[:, 3] = rng.uniform(-1.0, 1.0, 3)
    if general:  # shoulder offset, joint-axis offsets, any twist of joints 1 and 3
        dh[0, 0] = rng.uniform(-0.3, 0.3)
        dh[1:, 2] = rng.uniform(-0.3, 0.3, 2)
        dh[0, 1] = rng.uniform(-np.pi, np.pi)
        dh[2, 1] = rng.uniform(-np.pi, np.pi)
    return RobotModel(
        name=f"random-rrr-{seed}",
        dh=dh,
        mass=rng.uniform(1.0, 6.0, 3),
        com=rng.normal(0, 0.2, (3, 3)),
        inertia=np.array([random_inertia(rng) for _ in range(3)]),
        gravity_vector=np.array([0.4, -0.3, -9.81]),
        armature=rng.uniform(0.0, 0.05, 3),
        base=random_base(rng),
        tool=rng.normal(0, 0.1, 3),
    )


ROBOTS = {
    "paper": paper_robot(),
    "random-rrr-0": random_rrr(0),
    "random-rrr-1": random_rrr(1),
    "general-rrr-2": random_rrr(2, general=True),
    "general-rrr-3": random_rrr(3, general=True),
}


def closed_form_terms(robot: RobotModel, q, qd):
    K = np.zeros(cf.N_CONSTANTS)
    cf.constants(robot.packed_dh, robot.base_R, robot.base_p, robot.mass, robot.com,
                 robot.inertia, robot.armature, robot.gravity_vector, robot.tool, K)  # fmt: skip
    p, J, M, c, g = np.zeros(3), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3), np.zeros(3)
    cf.terms_into(K, np.asarray(q, float), np.asarray(qd, float), p, J, M, c, g)
    return p, J, M, c, g


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_closed_form_matches_pinocchio(name):
    robot = ROBOTS[name]
    assert cf.applies(robot.packed_dh)
    model, fid = to_pinocchio(robot)
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(25):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.normal(0, 3, 3)
        p, J, M, c, g = closed_form_terms(robot, q, qd)
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(p, data.oMf[fid].translation, atol=TOL)
        Jp = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(J, Jp, atol=TOL)
        Mp = pin.crba(model, data, q)
        np.testing.assert_allclose(M, np.triu(Mp) + np.triu(Mp, 1).T, atol=TOL)
        np.testing.assert_allclose(g, pin.computeGeneralizedGravity(model, data, q), atol=TOL)
        np.testing.assert_allclose(c + g, pin.nle(model, data, q, qd), atol=TOL)
        qdd = rng.normal(0, 5, 3)
        np.testing.assert_allclose(M @ qdd + c + g, pin.rnea(model, data, q, qd, qdd), atol=TOL)


def test_structure_test():
    assert cf.applies(paper_robot().packed_dh)
    assert not cf.applies(planar_2r().packed_dh)
    assert not cf.applies(puma560().packed_dh)
    dh = paper_robot().dh.copy()
    dh[1, 1] = 0.3  # joints 2 and 3 no longer parallel: the generic path
    assert not cf.applies(paper_robot().with_changes(dh=dh).packed_dh)
    dh[1, 1] = np.pi  # anti-parallel is not handled either
    assert not cf.applies(paper_robot().with_changes(dh=dh).packed_dh)


def test_solve_matches_cholesky_and_flags_singular():
    rng = np.random.default_rng(3)
    L, x = np.zeros((3, 3)), np.zeros(3)
    for _ in range(50):
        A = rng.normal(size=(3, 3))
        M = A @ A.T + rng.uniform(1e-3, 1.0) * np.eye(3)
        b = rng.normal(size=3)
        ok, *y = cf.solve(M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2], *b)
        assert ok and RK.cholesky_solve(M, b, L, x)
        np.testing.assert_allclose(y, x, rtol=1e-10, atol=1e-12)
    # rank-deficient leading 2 x 2 block, then a rank-deficient trailing pivot
    for M in ([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
              [[2.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 1.0, 1.0]]):  # fmt: skip
        M = np.array(M)
        args = (M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2], 1.0, 1.0, 1.0)
        assert not cf.solve(*args)[0]
        assert not RK.cholesky_solve(M, np.ones(3), L, x)
    assert not cf.solve(np.nan, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0)[0]
    assert not cf.solve(1.0, 2.0, 0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0)[0]  # indefinite


def run_both(scenario, gains, steps=None):
    """Record the fast and the generic rollout of ``scenario``."""
    prepared = prepare(scenario)
    P = prepared.plan
    assert P.dynamics == Kn.CLOSED_FORM and cf.applies(P.robot.dh)
    g = gains_to_axes(gains)[0]
    out = []
    for plan in (P, P._replace(dynamics=Kn.GENERIC)):
        rec = Kn.empty_recording(prepared.robot.n_joints, prepared.n_steps)
        res = Kn.rollout(plan, g, True, rec)
        out.append((res, rec))
    return out


def assert_runs_agree(fast, generic, tol=TOL):
    (f_obj, f_status, f_steps), f_rec = fast
    (g_obj, g_status, g_steps), g_rec = generic
    assert (f_status, f_steps) == (g_status, g_steps)
    assert f_obj == pytest.approx(g_obj, rel=tol)
    np.testing.assert_allclose(f_rec.q, g_rec.q, rtol=0, atol=tol)
    np.testing.assert_allclose(f_rec.qd, g_rec.qd, rtol=0, atol=10 * tol)
    np.testing.assert_allclose(f_rec.x, g_rec.x, rtol=0, atol=tol)
    np.testing.assert_allclose(f_rec.tau, g_rec.tau, rtol=0, atol=1e3 * tol)
    np.testing.assert_allclose(f_rec.f_contact, g_rec.f_contact, rtol=0, atol=1e3 * tol)


def test_fast_path_equals_generic_on_paper_scenario():
    """The whole 14 s paper run: same trajectory, forces and objective to ~1e-9."""
    fast, generic = run_both(imptune.paper_scenario(), PAPER_INITIAL)
    assert fast[0][1] == Kn.OK and fast[0][2] == 14000
    assert_runs_agree(fast, generic)
    assert fast[1].f_contact[:, 2].max() > 40.0


def random_rrr_scenario(seed: int):
    """The paper task on a random arm of the paper's structure (custom links)."""
    rng = np.random.default_rng(seed)
    paper = imptune.paper_scenario()
    values = {
        "robot.base_rpy_deg": list(rng.uniform(-4.0, 4.0, 3)),
        "robot.base_position": list(rng.uniform(-0.05, 0.05, 3)),
        "robot.tool": list(rng.uniform(-0.03, 0.03, 3)),
        "robot.gravity": [0.2, -0.1, -9.81],
        "robot.links[0].d": 0.2625 + rng.uniform(-0.05, 0.05),
        "robot.links[1].a": 1.0 + rng.uniform(-0.1, 0.1),
        "robot.links[2].a": 1.0 + rng.uniform(-0.1, 0.1),
        "task.waypoints[4]": [-1.0, 0.9, 1.3],  # well inside every random arm's reach
        "task.unreachable": "error",
    }
    for i in range(3):
        values[f"robot.links[{i}].shape"] = "custom"
        values[f"robot.links[{i}].mass"] = float(rng.uniform(3.0, 6.0))
        values[f"robot.links[{i}].com"] = list(rng.normal(0, 0.05, 3))
        values[f"robot.links[{i}].inertia"] = random_inertia(rng, 0.5).tolist()
        values[f"robot.links[{i}].armature"] = float(rng.uniform(0.0, 0.02))
        values[f"robot.links[{i}].theta_offset_deg"] = float(rng.uniform(-10, 10))
    values["robot.links[1].com"] = [-0.5, *rng.normal(0, 0.05, 2)]
    values["robot.links[2].com"] = [-0.5, *rng.normal(0, 0.05, 2)]
    return with_values(paper, values)


@pytest.mark.parametrize(
    "seed, changes",
    [(0, {}), (1, {"simulation.integrator": "rk4", "controller.feedforward": "measured"}),
     (2, {"controller.feedforward": "gravity", "plate.model": "hunt-crossley",
          "plate.stiffness": 3e6, "plate.damping": 2.0,
          "task.force_method": "virtual-trajectory"})],
)  # fmt: skip
def test_fast_path_equals_generic_on_random_rrr(seed, changes):
    sc = with_values(random_rrr_scenario(seed), changes)
    if changes:  # shorter runs for the slower variants
        sc = with_values(sc, {f"task.segments[{k}].duration": 0.5 for k in range(7)})
    robot = prepare(sc).robot
    assert robot.base[:3, :3].round(12).tolist() != np.eye(3).tolist()
    assert np.count_nonzero(robot.inertia[2] - np.diag(np.diag(robot.inertia[2])))
    fast, generic = run_both(sc, PAPER_INITIAL)
    assert fast[0][1] == Kn.OK
    assert_runs_agree(fast, generic)
    assert fast[1].f_contact[:, 2].max() > 10.0  # the runs press on the plate


def test_fast_path_reports_divergence_like_generic():
    paper = imptune.paper_scenario()
    sc = with_values(paper, {"simulation.dt": 0.02, "plate.stiffness": 1e7})
    fast, generic = run_both(sc, [250.0, 50.0, 20.0])
    assert fast[0][1] != Kn.OK
    assert fast[0][1:] == generic[0][1:]
    assert fast[0][0] == generic[0][0]  # the penalty depends on the step count only


def test_regenerated_module_computes_the_same_values(tmp_path):
    """tools/generate_closed_form.py, run now, gives a module with the committed one's values.

    Compares numbers, not text: the regenerated ``terms`` (end point, Jacobian,
    M, Coriolis and gravity torques), ``applies`` and ``solve`` against the
    committed module on random arms and random states, each module with its
    own constants vector.
    """
    pytest.importorskip("sympy")
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location(
        "generate_closed_form", root / "tools" / "generate_closed_form.py"
    )
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    fresh_path = tmp_path / "closed_form_regenerated.py"
    fresh_path.write_text(gen.render())
    spec = importlib.util.spec_from_file_location("closed_form_regenerated", fresh_path)
    fresh = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fresh)

    def all_terms(module, robot, q, qd):
        K = np.zeros(module.N_CONSTANTS)
        module.constants.py_func(robot.packed_dh, robot.base_R, robot.base_p, robot.mass,
                                 robot.com, robot.inertia, robot.armature,
                                 robot.gravity_vector, robot.tool, K)  # fmt: skip
        return np.array(module.terms.py_func(K, *q, *qd))

    rng = np.random.default_rng(13)
    for robot in ROBOTS.values():
        for _ in range(5):
            q, qd = rng.uniform(-np.pi, np.pi, 3), rng.normal(0, 2, 3)
            want = all_terms(cf, robot, q, qd)
            got = all_terms(fresh, robot, q, qd)
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
        assert fresh.applies.py_func(robot.packed_dh) == cf.applies.py_func(robot.packed_dh)
    for other in (planar_2r(), puma560()):
        assert fresh.applies.py_func(other.packed_dh) == cf.applies.py_func(other.packed_dh)
    for _ in range(20):
        A = rng.normal(size=(3, 3))
        M = A @ A.T + 0.1 * np.eye(3)
        b = rng.normal(size=3)
        args = (M[0, 0], M[0, 1], M[0, 2], M[1, 1], M[1, 2], M[2, 2], *b)
        np.testing.assert_allclose(fresh.solve.py_func(*args), cf.solve.py_func(*args),
                                   rtol=1e-12)  # fmt: skip
