"""The lane-vectorised generic dynamics against Pinocchio, each lane at its own state.

``imptune.robot.lane_dynamics`` computes ``p, J, M, h, g`` for a block of
rollouts at once; every lane here gets a different random state, so a row
offset that mixes lanes or joints shows up as a mismatch in some lane.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from numba import njit

from imptune.robot import lane_dynamics as LD
from imptune.robot.presets import PRESETS, paper_robot
from imptune.sim import kernel as Kn
from imptune.sim.plan import _robot_data

from .pinocchio_oracle import to_pinocchio
from .test_mujoco_run import random_robot

TOL = 1e-9
LANES = LD.LANES


@njit
def _lanes(robot, n, q, qd):
    """``p, J, M, h, g`` of each lane (column of ``q``, ``qd``) from the lane kernel."""
    _, J0, M0, H0, G0, rows = Kn.dynamics_rows(n)
    Y, YD, DYN = 0, n, 2 * n
    G = DYN + rows
    w = np.zeros((G + LD.generic_rows(n)[12]) * LANES)
    for i in range(n):
        for l in range(LANES):
            w[(Y + i) * LANES + l] = q[i, l]
            w[(YD + i) * LANES + l] = qd[i, l]
    LD.dynamics(robot, n, w, G, Y, YD, DYN, J0, M0, H0, G0)
    out = np.empty((rows, LANES))
    for r in range(rows):
        for l in range(LANES):
            out[r, l] = w[(DYN + r) * LANES + l]
    return out


def _robots():
    robots = {name: make() for name, make in PRESETS.items()}
    robots["paper+armature+damping"] = paper_robot().with_changes(
        armature=np.array([0.01, 0.02, 0.03]), damping=np.array([0.5, 0.2, 0.1])
    )
    robots["random mixed revolute/prismatic"] = random_robot(3)
    try:
        import imptune

        robots["panda"] = imptune.robot_preset("panda")
        robots["ur5"] = imptune.robot_preset("ur5")
    except ImportError:  # the [robots] extra is not installed: the presets are tested elsewhere
        pass
    return robots


ROBOTS = _robots()


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_every_lane_matches_pinocchio_at_its_own_state(name):
    robot = ROBOTS[name]
    n = robot.n_joints
    model, fid = to_pinocchio(robot)
    data = model.createData()
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (n, LANES))
    qd = rng.normal(0.0, 2.0, (n, LANES))
    out = _lanes(_robot_data(robot), n, q, qd)
    P0, J0, M0, H0, G0, _ = Kn.dynamics_rows.py_func(n)
    for l in range(LANES):
        ql, qdl = q[:, l], qd[:, l]
        pin.framesForwardKinematics(model, data, ql)
        np.testing.assert_allclose(out[P0 : P0 + 3, l], data.oMf[fid].translation, atol=TOL)
        J = pin.computeFrameJacobian(model, data, ql, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
        np.testing.assert_allclose(out[J0 : J0 + 3 * n, l].reshape(3, n), J, atol=TOL)
        M = pin.crba(model, data, ql)
        M = np.triu(M) + np.triu(M, 1).T
        np.testing.assert_allclose(out[M0 : M0 + n * n, l].reshape(n, n), M, atol=TOL)
        h = pin.nle(model, data, ql, qdl) + robot.damping * qdl
        np.testing.assert_allclose(out[H0 : H0 + n, l], h, atol=TOL * max(1.0, np.abs(h).max()))
        g = pin.computeGeneralizedGravity(model, data, ql)
        np.testing.assert_allclose(out[G0 : G0 + n, l], g, atol=TOL * max(1.0, np.abs(g).max()))


def test_the_rows_do_not_overlap():
    for n in (1, 3, 7):
        rows = LD.generic_rows.py_func(n)
        assert all(b > a for a, b in itertools.pairwise(rows))
