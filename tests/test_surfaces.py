"""Curved surfaces and a misplaced surface: geometry, kernel against reference, statics.

The oracles: the closest point of a sphere or cylinder lies on the radial
line (written here from that definition), finite differences of the
projected path, the NumPy reference step, and the static balance of an arm
pressing with eq. 16's feed-forward and no integral gain, ``K (z - d) - F +
k z = 0`` along the normal, whose plate force is ``k (F + K d) / (K + k)``
for a surface ``d`` further out than planned.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import imptune
from imptune.scenario import ScenarioError, scenario_from_dict, scenario_to_dict, with_values
from imptune.scenario.schema import PlateSpec
from imptune.scenario.surfaces import depth_normal, project

from .messages import field
from .test_kernel_vs_reference import assert_matches_reference

R = 2.0
SPHERE = {"shape": "sphere", "center": [0.8, 0.8, 0.25 - R], "radius": R}
CYLINDER = {"shape": "cylinder", "center": [0.0, 0.8, 0.25 - R], "axis": [1, 0, 0], "radius": R}


def on(surface: dict, x: float, y: float) -> list[float]:
    """The point of the surface above (x, y)."""
    c = np.array(surface["center"])
    if surface["shape"] == "sphere":
        h = math.sqrt(R**2 - (x - c[0]) ** 2 - (y - c[1]) ** 2)
    else:
        h = math.sqrt(R**2 - (y - c[1]) ** 2)
    return [x, y, c[2] + h]


def curved(surface: dict, duration: float = 0.05, **plate) -> imptune.Scenario:
    """The paper arm sliding over ``surface`` at 50 N, then lifting off."""
    d = scenario_to_dict(imptune.paper_scenario())
    d.pop("plate")
    d["surface"] = dict(surface, **plate)
    a, b = on(surface, 0.3, 1.2), on(surface, 1.2, 0.4)
    d["task"] = dict(
        d["task"],
        waypoints=[a, b, [b[0], b[1], b[2] + 0.2]],
        segments=[{"duration": duration, "contact": True, "force": 50.0}, {"duration": duration}],
    )
    return scenario_from_dict(d)


@pytest.mark.parametrize("surface", [SPHERE, CYLINDER], ids=["sphere", "cylinder"])
def test_depth_and_normal_follow_the_radial_line(surface):
    spec = PlateSpec(**surface)
    x = np.array([[0.1, 0.5, 0.4], [1.5, 1.1, -0.3]])
    depth, n = depth_normal(spec, x)
    r = x - np.array(surface["center"])
    if surface["shape"] == "cylinder":
        r[:, 0] = 0.0  # the axis is x
    rho = np.linalg.norm(r, axis=1)
    np.testing.assert_allclose(depth, R - rho, rtol=0, atol=1e-15)
    np.testing.assert_allclose(n, r / rho[:, None], rtol=0, atol=1e-15)


@pytest.mark.parametrize("surface", [SPHERE, CYLINDER], ids=["sphere", "cylinder"])
def test_projected_path_lies_on_the_surface_and_moves_along_it(surface):
    spec = PlateSpec(**surface)
    dt = 1e-4
    t = np.arange(0.0, 0.2, dt)[:, None]
    x = np.array([0.3, 1.2, 0.3]) + t * np.array([4.0, -3.0, 0.5])  # a chord, above and below
    xd = np.tile([4.0, -3.0, 0.5], (len(t), 1))
    xs, vs, acc = project(spec, x, xd, np.zeros_like(x), dt)
    np.testing.assert_allclose(depth_normal(spec, xs)[0], 0.0, atol=1e-13)
    n = depth_normal(spec, xs)[1]
    np.testing.assert_allclose(np.sum(vs * n, axis=1), 0.0, atol=1e-12)  # tangent
    # the velocity is the derivative of the projected positions
    fd = (xs[2:] - xs[:-2]) / (2 * dt)
    np.testing.assert_allclose(vs[1:-1], fd, rtol=0, atol=1e-6)
    np.testing.assert_allclose(acc[1:-1], (vs[2:] - vs[:-2]) / (2 * dt), atol=1e-9)


@pytest.mark.parametrize(
    ("surface", "values"),
    [
        (SPHERE, {}),
        (CYLINDER, {}),
        (SPHERE, {"task.force_method": "virtual-trajectory", "surface.friction": 0.3}),
        # Hunt-Crossley is the same law on every shape (tested on the plane); each
        # new (shape, law) pair is one more kernel compile in CI
        (CYLINDER, {"simulation.integrator": "rk4", "surface.friction": 0.3}),
        (SPHERE, {"surface.true_offset": 0.004, "controller.feedforward": "measured"}),
    ],
    ids=["sphere", "cylinder", "sphere-vt-friction", "cylinder-rk4-friction", "sphere-offset"],
)
def test_kernel_matches_the_reference_on_curved_surfaces(surface, values):
    sc = with_values(curved(surface), values)
    res, ref = assert_matches_reference(sc, [238.84, 49.62, 10.66])
    assert np.abs(res.normal_force).max() > 1.0  # it does press on the surface
    # the recorded normal force is the contact force's part along the local normal
    n = depth_normal(sc.plate, res.x)[1]
    k = min(len(ref["f_contact"]), res.steps)
    np.testing.assert_allclose(
        res.normal_force[:k], np.sum(ref["f_contact"][:k] * n[:k], axis=1), atol=1e-6
    )


def press(surface: dict, offset: float) -> imptune.Scenario:
    """Hold one point of ``surface`` at 50 N for 1 s, no integral gain, gravity compensated."""
    d = scenario_to_dict(imptune.paper_scenario())
    d.pop("plate")
    d["surface"] = dict(surface, true_offset=offset)
    p = on(surface, 0.9, 1.1) if surface.get("shape") != "plane" else [0.9, 1.1, 0.25]
    d["task"] = dict(
        d["task"],
        waypoints=[p, p],
        segments=[{"duration": 1.0, "contact": True, "force": 50.0}],
    )
    d["controller"] = dict(d["controller"], gains=[400.0, 60.0, 0.0], feedforward="gravity")
    return scenario_from_dict(d)


@pytest.mark.parametrize(
    "surface",
    [{"shape": "plane", "point": [0, 0, 0.25], "normal": [0, 0, 1]}, SPHERE, CYLINDER],
    ids=["plane", "sphere", "cylinder"],
)
@pytest.mark.parametrize("offset", [0.0, 0.003])
def test_static_press_balances_controller_and_surface(surface, offset):
    r = imptune.simulate(press(surface, offset))
    assert not r.diverged
    K, k, F = 400.0, 1.0e5, 50.0
    expected = k * (F + K * offset) / (K + k)
    settled = r.normal_force[r.t > 0.9]
    # a slow mode still decays at 2e-4; the offset's own effect is 1 %
    np.testing.assert_allclose(settled, expected, rtol=4e-4)
    # pressed along the local normal: no tangential force without friction
    n = depth_normal(r.scenario.plate, r.x_desired[-1:])[1][0]
    f = r.contact_force[-1]
    np.testing.assert_allclose(f - (f @ n) * n, 0.0, atol=1e-3)  # 2e-5 of the force


def test_sliding_over_a_sphere_holds_the_force():
    """Along a 1.2 m arc the force stays near its static value away from the ends."""
    sc = curved(SPHERE, duration=3.0)
    r = imptune.simulate(sc, [2000.0, 300.0, 0.0])
    assert not r.diverged
    mid = (r.t > 0.5) & (r.t < 2.5)
    np.testing.assert_allclose(depth_normal(sc.plate, r.x_desired[mid])[0], 0.0, atol=1e-12)
    expected = 1e5 * 50.0 / (2000.0 + 1e5)
    assert abs(np.mean(r.normal_force[mid]) - expected) < 0.03 * expected
    assert np.abs(r.normal_force[mid] - expected).max() < 0.15 * expected


@pytest.mark.parametrize(
    ("surface", "match"),
    [
        ({"shape": "sphere", "center": [0, 0, 0]}, field("surface.radius", "needed", "'sphere'")),
        ({"shape": "cylinder", "radius": 1.0}, field("surface.center", "needed", "'cylinder'")),
        (
            {"shape": "plane", "radius": 1.0},
            field("surface.radius", "only", "'sphere'", "'cylinder'"),
        ),
        ({"shape": "torus"}, field("surface.shape", "'torus'")),
        (dict(SPHERE, true_offset=-3.0), field("surface.true_offset", "> 0")),
    ],
)
def test_bad_surfaces_are_named(surface, match):
    d = scenario_to_dict(imptune.paper_scenario())
    d.pop("plate")
    d["surface"] = surface
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(d)


def test_surface_and_plate_are_one_table():
    d = scenario_to_dict(imptune.paper_scenario())
    d["surface"] = dict(d["plate"])
    with pytest.raises(ScenarioError, match=field("surface", "[surface]", "[plate]")):
        scenario_from_dict(d)
    sc = with_values(imptune.paper_scenario(), {"surface.stiffness": 2e4})
    assert sc.plate.stiffness == 2e4


def test_waypoints_inside_a_sphere_are_rejected():
    d = scenario_to_dict(curved(SPHERE))
    d["task"]["waypoints"][1][2] -= 0.05
    with pytest.raises(ScenarioError, match=field("task.waypoints[1]", "inside", "sphere")):
        imptune.simulate(scenario_from_dict(d))


def test_the_force_figure_names_the_surface():
    import matplotlib

    matplotlib.use("Agg")
    from imptune.report.plotting import plot_force

    fig = plot_force(imptune.simulate(curved(SPHERE), [238.84, 49.62, 10.66]))
    assert fig.axes[0].get_title() == "Reaction force of the sphere"
    assert fig.axes[0].get_legend().get_texts()[0].get_text().startswith("sphere reaction")


def test_a_ramp_path_on_a_sphere_plans_no_impulse_at_its_corners():
    """Assumption A7b on a curved surface: the projected path is differenced leg by leg.

    A ramp profile steps its velocity at each waypoint; differencing the projected
    velocity across the corner turned that step into a 236 m/s^2 spike (0.06 m/s^2
    elsewhere). Within each leg the largest acceleration stays at the curvature's.
    """
    from imptune.scenario.loader import as_scenario, with_values
    from imptune.sim.plan import prepare

    sc = with_values(as_scenario("examples/polishing-dome.toml"), {"task.profile": "ramp"})
    a = np.linalg.norm(prepare(sc).path.xdd, axis=1)
    assert a.max() < 10 * np.median(a[a > 0]) and a.max() < 1.0
