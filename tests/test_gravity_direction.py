"""The gravity terms of the paper's eqs. 9-11, as printed, against our G(q) for both directions.

The paper's text puts gravity along world -z (eq. 13: z up, the shoulder at
z = d1). Its expanded torques (eqs. 9-11) give joint 1, whose axis is vertical,
gravity terms: at rest (zero velocities and accelerations: the dotted theta_4..6
are accelerations, reading note 3) they are exactly G(q) for gravity along
world -y, with eq. 9's link-1 term following eq. 3's centre of mass as printed
([0 0 -d1/2] in frame 1, off the column). Both directions are structural
variants of the paper scenarios (``robot.gravity``; docs/reproduction.md).
"""

from __future__ import annotations

import numpy as np
import pytest

import imptune
from imptune.scenario import with_values
from imptune.scenario.build import build_robot

G = 9.81
DOWN_Z = [0.0, 0.0, -G]  # the paper's text
DOWN_Y = [0.0, -G, 0.0]  # the paper's equations


def printed_torques_at_rest(q, m1, m2, m3, L2, L3, d1, g=G):
    """Eqs. 9-11 term by term as printed, at zero joint velocities and accelerations.

    Every other printed term carries a joint velocity or one of the dotted
    theta_4..6 and vanishes at rest.
    """
    t1, t2, t3 = q
    tau1 = (
        -0.5 * d1 * g * m1 * np.sin(t1)
        + 0.25 * (2 * m3 + m2) * L2 * np.cos(-t2 + t1) * g
        + 0.25 * (2 * m3 + m2) * L2 * np.cos(t1 + t2) * g
        + 0.25 * L3 * np.cos(-t2 - t3 + t1) * g * m3
        + 0.25 * L3 * np.cos(t1 + t2 + t3) * g * m3
    )
    tau2 = (
        -0.25 * ((2 * m3 + m2) * L2 + L3 * np.cos(t3) * m3) * np.cos(-t2 + t1) * g
        - 0.25 * L3 * g * m3 * np.sin(-t2 + t1) * np.sin(t3)
        - 0.25 * L3 * g * m3 * np.sin(t1 + t2) * np.sin(t3)
        + 0.25 * ((2 * m3 + m2) * L2 + L3 * np.cos(t3) * m3) * np.cos(t1 + t2) * g
    )
    tau3 = -0.25 * L3 * np.cos(-t2 - t3 + t1) * g * m3 + 0.25 * L3 * np.cos(t1 + t2 + t3) * g * m3
    return np.array([tau1, tau2, tau3])


def _robot(gravity, masses=(5.0, 5.0, 5.0), printed_link1_com=False):
    sc = imptune.paper_scenario()
    values = {"robot.gravity": gravity}
    values.update({f"robot.links[{i}].mass": m for i, m in enumerate(masses)})
    robot = build_robot(with_values(sc, values).robot)
    if printed_link1_com:  # eq. 3 as printed: [0 0 -d1/2] in frame 1 (reading note 2)
        com = robot.com.copy()
        com[0] = [0.0, 0.0, -robot.dh[0, 2] / 2]
        robot = robot.with_changes(com=com)
    return robot


POSES = np.random.default_rng(12).uniform(-np.pi, np.pi, (200, 3))


@pytest.mark.parametrize("masses", [(5.0, 5.0, 5.0), (3.0, 5.0, 7.0)])
def test_printed_gravity_terms_are_G_for_gravity_along_minus_y(masses):
    d1, L2, L3 = 0.2625, 1.0, 1.0
    m1, m2, m3 = masses
    # with eq. 3's link-1 centre of mass as printed: all three joints, exactly
    robot = _robot(DOWN_Y, masses, printed_link1_com=True)
    ours = np.array([robot.gravity(q) for q in POSES])
    printed = np.array([printed_torques_at_rest(q, m1, m2, m3, L2, L3, d1) for q in POSES])
    assert np.abs(ours - printed).max() < 1e-12
    # with the column's centre of mass on its axis (our reading, note 2), joints 2
    # and 3 still match exactly and joint 1 differs by eq. 9's link-1 term alone
    robot = _robot(DOWN_Y, masses)
    ours = np.array([robot.gravity(q) for q in POSES])
    assert np.abs(ours[:, 1:] - printed[:, 1:]).max() < 1e-12
    link1_term = -0.5 * d1 * G * m1 * np.sin(POSES[:, 0])
    np.testing.assert_allclose(printed[:, 0] - ours[:, 0], link1_term, atol=1e-12)


def test_printed_gravity_terms_are_not_G_for_gravity_along_minus_z():
    m, L, d1 = 5.0, 1.0, 0.2625
    robot = _robot(DOWN_Z)
    ours = np.array([robot.gravity(q) for q in POSES])
    printed = np.array([printed_torques_at_rest(q, m, m, m, L, L, d1) for q in POSES])
    # the vertical joint 1 carries no gravity torque at all...
    assert np.abs(ours[:, 0]).max() < 1e-12
    # ...while the printed eq. 9 gives it up to ~(m2/2 + m3) L2 g + m3 L3 g / 2
    assert np.abs(printed[:, 0]).max() > 50.0
    # and joints 2-3 differ by tens of N m: -z is not what eqs. 9-11 were derived for
    assert np.abs(ours[:, 1:] - printed[:, 1:]).max() > 50.0
    # rotating the same arm's gravity from -z to -y is the only change needed
    flipped = np.array([_robot(DOWN_Y).gravity(q) for q in POSES])
    assert np.abs(flipped[:, 1:] - printed[:, 1:]).max() < 1e-12


def test_the_direction_cancels_with_gravity_feedforward_only():
    """G(q) compensation removes gravity whichever way it points; desired-path
    feed-forward does not (docs/reproduction.md: it shapes the landscape)."""
    sc = imptune.paper_scenario()
    short = {f"task.segments[{k}].duration": 0.4 for k in range(7)}
    gains = [238.84, 49.62, 10.66]
    runs = {}
    for ff in ("gravity", "desired"):
        for name, g in (("z", DOWN_Z), ("y", DOWN_Y)):
            values = {**short, "controller.feedforward": ff, "robot.gravity": g}
            runs[ff, name] = imptune.simulate(with_values(sc, values), gains)
    np.testing.assert_allclose(runs["gravity", "z"].q, runs["gravity", "y"].q, atol=1e-9)
    f_z, f_y = runs["gravity", "z"].objective, runs["gravity", "y"].objective
    assert f_z == pytest.approx(f_y, rel=1e-9)
    assert np.abs(runs["desired", "z"].q - runs["desired", "y"].q).max() > 1e-3
