"""Full-pose impedance: the tool frame's orientation held on SO(3) (imptune.sim.orientation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from imptune.sim import orientation as OR

from .messages import field

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_rotation_log_matches_scipy_everywhere_including_near_0_and_pi():
    """The compiled logarithm against SciPy's rotation vector (an independent implementation)."""
    rng = np.random.default_rng(1)
    rotations = list(Rotation.random(400, random_state=2))
    axes = rng.normal(size=(8, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    for angle in (0.0, 1e-12, 1e-7, 1e-3, 3.0, np.pi - 1e-6, np.pi - 1e-9):
        rotations += [Rotation.from_rotvec(angle * a) for a in axes]
    for r in rotations:
        E = r.as_matrix()
        ours = np.array(OR.rotation_log(*E.ravel()))
        np.testing.assert_allclose(ours, r.as_rotvec(), rtol=0, atol=2e-12)
        # and it is a logarithm: exp(log E) = E
        np.testing.assert_allclose(Rotation.from_rotvec(ours).as_matrix(), E, atol=1e-12)


@pytest.fixture(scope="module")
def panda():
    pytest.importorskip("pinocchio")
    import imptune

    return imptune.robot_preset("panda")


def compiled_torque(robot, q, qd, R_d, K, D, start=None):
    from imptune.robot import kernels as Kk

    n = robot.n_joints
    R, o, z = np.zeros((n + 1, 3, 3)), np.zeros((n + 1, 3)), np.zeros((n, 3))
    Kk.forward_kinematics(robot.packed_joints, robot.base_R, robot.base_p, q, R, o, z)
    out = np.zeros(n) if start is None else start.copy()
    OR.add_orientation_torque(robot.packed_joints, R, z, qd, R_d, K, D, start is not None, out)
    return out


def test_compiled_torque_matches_its_numpy_twin_and_the_6d_jacobian(panda):
    rng = np.random.default_rng(3)
    lo, hi = panda.position_limits.T
    K, D = np.array([30.0, 40.0, 5.0]), np.array([2.0, 3.0, 0.5])
    for _ in range(20):
        q, qd = rng.uniform(lo, hi), rng.normal(size=7)
        R_d = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
        R = panda.tip_pose(q)[:3, :3]
        Jw = panda.spatial_jacobian(q)[3:]  # Pinocchio-checked (test_robot_files)
        twin = OR.orientation_torque(R, Jw, qd, R_d, K, D)
        np.testing.assert_allclose(compiled_torque(panda, q, qd, R_d, K, D), twin, atol=1e-12)
        base = rng.normal(size=7)  # accumulate: added to what is there (the posture torque)
        np.testing.assert_allclose(
            compiled_torque(panda, q, qd, R_d, K, D, start=base), base + twin, atol=1e-12
        )
        # by hand: tool-frame error and moment, mapped to the world and through J_w^T
        e = Rotation.from_matrix(R.T @ R_d).as_rotvec()
        m = R @ (K * e - D * (R.T @ Jw @ qd))
        np.testing.assert_allclose(twin, Jw.T @ m, atol=1e-12)


def test_a_constant_moment_is_balanced_at_the_rotation_k_inverse_m(panda):
    """Statics: the arm at rest under an external moment ``m`` (world) settles turned by ``m / k``.

    Solved for the equilibrium joint angles (7 torque equations) independently
    of the law's derivation; with the log map the rotation is ``exp([m / k]) R_d``
    exactly, at 0.9 rad (a quaternion-vector law ``2 sin(theta / 2)`` would be 3 % off).
    """
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    R_d = panda.tip_pose(q0)[:3, :3]
    zero = np.zeros(7)
    for K, m in ((np.full(3, 20.0), np.array([0.0, 18.0, 0.0])),
                 (np.full(3, 20.0), np.array([6.0, -9.0, 12.0])),
                 (np.array([15.0, 25.0, 40.0]), np.array([5.0, 4.0, -3.0]))):  # fmt: skip

        def residual(q, K=K, m=m):
            Jw = panda.spatial_jacobian(q)[3:]
            return compiled_torque(panda, q, zero, R_d, K, zero) + Jw.T @ m

        # the moment ramped up in steps, each solve from the last: the equilibrium the
        # arm would follow (one jump could land on a singular pose, where J_w^T has a null space)
        q = q0
        for scale in np.linspace(0.1, 1.0, 10):
            sol = least_squares(lambda q, s=scale, K=K, m=m: residual(q, K, s * m), q,
                                xtol=1e-15, ftol=1e-15, gtol=1e-15)  # fmt: skip
            q = sol.x
        assert np.abs(sol.fun).max() < 1e-10
        assert np.linalg.svd(panda.spatial_jacobian(q)[3:], compute_uv=False).min() > 0.1
        R = panda.tip_pose(q)[:3, :3]
        # K e = -R^T m in the tool frame: the tool is turned by R K^-1 R^T m from R_d
        e = Rotation.from_matrix(R.T @ R_d).as_rotvec()
        np.testing.assert_allclose(K * e, -R.T @ m, atol=1e-9)
        if np.all(K == K[0]):
            predicted = Rotation.from_rotvec(m / K[0]).as_matrix() @ R_d
            np.testing.assert_allclose(R, predicted, atol=1e-9)
            assert np.linalg.norm(m / K[0]) > 0.8


@pytest.fixture(scope="module")
def press():
    pytest.importorskip("pinocchio")
    import imptune

    return imptune.load_scenario(EXAMPLES / "panda-press.toml")


def test_kernel_with_orientation_matches_the_numpy_reference(press):
    import imptune
    from imptune.controllers.gains import to_axes
    from imptune.scenario import with_values
    from imptune.sim.plan import prepare
    from imptune.sim.reference import reference_rollout

    # posture control on, damping only, and off (the orientation torque then stands alone)
    for null, null_damping in ((20.0, None), (0.0, None), (0.0, 0.0)):
        values = {
            "task.segments[0].duration": 0.15, "task.segments[1].duration": 0.05,
            "controller.orientation": "surface-normal",
            "controller.orientation_stiffness": [30.0, 40.0, 5.0],
            "controller.orientation_damping": [2.0, 3.0, 0.5],
            "controller.null_space_stiffness": null,
            # per-axis gains all different (the example's repeat kx = ky, bx = by, ix = iy)
            "controller.gains": [800.0, 650.0, 400.0, 60.0, 52.0, 40.0, 5.0, 3.5, 2.0],
        }  # fmt: skip
        if null_damping is not None:
            values["controller.null_space_damping"] = null_damping
        short = with_values(press, values)
        prepared = prepare(short)
        assert prepared.plan.controller.orientation
        assert prepared.plan.controller.null_space == (null_damping is None)
        gains = to_axes(short.controller.gains, "gains")[0]
        ref = reference_rollout(prepared, gains, n_steps=150)
        res = imptune.simulate(short)
        np.testing.assert_allclose(res.q[:150], ref["q"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.qd[:150], ref["qd"], rtol=0, atol=1e-8)
        np.testing.assert_allclose(res.tau[:150], ref["tau"], rtol=0, atol=1e-7)
        assert res.metrics["max_orientation_error_rad"] > 1e-3  # the law had work to do


def test_a_six_joint_arm_holding_the_full_pose_gets_no_posture_torque():
    """The UR5 holds all six pose coordinates: no null space is left, so posture control
    adds nothing. A scenario asking for it is refused; a plan with it anyway (the kernel
    sees only the plan) runs like the reference and like posture control off."""
    pytest.importorskip("pinocchio")
    import dataclasses

    import imptune
    from imptune.controllers.gains import to_axes
    from imptune.scenario import ScenarioError, with_values
    from imptune.sim import kernel as Kn
    from imptune.sim.plan import prepare
    from imptune.sim.reference import reference_rollout

    base = imptune.load_scenario(EXAMPLES / "ur5-tilted-plate.toml")
    short = {"task.segments[0].duration": 0.1, "task.segments[1].duration": 0.05}
    posture = {"controller.null_space_stiffness": 20.0, "controller.null_space_damping": 3.0}
    no_null_space = field("controller.null_space_stiffness", "null space", "(6)")
    with pytest.raises(ScenarioError, match=no_null_space):
        with_values(base, short | posture)
    free = prepare(with_values(base, short))
    controller = free.plan.controller._replace(
        null_space=True, null_stiffness=np.full(6, 20.0), null_damping=np.full(6, 3.0)
    )
    plan = free.plan._replace(controller=controller)
    prepared = dataclasses.replace(free, plan=plan)
    assert prepared.plan.controller.null_space and prepared.plan.controller.orientation
    gains = to_axes(base.controller.gains, "gains")[0]
    ref = reference_rollout(prepared, gains, n_steps=150)
    rec = Kn.empty_recording(6, prepared.n_steps)
    Kn.rollout(plan, gains, True, rec)
    np.testing.assert_allclose(rec.q[:150], ref["q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rec.tau[:150], ref["tau"], rtol=0, atol=1e-7)
    off = Kn.empty_recording(6, prepared.n_steps)
    Kn.rollout(free.plan, gains, True, off)
    np.testing.assert_allclose(rec.tau, off.tau, rtol=0, atol=1e-9)
    assert imptune.simulate(with_values(base, short)).metrics["max_orientation_error_rad"] > 1e-4


def posture_step(press, orientation):
    """One kernel step from a disturbed Panda pose, posture control on and off.

    Returns the start ``q0``, the posture torque the kernel applied (the
    difference of the two recorded torques, same state, same other terms),
    the difference of the joint speeds after the step (``dt M^-1 tau_null``)
    and the prepared scenario (posture on).
    """
    from imptune.scenario import with_values
    from imptune.sim import kernel as Kn
    from imptune.sim.plan import gains_to_axes, prepare

    taus, speeds = [], []
    for null in (0.0, 20.0):
        values = {"controller.orientation": orientation, "controller.null_space_stiffness": null,
                  "controller.null_space_damping": 0.0}  # fmt: skip
        if orientation != "off":
            values |= {"controller.orientation_stiffness": 30.0,
                       "controller.orientation_damping": 2.0}  # fmt: skip
        sc = with_values(press, values)
        prepared = prepare(sc)
        plan = prepared.plan
        q0 = plan.run.q0 + np.array([0.05, -0.04, 0.06, 0.03, -0.05, 0.04, 0.02])
        plan = plan._replace(run=plan.run._replace(q0=q0))
        rec = Kn.empty_recording(7, prepared.n_steps)
        Kn.rollout(plan, gains_to_axes([sc.controller.gains])[0], True, rec)
        assert np.all(np.abs(rec.tau[0]) < plan.controller.torque_limit)  # nothing clipped
        taus.append(rec.tau[0].copy())
        speeds.append(rec.qd[1] - rec.qd[0])
    return q0, taus[1] - taus[0], speeds[1] - speeds[0], prepared


@pytest.mark.parametrize("orientation", ["fixed", "off"])
def test_posture_torque_moves_neither_end_point_nor_tool_rotation_with_orientation_on(
    press, orientation
):
    """The oracle: Pinocchio's mass matrix (``crba``) and its 6-D frame Jacobian
    (``computeFrameJacobian``, LOCAL_WORLD_ALIGNED) at the tool point, of a model built
    from the same chain. With orientation on, the kernel's posture torque gives
    ``J6 M^-1 tau_null = 0`` (no end-point, no tool angular acceleration from rest,
    the 6-row projector); with it off only the end point's three rows vanish and the
    torque is the 3-row projector's, as before.
    """
    pin = pytest.importorskip("pinocchio")
    from imptune.robot.redundancy import posture_torque

    from .pinocchio_oracle import to_pinocchio

    q0, tau_null, dqd, prepared = posture_step(press, orientation)
    model, frame = to_pinocchio(prepared.robot)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    M = pin.crba(model, data, q0)
    M = np.triu(M) + np.triu(M, 1).T
    J6 = pin.computeFrameJacobian(model, data, q0, frame, pin.LOCAL_WORLD_ALIGNED)
    qdd = np.linalg.solve(M, tau_null)  # from rest: the posture torque's own acceleration
    scale = np.abs(qdd).max()
    assert scale > 1.0  # the posture does act
    # the kernel's step agrees: its speeds changed by dt M^-1 tau_null
    np.testing.assert_allclose(dqd, prepared.plan.run.dt * qdd, rtol=0, atol=1e-9 * scale)
    task = J6 @ qdd
    assert np.abs(task[:3]).max() < 1e-12 * scale  # the end point: both ways
    on = orientation != "off"
    if on:
        assert np.abs(task[3:]).max() < 1e-12 * scale  # and the tool's rotation
    else:
        assert np.abs(task[3:]).max() > 1e-2 * scale  # the 3-row projector turns the tool
    ctrl = prepared.plan.controller
    expected = posture_torque(M, J6 if on else J6[:3], q0, prepared.plan.run.qd0,
                              prepared.plan.task.q_d[0], ctrl.null_stiffness,
                              ctrl.null_damping)  # fmt: skip
    np.testing.assert_allclose(tau_null, expected, rtol=0, atol=1e-10 * np.abs(expected).max())


#: panda-press holding its start orientation (the gains of docs/robots.md's table)
HELD = {
    "controller.orientation": "fixed",
    "controller.orientation_stiffness": 50.0,
    "controller.orientation_damping": 3.0,
}


@pytest.fixture(scope="module")
def held_and_free(press):
    """panda-press simulated with the orientation held and with it off (position only)."""
    import imptune
    from imptune.scenario import with_values

    return imptune.simulate(with_values(press, HELD)), imptune.simulate(press)


def test_panda_keeps_its_orientation_while_pushing_and_drifts_without(held_and_free):
    """examples/panda-press.toml (20 N, 25 cm slide): the tool's angle from its start rotation."""
    held, free = held_and_free
    assert not held.diverged and not free.diverged
    # measured: 0.023 rad held (0.012 when the posture spring, projected with the 3-row
    # J_v only, helped hold the tool), 0.50 rad without orientation control
    assert held.metrics["max_orientation_error_rad"] < 0.03
    assert free.metrics["max_orientation_error_rad"] > 0.3
    pressing = held.force_desired > 0
    assert np.median(held.normal_force[pressing]) == pytest.approx(20.0, rel=0.05)


def test_leg_rates_difference_within_each_leg_only():
    """Two cubic legs meeting with a step in velocity and acceleration, then a hold, and
    legs of three, two and one sample. The acceleration stencils are exact for cubics (at
    the legs' ends too), so each leg's own acceleration comes back to rounding; one
    difference across a boundary would be off by about the velocity step over dt."""
    from imptune.sim.pose_path import leg_rates

    dt = 1e-3
    t = np.arange(200) * dt
    segment = np.repeat([0, 1, 2], [80, 60, 60])
    s = (t - np.array([0.0, 0.08, 0.14])[segment])[:, None]
    # per leg and joint: the coefficients of 1, s, s^2, s^3; the hold stands still
    c = np.array([[[0.1, 0.5, -2.0, 30.0], [0.0, -1.0, 3.0, 10.0]],
                  [[0.0, -0.7, 4.0, -20.0], [0.0, 2.0, -1.0, 5.0]],
                  [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]])  # fmt: skip
    c[1, :, 0] = c[0, :, 0] + c[0, :, 1] * 0.08 + c[0, :, 2] * 0.08**2 + c[0, :, 3] * 0.08**3
    c[2, :, 0] = c[1, :, 0] + c[1, :, 1] * 0.06 + c[1, :, 2] * 0.06**2 + c[1, :, 3] * 0.06**3
    k = c[segment]  # (S, joints, 4)
    q = k[..., 0] + k[..., 1] * s + k[..., 2] * s**2 + k[..., 3] * s**3
    exact_qd = k[..., 1] + 2 * k[..., 2] * s + 3 * k[..., 3] * s**2
    # the position is continuous at the cuts: no step larger than the speed allows
    assert np.abs(np.diff(q, axis=0)).max() < 1.01 * dt * np.abs(exact_qd).max()
    exact_qdd = 2 * k[..., 2] + 6 * k[..., 3] * s
    qd, qdd = leg_rates(q, segment, dt)
    np.testing.assert_allclose(qdd, exact_qdd, rtol=0, atol=1e-6)
    # central differences of a cubic err by dt^2 d3q / 6 inside, dt^2 d3q / 3 at the ends
    np.testing.assert_allclose(qd, exact_qd, rtol=0, atol=dt**2 * 6 * 30.0 / 3 * 1.01)
    np.testing.assert_allclose(qd[140:], 0.0, atol=1e-12)
    short = np.array([0.0, 1.0, 4.0, 10.0, 20.0, 30.0]) * dt  # legs of 3, 2 and 1 samples
    qd, qdd = leg_rates(short[:, None], np.array([0, 0, 0, 1, 1, 2]), dt)
    np.testing.assert_allclose(qd[:, 0], [0.0, 2.0, 4.0, 10.0, 10.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(qdd[:, 0], [2000.0, 2000.0, 2000.0, 0.0, 0.0, 0.0], atol=1e-9)


def test_the_pose_path_turns_no_waypoint_into_an_acceleration_impulse(press):
    """Assumption A7b on the joint path that holds the orientation: panda-press's ramp turns
    from sliding along y to lifting along z at t = 2 s, a velocity step. A difference across
    that waypoint would spread the step over the neighbouring samples as an acceleration of
    about step / dt (117 rad/s^2, a planned torque of 240 N m); within the legs the planned
    acceleration and torque near the corner stay those of the rest of the path (0.10 rad/s^2,
    35 N m)."""
    from imptune.scenario import with_values
    from imptune.sim.plan import prepare

    prepared = prepare(with_values(press, HELD))
    t, task = prepared.path.t, prepared.plan.task
    assert prepared.path.segment[np.searchsorted(t, 2.0 - 1e-9)] == 1  # the corner is there
    near = np.abs(t - 2.0) < 0.01
    qdd, tau = np.abs(task.qdd_d), np.abs(task.tau_d)
    assert qdd[~near].max() < 0.2
    assert qdd[near].max() < 1.5 * qdd[~near].max()
    assert tau[near].max() < 1.05 * tau[~near].max()


def test_the_held_pose_keeps_the_contact_force_at_the_corner(held_and_free):
    """The corner's impulse drove joints 1-4 into their 87 N m limits and the contact force
    fell from 19.9 to 3.0 N in one step; without it the force at t = 2.000 s is the step
    before's, as on the position-only path, and no joint reaches its torque limit."""
    held, free = held_and_free
    k = int(np.searchsorted(held.t, 2.0 - 1e-9))
    f, f_free = held.normal_force, free.normal_force
    assert f[k - 1] == pytest.approx(20.0, rel=0.05)
    assert f[k] == pytest.approx(f[k - 1], rel=0.02)
    assert f[k] == pytest.approx(f_free[k], abs=0.5)
    assert held.metrics["time_at_torque_limit_s"] == 0.0


def test_targets_and_damping_conventions(press):
    from imptune.scenario import with_values
    from imptune.sim.plan import prepare

    base = prepare(press)
    R0 = base.robot.tip_pose(base.q_d[0])[:3, :3]
    rpy = Rotation.from_matrix(R0).as_euler("xyz", degrees=True)  # extrinsic x, y, z
    given = prepare(
        with_values(
            press,
            {
                "controller.orientation": "rpy",
                "controller.orientation_rpy_deg": rpy.tolist(),
                "controller.orientation_stiffness": [4.0, 9.0, 16.0],
                "controller.orientation_damping_ratio": 0.5,
            },
        )
    )
    ctrl = given.plan.controller
    np.testing.assert_allclose(ctrl.orientation_target[0], R0, atol=1e-12)
    np.testing.assert_allclose(ctrl.orientation_damping, [2.0, 3.0, 4.0])  # 2 zeta sqrt(K)
    vertical = prepare(with_values(press, {"controller.orientation": "surface-normal"}))
    R_d = vertical.orientation_target[0]
    np.testing.assert_allclose(R_d[:, 2], [0.0, 0.0, -1.0], atol=1e-12)  # into the table
    # the desired joint path takes that rotation at every step
    errors = OR.orientation_errors(vertical.robot, vertical.q_d, vertical.orientation_target)
    assert errors.max() < 1e-8
    assert not base.plan.controller.orientation
    np.testing.assert_allclose(base.orientation_target[0], R0)  # what the metrics measure from


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (
            {"controller.orientation_rpy_deg": [0.0, 0.0, 0.0]},
            field("controller.orientation_rpy_deg", "'rpy'"),
        ),
        ({"controller.orientation": "rpy"}, field("controller.orientation_rpy_deg", "'rpy'")),
        (
            {"controller.orientation_stiffness": [1.0, 2.0]},
            field("controller.orientation_stiffness", "3", "2"),
        ),
        ({"controller.orientation": "sideways"}, field("controller.orientation", "'sideways'")),
    ],
)
def test_bad_orientation_input_names_the_field(press, values, message):
    from imptune.scenario import ScenarioError, with_values

    with pytest.raises(ScenarioError, match=message):
        with_values(press, values)
