"""Redundant arms: a 7-DOF Panda pressing on a plate, with null-space posture control."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pinocchio")

import imptune
from imptune.controllers.gains import to_axes
from imptune.robot import kernels as K
from imptune.robot.redundancy import null_space_projector, posture_torque
from imptune.scenario import with_values
from imptune.sim import kernel as Kn
from imptune.sim.plan import prepare
from imptune.sim.reference import reference_rollout

from .messages import field

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "panda-press.toml"


@pytest.fixture(scope="module")
def panda():
    return imptune.robot_preset("panda")


def random_states(robot, count, seed):
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_limits.T
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.normal(size=robot.n_joints), rng.normal(size=robot.n_joints)


def compiled_null_space_torque(M, J, tau0):
    """The kernel's projector for a task Jacobian of m = 3 or 6 rows."""
    (m, n), J = J.shape, np.ascontiguousarray(J)
    out = np.zeros(n)
    ok = K.null_space_torque(
        M, J, tau0, np.zeros((n, n)), np.zeros((m, n)), np.zeros(n), np.zeros((m, m)),
        np.zeros((m, m)), np.zeros(m), out,
    )  # fmt: skip
    return ok, out


def test_null_space_torque_leaves_the_end_point_acceleration_unchanged(panda):
    """J qdd with and without the posture torque agree to rounding, at any state."""
    for q, qd, tau0 in random_states(panda, 30, seed=0):
        tau0 = 20.0 * tau0
        M, J = panda.mass_matrix(q), panda.jacobian(q)
        ok, tau_ns = compiled_null_space_torque(M, J, tau0)
        assert ok
        np.testing.assert_allclose(tau_ns, null_space_projector(M, J) @ tau0, atol=1e-11)
        base = panda.gravity(q)  # any torque: the difference is what the projector decides
        with_ns = panda.forward_dynamics(q, qd, base + tau_ns)
        without = panda.forward_dynamics(q, qd, base)
        end_point = J @ (with_ns - without)
        joints = with_ns - without
        # the joints do move (the null space is 4-dimensional) but the end point does not
        assert np.linalg.norm(joints) > 1e-2
        assert np.abs(end_point).max() < 1e-12 * max(1.0, np.abs(joints).max())


def test_the_six_row_projector_leaves_the_whole_tool_pose_unaccelerated(panda):
    """With the 6 x n ``[J_v; J_w]`` (orientation on) neither the end point nor the tool's
    rotation accelerates; the Panda keeps one null-space direction, which moves."""
    for q, qd, tau0 in random_states(panda, 30, seed=1):
        tau0 = 20.0 * tau0
        M, J6 = panda.mass_matrix(q), panda.spatial_jacobian(q)  # Pinocchio-checked
        ok, tau_ns = compiled_null_space_torque(M, J6, tau0)
        assert ok
        np.testing.assert_allclose(tau_ns, null_space_projector(M, J6) @ tau0, atol=1e-10)
        base = panda.gravity(q)
        joints = panda.forward_dynamics(q, qd, base + tau_ns) - panda.forward_dynamics(q, qd, base)
        assert np.linalg.norm(joints) > 1.0
        assert np.abs(J6 @ joints).max() < 1e-12 * max(1.0, np.abs(joints).max())
        # the 3-row projector, for comparison, turns the tool
        _, tau_3 = compiled_null_space_torque(M, J6[:3], tau0)
        turned = J6[3:] @ np.linalg.solve(M, tau_3)
        assert np.abs(turned).max() > 1e-3 * np.abs(np.linalg.solve(M, tau_3)).max()


def test_null_space_torque_is_zero_for_a_square_jacobian():
    """No null space (a 3-joint arm's end point, a 6-DOF arm's full pose): zero, exactly."""
    robot = imptune.paper_robot()
    q = np.array([0.3, 0.5, -1.0])
    ok, out = compiled_null_space_torque(robot.mass_matrix(q), robot.jacobian(q), np.ones(3))
    assert ok and np.all(out == 0.0)
    ur5 = imptune.robot_preset("ur5")
    for q, qd, tau0 in random_states(ur5, 5, seed=2):
        M, J6 = ur5.mass_matrix(q), ur5.spatial_jacobian(q)
        ok, out = compiled_null_space_torque(M, J6, tau0)
        assert ok and np.all(out == 0.0)
        assert np.all(posture_torque(M, J6, q, qd, q + 0.1, 20.0, 3.0) == 0.0)
        # what the formula gives there: zero up to rounding (N^T = I - J^T J^-T)
        assert np.abs(null_space_projector(M, J6) @ tau0).max() < 1e-9 * np.abs(tau0).max()
        # the end point alone still leaves the UR5 three directions
        ok, out = compiled_null_space_torque(M, J6[:3], tau0)
        assert ok and np.abs(out).max() > 1e-3 * np.abs(tau0).max()


@pytest.fixture(scope="module")
def example():
    return imptune.load_scenario(EXAMPLE)


def test_panda_presses_through_the_generic_kernel_with_posture_control(example):
    prepared = prepare(example)
    assert prepared.plan.dynamics == Kn.GENERIC and prepared.robot.n_joints == 7
    lo, hi = prepared.robot.position_limits.T
    assert np.all((prepared.q_d >= lo) & (prepared.q_d <= hi))  # IK from mid-range
    held = imptune.simulate(example)
    free = imptune.simulate(
        with_values(
            example, {"controller.null_space_stiffness": 0.0, "controller.null_space_damping": 0.0}
        )
    )
    assert not held.diverged
    drift = np.abs(held.q - prepared.q_d).max()
    assert drift < 0.1  # the posture holds the desired joint path ...
    assert np.abs(free.q - prepared.q_d).max() > 10 * drift  # ... which drifts without it
    assert held.objective < free.objective
    pressing = held.force_desired > 0
    assert np.median(held.normal_force[pressing]) == pytest.approx(20.0, rel=0.05)


def test_panda_kernel_with_null_space_matches_the_numpy_reference(example):
    short = with_values(
        example,
        {"task.segments[0].duration": 0.15, "task.segments[1].duration": 0.05,
         # per-axis gains all different (the example's repeat kx = ky, bx = by, ix = iy)
         "controller.gains": [800.0, 650.0, 400.0, 60.0, 52.0, 40.0, 5.0, 3.5, 2.0],
         # and per-joint posture gains
         "controller.null_space_stiffness": [20.0, 14.0, 26.0, 11.0, 17.0, 23.0, 8.0],
         "controller.null_space_damping": [3.0, 2.2, 3.8, 1.6, 2.6, 3.4, 1.2]},
    )  # fmt: skip
    prepared = prepare(short)
    gains = to_axes(short.controller.gains, "gains")[0]
    steps = 150
    ref = reference_rollout(prepared, gains, n_steps=steps)
    res = imptune.simulate(short)
    np.testing.assert_allclose(res.q[:steps], ref["q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.qd[:steps], ref["qd"], rtol=0, atol=1e-8)
    np.testing.assert_allclose(res.tau[:steps], ref["tau"], rtol=0, atol=1e-7)
    assert res.normal_force[:steps].max() > 1.0


def test_posture_torque_matches_its_definition(panda):
    q, qd, _ = next(random_states(panda, 1, seed=4))
    M, J = panda.mass_matrix(q), panda.jacobian(q)
    Kp, D, q_d = np.full(7, 20.0), np.full(7, 3.0), q + 0.1
    out = posture_torque(M, J, q, qd, q_d, Kp, D)
    Minv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ Minv @ J.T)
    N_T = np.eye(7) - J.T @ Lam @ J @ Minv
    np.testing.assert_allclose(out, N_T @ (Kp * (q_d - q) - D * qd), atol=1e-10)


def test_null_space_gains_need_one_value_per_joint(example):
    from imptune.scenario import ScenarioError

    # a preset's joints are known at load: refused there, before any planning
    named = field("controller.null_space_stiffness", "joint", "(7)")
    with pytest.raises(ScenarioError, match=named):
        with_values(example, {"controller.null_space_stiffness": [1.0, 2.0]})


def test_the_files_effort_limits_clip_the_torque_unless_the_scenario_sets_its_own(example):
    np.testing.assert_array_equal(
        prepare(example).plan.controller.torque_limit, [87, 87, 87, 87, 12, 12, 12]
    )
    own = with_values(example, {"controller.torque_limits": [50.0] * 7})
    np.testing.assert_array_equal(prepare(own).plan.controller.torque_limit, [50.0] * 7)
    assert np.all(np.isinf(prepare(imptune.paper_scenario()).plan.controller.torque_limit))


def test_joint_limits_are_reported(example):
    """The file's limits: the held posture keeps them, the drifting one passes them."""
    held = imptune.simulate(example).metrics
    assert held["time_past_position_limit_s"] == 0.0 and held["time_over_velocity_limit_s"] == 0.0
    assert 0.0 < held["max_velocity_limit_ratio"] < 1.0
    free = imptune.simulate(
        with_values(
            example, {"controller.null_space_stiffness": 0.0, "controller.null_space_damping": 0.0}
        )
    )
    m = free.metrics
    lo, hi = prepare(example).robot.position_limits.T
    excess = np.maximum(lo - free.q, free.q - hi).max()
    assert m["max_position_limit_excess_rad"] == pytest.approx(excess, rel=1e-12) and excess > 0
    assert m["time_past_position_limit_s"] > 0.1 and m["max_velocity_limit_ratio"] > 1.0
    # 30 N m: above the 26 N m pressing 20 N takes at joint 2 (a tighter limit is refused,
    # imptune.scenario.plausibility), below the 39 N m lifting off takes
    tight = imptune.simulate(with_values(example, {"controller.torque_limits": [30.0] * 7}))
    at_limit = np.any(np.abs(tight.tau) >= 30.0 * (1 - 1e-12), axis=1).sum() * 1e-3
    assert tight.metrics["time_at_torque_limit_s"] == pytest.approx(at_limit) and at_limit > 0
    paper = imptune.simulate(imptune.paper_scenario()).metrics  # D-H: no limits
    assert paper["time_past_position_limit_s"] == paper["max_velocity_limit_ratio"] == 0.0


def test_a_kernel_compiles_the_projector_for_its_row_count_only():
    """The key's last place: 3 rows, 6 with orientation, 0 without posture control or
    without a null space (a 6-DOF arm holding the full pose)."""
    press = imptune.load_scenario(EXAMPLE)
    assert Kn.kernel_key(prepare(press).plan)[-1] == 3
    pose = with_values(press, {"controller.orientation": "fixed"})
    assert Kn.kernel_key(prepare(pose).plan)[-1] == 6
    off = {"controller.null_space_stiffness": 0.0, "controller.null_space_damping": 0.0}
    assert Kn.kernel_key(prepare(with_values(press, off)).plan)[-1] == 0
    ur5 = imptune.load_scenario(EXAMPLE.parent / "ur5-tilted-plate.toml")
    plan = prepare(ur5).plan
    assert plan.controller.orientation
    assert plan.run.q0.shape[0] == 6 and Kn.kernel_key(plan)[-1] == 0
