"""Eq. 17 recomputed from the recorded series, with weights taken from the scenario.

The oracle here never reads the plan's ``w_pos`` / ``w_force`` arrays: it
rebuilds the window, the counted segments, the unit and the reduction from
the scenario's own fields and sums over ``result.x``, ``x_desired``,
``normal_force`` and ``force_desired``. Unequal weights make a swapped or
dropped weight visible; segment ends, ``t_start`` and ``t_end`` fall between
samples so that which step they belong to is never a matter of rounding.
"""

from __future__ import annotations

import numpy as np
import pytest

import imptune
from imptune.scenario import with_values

from .oracles import eq17, segment_of_each_step

GAINS = [180.0, 40.0, 8.0]


@pytest.fixture(scope="module")
def short():
    """Three pressing legs (the second not counted in the force term) and a lift-off leg."""
    paper = imptune.paper_scenario()
    return with_values(
        paper,
        {
            "task.waypoints": [
                [0.3, 1.3, 0.25],
                [1.3, 0.3, 0.25],
                [0.3, 0.3, 0.25],
                [1.3, 1.3, 0.25],
                [1.3, 1.3, 0.6],
            ],
            "task.segments": [
                {"duration": 0.2005, "contact": True, "force": 50.0},
                {"duration": 0.15, "contact": True, "force": 40.0, "count_force": False},
                {"duration": 0.15, "contact": True, "force": 60.0},
                {"duration": 0.1, "count_force": True},  # lifting off: any force is an error
            ],
            "task.final_hold": 0.0505,
            "task.unreachable": "error",
            "objective.position_weight": 2.5,
            "objective.force_weight": 0.3,
        },
    )


def expected_force_desired(sc, t):
    segs = sc.task.segments
    seg = segment_of_each_step(sc, t)
    return np.array([segs[j].force if j < len(segs) and segs[j].contact else 0.0 for j in seg])


VARIANTS = {
    "integral-m": {},
    "integral-mm": {"objective.position_unit": "mm", "objective.force_weight": 1.7},
    "sum-every-step": {"objective.reduction": "sum"},
    "sum-sampled": {"objective.reduction": "sum", "objective.sample_period": 0.004},
    "window": {"objective.t_start": 0.1005, "objective.t_end": 0.4505},
    "window-open-end": {"objective.t_start": 0.3505, "objective.position_weight": 0.0},
    "dt-fifth-ms": {"simulation.dt": 2e-4, "objective.reduction": "sum",
                   "objective.sample_period": 0.002, "objective.position_unit": "mm"},
    "no-force-term": {"objective.force_weight": 0.0, "objective.position_weight": 4.0},
}  # fmt: skip


@pytest.mark.parametrize("name", VARIANTS)
def test_objective_equals_eq17_from_the_recorded_series(short, name):
    sc = with_values(short, VARIANTS[name])
    r = imptune.simulate(sc, GAINS)
    assert not r.diverged and r.steps == round(sc.duration / sc.simulation.dt)
    np.testing.assert_array_equal(r.force_desired, expected_force_desired(sc, r.t))
    np.testing.assert_allclose(r.t, np.arange(r.steps) * sc.simulation.dt, rtol=0, atol=1e-12)
    pos, force = eq17(sc, r)
    assert r.metrics["objective_position"] == pytest.approx(pos, rel=1e-9, abs=1e-300)
    assert r.metrics["objective_force"] == pytest.approx(force, rel=1e-9, abs=1e-300)
    assert r.objective == pytest.approx(pos + force, rel=1e-9)
    # both terms matter (no variant is decided by one term alone, except the ones meant to)
    if sc.objective.position_weight > 0:
        assert pos > 0
    if sc.objective.force_weight > 0:
        assert force > 0


def test_weights_scale_their_own_term_only(short):
    """Doubling one weight doubles that term and leaves the other alone."""
    base = imptune.simulate(short, GAINS)
    heavier_pos = imptune.simulate(with_values(short, {"objective.position_weight": 5.0}), GAINS)
    heavier_f = imptune.simulate(with_values(short, {"objective.force_weight": 0.6}), GAINS)
    m0, mp, mf = base.metrics, heavier_pos.metrics, heavier_f.metrics
    assert mp["objective_position"] == pytest.approx(2 * m0["objective_position"], rel=1e-12)
    assert mp["objective_force"] == pytest.approx(m0["objective_force"], rel=1e-12)
    assert mf["objective_force"] == pytest.approx(2 * m0["objective_force"], rel=1e-12)
    assert mf["objective_position"] == pytest.approx(m0["objective_position"], rel=1e-12)


def test_the_uncounted_segment_really_is_left_out(short):
    """Counting segment 2 adds exactly its squared force errors, times weight and dt."""
    r = imptune.simulate(short, GAINS)
    counted = imptune.simulate(with_values(short, {"task.segments[1].count_force": True}), GAINS)
    seg = segment_of_each_step(short, r.t)
    extra = 0.3 * 1e-3 * np.sum((r.normal_force - r.force_desired)[seg == 1] ** 2)
    assert extra > 0
    assert counted.metrics["objective_force"] == pytest.approx(
        r.metrics["objective_force"] + extra, rel=1e-9
    )
