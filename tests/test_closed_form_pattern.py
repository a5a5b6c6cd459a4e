"""The closed form compiled for a robot's zero coefficients against the general one."""

from __future__ import annotations

import ast

import numpy as np
import pytest
from numba import njit

import imptune
from imptune.robot import closed_form_pattern as CFP
from imptune.robot import closed_form_rrr as CF
from imptune.robot.presets import paper_robot
from imptune.sim import kernel as Kn
from imptune.sim.plan import prepare

general = njit(CF.terms.py_func)


def _coefficients(robot) -> np.ndarray:
    from imptune.sim.plan import _robot_data, closed_form_constants

    return closed_form_constants(_robot_data(robot))


TILTED = np.eye(4)
TILTED[:3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.8, -0.6], [0.0, 0.6, 0.8]]
TILTED[:3, 3] = [0.1, 0.0, 0.2]
ROBOTS = {
    "paper": paper_robot(),
    # a tilted base, a tool offset and armature: other coefficients become nonzero
    "paper, tilted base and tool": paper_robot().with_changes(
        base=TILTED, tool=np.array([0.03, 0.0, 0.01]), armature=np.array([0.01, 0.02, 0.0])
    ),
}


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_specialised_terms_equal_the_general_ones_to_rounding(name):
    K = _coefficients(ROBOTS[name])
    pattern = CFP.zero_pattern(K)
    zeros = np.flatnonzero(K == 0.0)
    assert zeros.size > 10  # structural zeros to drop
    assert sorted(CFP._zeros_of(pattern)) == zeros.tolist()
    special = njit(CFP.specialised_terms(pattern))
    rng = np.random.default_rng(1)
    for q, qd in zip(rng.uniform(-4, 4, (50, 3)), rng.normal(0, 3, (50, 3)), strict=True):
        a = np.array(general(K, *q, *qd))
        b = np.array(special(pattern, K, *q, *qd))
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13 * np.abs(a).max())


def test_the_dropped_coefficients_are_not_read():
    K = _coefficients(paper_robot())
    pattern = CFP.zero_pattern(K)

    def read(source):
        nodes = ast.walk(ast.parse(source))
        return {n.slice.value for n in nodes if isinstance(n, ast.Subscript) and n.value.id == "K"}

    everything = read(CFP.specialised_source(CFP.NO_ZEROS))
    assert everything == set(range(CF.N_CONSTANTS))
    kept = read(CFP.specialised_source(pattern))
    assert kept == everything - set(np.flatnonzero(K == 0.0).tolist())


def test_the_zero_pattern_is_part_of_the_kernel_key():
    plan = prepare(imptune.paper_scenario()).plan
    other = plan._replace(closed_form=plan.closed_form + 1.0)  # no zeros at all
    pattern = 6  # the key's place of the zero pattern
    assert Kn.kernel_key(plan)[pattern] == CFP.zero_pattern(plan.closed_form) != CFP.NO_ZEROS
    assert Kn.kernel_key(other)[pattern] == CFP.NO_ZEROS
