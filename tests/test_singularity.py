"""Singular passes: manipulability and elbow flips, as metrics, limits and warnings."""

from __future__ import annotations

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.robot.presets import paper_robot, planar_2r, puma560
from imptune.robot.singularity import (
    elbow_flips,
    elbow_joint,
    manipulability,
    max_manipulability,
    position_jacobians,
)
from imptune.scenario import with_values
from imptune.scenario.schema import ConstraintSpec
from imptune.sim.metrics import SINGULAR_FRACTION, singularity_warnings
from imptune.tuning.evaluators import evaluate_constrained


@pytest.mark.parametrize("make", [paper_robot, planar_2r, puma560])
def test_batched_jacobians_equal_the_models_one_pose_jacobian(make):
    robot = make()
    q = np.random.default_rng(3).uniform(-np.pi, np.pi, (50, robot.n_joints))
    J = position_jacobians(robot, q)
    expected = np.array([robot.jacobian(x) for x in q])
    np.testing.assert_allclose(J, expected, atol=1e-13)
    w = manipulability(robot, q)
    gram = J @ J.transpose(0, 2, 1) if robot.n_joints >= 3 else J.transpose(0, 2, 1) @ J
    np.testing.assert_allclose(w, np.sqrt(np.clip(np.linalg.det(gram), 0, None)), atol=1e-10)


def test_the_rrr_closed_form_equals_the_jacobian_determinant():
    """The RRR fast path against sqrt(det(J J^T)) of the batched Jacobians, with
    joint offsets, a tool offset along the forearm, unequal links and a tilted base."""
    base = np.eye(4)
    c, s = np.cos(0.4), np.sin(0.4)
    base[:3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]
    base[:3, 3] = [0.1, -0.2, 0.3]
    robot = paper_robot().with_changes(
        dh=np.array([[0.0, np.pi / 2, 0.3, 0.2], [0.9, 0.0, 0.0, -0.3], [0.7, 0.0, 0.0, 0.5]]),
        tool=np.array([0.15, 0.0, 0.0]),
        base=base,
    )
    q = np.random.default_rng(5).uniform(-np.pi, np.pi, (300, 3))
    J = position_jacobians(robot, q)
    generic = np.sqrt(np.clip(np.linalg.det(J @ J.transpose(0, 2, 1)), 0, None))
    np.testing.assert_allclose(manipulability(robot, q), generic, atol=1e-12)


def test_manipulability_of_the_paper_arm_is_the_closed_form():
    """|det J| = L2 L3 |sin q3| rho for the RRR arm (rho: distance from the joint-1 axis)."""
    robot = paper_robot()
    q = np.random.default_rng(4).uniform(-np.pi, np.pi, (200, 3))
    rho = np.abs(np.cos(q[:, 1]) + np.cos(q[:, 1] + q[:, 2]))  # L2 = L3 = 1
    np.testing.assert_allclose(manipulability(robot, q), np.abs(np.sin(q[:, 2])) * rho, atol=1e-12)
    # the stretched arm and the end point on the joint-1 axis are singular
    assert manipulability(robot, np.array([[0.3, 0.4, 0.0], [0.0, np.pi / 2, 0.0]])) == (
        pytest.approx([0.0, 0.0], abs=1e-15)
    )
    # max of 4 sin(s) cos^2(s) at sin(s) = 1/sqrt(3), s = q3/2: 8 / (3 sqrt(3))
    assert max_manipulability(robot, samples=256) == pytest.approx(8 / (3 * np.sqrt(3)), rel=1e-3)


def test_elbow_flips_count_sign_changes_of_the_elbow_angle():
    robot = paper_robot()
    assert elbow_joint(robot) == 2 and elbow_joint(puma560()) == 2
    assert elbow_joint(planar_2r()) == 1
    q3 = np.array([-0.3, -0.1, 0.0, 0.2, 0.1, -0.05, -0.2, 0.0, -0.1, -3.0, -3.3])
    q = np.column_stack([np.zeros_like(q3), np.ones_like(q3), q3])
    # -0.1 -> 0 -> 0.2 (1), 0.1 -> -0.05 (2), -0.2 -> 0 -> -0.1 (touch, none),
    # -3.0 -> -3.3 (3: through the folded pose)
    assert elbow_flips(robot, q) == 3
    assert elbow_flips(robot, q[:1]) == 0


def test_a_description_files_elbow_is_the_joint_named_so_or_none():
    ur5, panda = imptune.robot_preset("ur5"), imptune.robot_preset("panda")
    assert elbow_joint(ur5) == 2 and ur5.joint_names[2] == "elbow_joint"
    # the Panda names no elbow: its joint 3 (an upper-arm roll) swinging through
    # zero is no flip, and nothing else is counted as one
    assert elbow_joint(panda) is None
    q = np.zeros((3, 7))
    q[:, 2] = [-0.1, 0.1, -0.1]
    q[:, 3] = -1.5
    assert elbow_flips(panda, q) == 0
    q3 = np.column_stack([np.zeros(3), np.zeros(3), [-0.1, 0.1, -0.1], np.zeros((3, 3))])
    assert elbow_flips(ur5, q3) == 2


def test_metrics_and_warnings_follow_the_recorded_joints():
    sc = imptune.paper_scenario()
    sc = with_values(sc, {f"task.segments[{k}].duration": 0.5 for k in range(7)})
    r = imptune.simulate(sc, [238.84, 49.62, 10.66])
    robot = paper_robot()
    # the metrics are the functions of the recorded joints
    assert r.metrics["min_manipulability"] == manipulability(robot, r.q).min()
    assert r.metrics["elbow_flips"] == elbow_flips(robot, r.q)
    assert r.metrics["min_manipulability"] > 0
    # whatever this run does, the warnings follow the stated rule
    w_max = max_manipulability(robot)
    near = r.metrics["elbow_flips"] > 0 or r.metrics["min_manipulability"] < (
        SINGULAR_FRACTION * w_max
    )
    assert bool(r.warnings) == near
    # a hand-made pass through the stretched pose: both warnings
    texts = singularity_warnings({"min_manipulability": 1e-4, "elbow_flips": 1.0}, robot)
    assert len(texts) == 2 and "flipped 1 time" in texts[0] and "5 %" in texts[1]
    assert singularity_warnings({"min_manipulability": 0.5, "elbow_flips": 0.0}, robot) == []


def test_simulate_prints_the_singularity_warning(capsys, tmp_path):
    # the paper's optimum on the calibrated scenario overshoots the projected
    # point 5 (1 cm inside the reach) and flips the elbow
    r = imptune.simulate("paper-calibrated", [79.17, 32.41, 6.65])
    assert r.metrics["elbow_flips"] >= 1
    assert any("elbow flipped" in w for w in r.warnings)
    assert r.to_dict()["warnings"] == r.warnings
    code = main(
        ["simulate", "-s", "paper-calibrated", "--gains", "79.17,32.41,6.65", "--no-figures",
         "-o", str(tmp_path / "sim")]
    )  # fmt: skip
    assert code == 0
    assert "warning: the elbow flipped" in capsys.readouterr().out


def test_singularity_metrics_are_constraint_metrics():
    sc = imptune.bundled_scenario("paper-calibrated")
    limited = sc.model_copy(
        update={
            "objective": sc.objective.model_copy(
                update={
                    "constraints": [
                        ConstraintSpec(metric="elbow_flips", max=0.0, scale=1.0)
                    ]
                }
            )
        }
    )  # fmt: skip
    X = np.array([[79.17, 32.41, 6.65]])
    e = evaluate_constrained(limited, X)
    flips = imptune.simulate(sc, X[0]).metrics["elbow_flips"]
    assert e.violation[0] == pytest.approx(flips) and flips >= 1
