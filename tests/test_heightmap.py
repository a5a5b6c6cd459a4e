"""A surface given as a height map: its geometry, its contact, and a press along a path on it.

Oracles: a height map of a plane is that plane (Catmull-Rom is exact on
straight lines), so a run on it equals the run on the plane; the closest
point satisfies its own definition (``p - s`` along the normal); the
spline's derivatives agree with finite differences of its heights and
passes through its nodes; the compiled contact equals the NumPy one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import imptune
from imptune.scenario import (
    ScenarioError,
    load_scenario,
    scenario_from_dict,
    scenario_to_dict,
    with_values,
)
from imptune.scenario import surfaces as S
from imptune.scenario.schema import PlateSpec
from imptune.sim import laws
from imptune.sim.plan import gains_to_axes, prepare
from imptune.sim.reference import reference_rollout

from .messages import field

TILTED = Path(__file__).parents[1] / "examples" / "polishing-tilted-plate.toml"


def bumpy(seed=1, rows=7, cols=9):
    rng = np.random.default_rng(seed)
    heights = 0.02 * rng.standard_normal((rows, cols))
    return PlateSpec(
        shape="heightmap", heights=heights.tolist(), spacing=[0.05, 0.04], point=[0.1, -0.1, 0.3]
    )


def points_near(spec, count=200, seed=2):
    rng = np.random.default_rng(seed)
    x = rng.uniform(spec.point[0], spec.point[0] + 8 * spec.spacing[0], count)
    y = rng.uniform(spec.point[1], spec.point[1] + 6 * spec.spacing[1], count)
    h = S.heightmap_height(S.padded_heights(spec), S.heightmap_grid(spec), x, y)[0]
    return np.column_stack([x, y, h - rng.uniform(-0.002, 0.004, count)])


def test_the_spline_passes_through_its_nodes_and_its_derivatives_are_its_slopes():
    spec = bumpy()
    pad, grid = S.padded_heights(spec), S.heightmap_grid(spec)
    H = np.asarray(spec.heights)
    jj, ii = np.meshgrid(np.arange(H.shape[0]), np.arange(H.shape[1]), indexing="ij")
    x, y = 0.1 + 0.05 * ii.ravel(), -0.1 + 0.04 * jj.ravel()
    np.testing.assert_allclose(S.heightmap_height(pad, grid, x, y)[0], 0.3 + H.ravel(), atol=1e-15)
    p = points_near(spec)
    h = np.column_stack(S.heightmap_height(pad, grid, p[:, 0], p[:, 1]))
    e = 1e-6
    for col, (ddx, ddy), of in ((1, (e, 0), 0), (2, (0, e), 0), (3, (e, 0), 1), (5, (0, e), 2)):
        up = S.heightmap_height(pad, grid, p[:, 0] + ddx, p[:, 1] + ddy)[of]
        down = S.heightmap_height(pad, grid, p[:, 0] - ddx, p[:, 1] - ddy)[of]
        np.testing.assert_allclose((up - down) / (2 * e), h[:, col], rtol=0, atol=1e-6)


def test_the_closest_point_is_along_the_normal_and_the_kernel_agrees():
    spec = bumpy()
    pad, grid = S.padded_heights(spec), S.heightmap_grid(spec)
    p = points_near(spec)
    depth, n, s = S.heightmap_closest(pad, grid, p)
    inside = depth > 0
    assert 50 < inside.sum() < len(p)
    # the definition of the closest point: p - s is along the normal, |p - s| the depth
    np.testing.assert_allclose(np.cross(p - s, n)[inside], 0.0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(p - s, axis=1)[inside], depth[inside], rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-15)
    # inside is decided exactly: below the map
    vertical = S.heightmap_height(pad, grid, p[:, 0], p[:, 1])[0] - p[:, 2]
    np.testing.assert_array_equal(inside, vertical > 0)
    for k in range(len(p)):
        dk, *nk = laws.heightmap_contact(pad, tuple(grid), *p[k])
        assert dk == pytest.approx(depth[k], abs=1e-15)
        np.testing.assert_allclose(nk, n[k], atol=1e-14)


def tilted_plate():
    """The tilted-plate example with its waypoints on the plate to rounding (the file
    gives them to a micrometre, and a height map lays a contact path onto itself)."""
    sc = load_scenario(TILTED)
    n, p0 = np.asarray(sc.plate.normal), np.asarray(sc.plate.point)
    w = np.asarray(sc.task.waypoints)
    w[:-1, 2] = p0[2] - (n[0] * (w[:-1, 0] - p0[0]) + n[1] * (w[:-1, 1] - p0[1])) / n[2]
    return with_values(sc, {"task.waypoints": w.tolist()})


def plane_as_heightmap(sc):
    """The scenario's plane written as a height map over the task's area."""
    d = scenario_to_dict(sc)
    plate = d.pop("plate")
    n, p0 = np.asarray(sc.plate.normal), np.asarray(sc.plate.point)
    x0, y0, dx, dy = 0.2, 0.4, 0.1, 0.1
    xs, ys = x0 + dx * np.arange(13), y0 + dy * np.arange(10)
    z = p0[2] - (n[0] * (xs[None, :] - p0[0]) + n[1] * (ys[:, None] - p0[1])) / n[2]
    d["surface"] = {
        **{k: v for k, v in plate.items() if k not in ("point", "normal")},
        "shape": "heightmap",
        "point": [x0, y0, 0.0],
        "spacing": [dx, dy],
        "heights": z.tolist(),
    }
    return scenario_from_dict(d)


def test_a_height_map_of_a_plane_is_the_plane():
    sc = tilted_plate()
    plane = imptune.simulate(sc)
    mapped = imptune.simulate(plane_as_heightmap(sc))
    assert not plane.diverged and not mapped.diverged
    np.testing.assert_allclose(mapped.x, plane.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(mapped.normal_force, plane.normal_force, rtol=0, atol=1e-6)
    assert mapped.objective == pytest.approx(plane.objective, rel=1e-9)


def test_kernel_matches_the_reference_on_a_bumpy_map():
    d = scenario_to_dict(plane_as_heightmap(tilted_plate()))
    bumps = 0.003 * np.random.default_rng(0).standard_normal((10, 13))
    bumps[np.ix_([2, 8], [2, 10])] = 0.0  # the waypoints' nodes: they stay on the map
    d["plate"]["heights"] = (np.asarray(d["plate"]["heights"]) + bumps).tolist()
    d["task"]["segments"] = [dict(s, duration=0.06) for s in d["task"]["segments"]]
    bump = scenario_from_dict(d)
    res = imptune.simulate(bump)
    steps = 120
    ref = reference_rollout(prepare(bump), gains_to_axes(bump.controller.gains)[0], steps)
    np.testing.assert_allclose(res.q[:steps], ref["q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.contact_force[:steps], ref["f_contact"], rtol=0, atol=1e-6)
    assert res.metrics["time_in_contact_s"] > 0.1


def test_heights_read_from_npy_and_csv_files(tmp_path):
    heights = np.arange(12.0).reshape(3, 4) * 1e-3
    np.save(tmp_path / "map.npy", heights)
    np.savetxt(tmp_path / "map.csv", heights, delimiter=",")
    for name in ("map.npy", "map.csv"):
        spec = PlateSpec(shape="heightmap", heights_file=str(tmp_path / name), spacing=[0.1, 0.1])
        np.testing.assert_allclose(spec.heights, heights, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    "fields, match",
    [
        (
            {"heights": [[0.0, 0.0]], "spacing": [0.1, 0.1]},
            field("surface.heights", "rectangular", "[2]"),
        ),
        (
            {"heights": [[0.0, 0.0], [0.0]], "spacing": [0.1, 0.1]},
            field("surface.heights", "rectangular", "[2, 1]"),
        ),
        (
            {"heights": [[0.0, 0.0], [0.0, 0.0]]},
            field("surface.spacing", "needed", "'heightmap'"),
        ),
        (
            {"heights": [[0.0, 0.0], [0.0, 0.0]], "spacing": [0.1, 0.0]},
            field("surface.spacing[1]", "> 0"),
        ),
        ({"spacing": [0.1, 0.1]}, field("surface.heights", "needed", "'heightmap'")),
        (
            {"heights": [[0.0, 0.0], [0.0, 0.0]], "spacing": [0.1, 0.1], "normal": [1, 0, 0]},
            field("surface.normal", "+z"),
        ),
        (
            {"heights_file": "/no/such/map.npy", "spacing": [0.1, 0.1]},
            field("surface.heights_file", "/no/such/map.npy", "no such file"),
        ),
    ],
)
def test_bad_height_maps_are_named(fields, match):
    sc = load_scenario(TILTED)
    d = scenario_to_dict(sc)
    d.pop("plate")
    d["surface"] = {"shape": "heightmap", **fields}
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(d)


def test_a_contact_path_off_the_grid_is_refused():
    sc = load_scenario(TILTED)
    d = scenario_to_dict(plane_as_heightmap(sc))
    d["plate"]["heights"] = [row[:5] for row in d["plate"]["heights"]]  # x only to 0.6 m
    with pytest.raises(ScenarioError, match=field("task.waypoints", "grid", "[0.2, 0.6]")):
        prepare(scenario_from_dict(d))


def test_the_mujoco_export_refuses_a_height_map_by_name():
    pytest.importorskip("mujoco")
    from imptune.bridges.mujoco_export import export_scenario
    from imptune.infra.errors import InputError

    sc = with_values(plane_as_heightmap(tilted_plate()), {"plate.friction": 0.0})
    with pytest.raises(InputError, match=field("surface.shape", "height map")):
        export_scenario(sc)
