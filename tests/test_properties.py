"""Property-based tests (Hypothesis): the scenario loader and the optimizers' contracts.

Kept fast: modest ``max_examples`` and no per-example deadline (the first
example of a test may import or compile).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import imptune
from imptune.optim import available_optimizers, make_optimizer, minimize
from imptune.scenario import (
    ScenarioError,
    load_scenario,
    save_scenario,
    scenario_from_dict,
    scenario_to_dict,
)

from .messages import mentions

FAST = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
BASE = scenario_to_dict(imptune.paper_scenario())


def pos(lo=1e-6, hi=1e6):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def nonneg(hi=1e6):
    return st.floats(0.0, hi, allow_nan=False, allow_infinity=False)


@st.composite
def valid_scenarios(draw):
    """A scenario dict valid by construction, varying most fields of every section."""
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    dt = draw(st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3, 0.01]))
    n_seg = draw(st.integers(1, 4))
    segments = []
    for _ in range(n_seg):
        contact = draw(st.booleans())
        seg = {"duration": draw(st.floats(dt, 5.0)), "contact": contact}
        if contact:
            seg["force"] = draw(nonneg(200.0))
        if draw(st.booleans()):
            seg["count_force"] = draw(st.booleans())
        segments.append(seg)
    waypoints = [
        draw(st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3)) for _ in range(n_seg + 1)
    ]
    d["task"] = {
        "waypoints": waypoints,
        "segments": segments,
        "profile": draw(st.sampled_from(["ramp", "cubic", "quintic"])),
        "unreachable": draw(st.sampled_from(["error", "project"])),
        "projection_margin": draw(pos(1e-4, 0.1)),
        "elbow": draw(st.sampled_from(["up", "down"])),
        "final_hold": draw(nonneg(2.0)),
        "force_method": draw(st.sampled_from(["feedforward", "virtual-trajectory"])),
    }
    duration = sum(s["duration"] for s in segments) + d["task"]["final_hold"]
    model = draw(st.sampled_from(["kelvin-voigt", "hunt-crossley"]))
    d["plate"] = {
        "point": draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3)),
        "normal": draw(
            st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).filter(
                lambda v: sum(c * c for c in v) > 1e-6
            )
        ),
        "model": model,
        "stiffness": draw(pos(1.0, 1e8)),
        "exponent": draw(pos(0.5, 3.0)),
        "friction": draw(nonneg(1.0)),
        "friction_velocity": draw(pos(1e-4, 1.0)),
    }
    if draw(st.booleans()):
        d["plate"]["damping"] = draw(nonneg(1e4))
    n_gains = draw(st.sampled_from([3, 9]))
    d["controller"] = {
        "gains": draw(st.lists(nonneg(1e4), min_size=n_gains, max_size=n_gains)),
        "feedforward": draw(st.sampled_from(["desired", "measured", "gravity", "none"])),
        "force_feedforward": draw(st.booleans()),
    }
    if draw(st.booleans()):
        d["controller"]["torque_limits"] = draw(st.lists(pos(1e-3, 1e4), min_size=3, max_size=3))
    d["simulation"] = {
        "dt": dt,
        "integrator": draw(st.sampled_from(["semi-implicit-euler", "rk4"])),
        "max_joint_speed": draw(pos(1e-3, 1e4)),
        "divergence_penalty": draw(pos(1.0, 1e12)),
    }
    reduction = draw(st.sampled_from(["integral", "sum"]))
    t_start = draw(st.floats(0.0, duration, exclude_max=True))
    d["objective"] = {
        "position_unit": draw(st.sampled_from(["m", "mm"])),
        "reduction": reduction,
        "position_weight": draw(nonneg()),
        "force_weight": draw(nonneg()),
        "t_start": t_start,
    }
    if draw(st.booleans()):
        d["objective"]["t_end"] = draw(st.floats(t_start, 1e3, exclude_min=True))
    if reduction == "sum" and draw(st.booleans()):
        d["objective"]["sample_period"] = draw(st.floats(1e-6, duration))
    lo = draw(st.lists(nonneg(100.0), min_size=3, max_size=3))
    d["tuning"] = {
        "optimizer": draw(st.sampled_from(available_optimizers())),
        "p_min": lo,
        "p_max": [a + draw(pos(1e-3, 1e3)) for a in lo],
        "iterations": draw(st.integers(1, 10**6)),
        "seed": draw(st.integers(0, 2**32)),
        "options": {},
    }
    d["name"] = draw(st.text(max_size=20))
    return d


@FAST
@given(valid_scenarios())
def test_any_valid_scenario_round_trips_through_a_file(tmp_path_factory, data):
    sc = scenario_from_dict(data)
    path = tmp_path_factory.mktemp("rt") / "scenario.toml"
    save_scenario(sc, path)
    back = load_scenario(path)
    assert back == sc
    assert back.model_dump() == sc.model_dump()
    save_scenario(back, path)  # and the file it writes is the same file
    assert load_scenario(path) == sc


def text_not_in(allowed):
    return st.text(min_size=0, max_size=12).filter(lambda s: s not in allowed)


NOT_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
NEGATIVE = st.floats(-1e6, -1e-9)
NON_POSITIVE = st.floats(-1e6, 0.0)

#: (dotted field, strategy of a value the schema must refuse)
INVALID = [
    ("plate.stiffness", NON_POSITIVE | NOT_FINITE),
    ("plate.damping", NEGATIVE | NOT_FINITE),
    ("plate.exponent", NON_POSITIVE),
    ("plate.friction", NEGATIVE),
    ("plate.friction_velocity", NON_POSITIVE),
    ("plate.model", text_not_in({"kelvin-voigt", "hunt-crossley"})),
    ("plate.point", st.lists(st.floats(-1, 1), min_size=0, max_size=2)),
    ("task.profile", text_not_in({"ramp", "cubic", "quintic"})),
    ("task.elbow", text_not_in({"up", "down"})),
    ("task.final_hold", NEGATIVE),
    ("task.force_method", text_not_in({"feedforward", "virtual-trajectory"})),
    ("task.segments[1].duration", NON_POSITIVE | NOT_FINITE),
    ("task.segments[2].force", NEGATIVE),
    ("robot.links[1].mass", NEGATIVE),
    ("robot.links[0].radius", NEGATIVE),
    ("robot.gravity", st.lists(st.floats(-10, 10), min_size=4, max_size=6)),
    ("controller.gains[1]", NEGATIVE),
    (
        "controller.torque_limits",
        st.lists(pos(1.0, 100.0), min_size=4, max_size=6)
        | st.lists(pos(1.0, 100.0), min_size=1, max_size=2),
    ),  # the paper arm has 3 joints
    ("controller.feedforward", text_not_in({"desired", "measured", "gravity", "none"})),
    ("simulation.dt", NON_POSITIVE | st.floats(0.0500001, 10.0)),
    ("simulation.integrator", text_not_in({"semi-implicit-euler", "rk4"})),
    ("simulation.max_joint_speed", NON_POSITIVE),
    ("simulation.divergence_penalty", NON_POSITIVE | NOT_FINITE),
    ("objective.position_unit", text_not_in({"m", "mm"})),
    ("objective.reduction", text_not_in({"integral", "sum"})),
    ("objective.position_weight", NEGATIVE | NOT_FINITE),
    ("objective.force_weight", NEGATIVE),
    ("objective.t_start", NEGATIVE),
    ("tuning.iterations", st.integers(-1000, 0)),
    ("tuning.seed", st.integers(-1000, -1)),
]


def set_path(data, dotted, value):
    node = data
    parts = dotted.replace("]", "").replace("[", ".").split(".")
    for key in parts[:-1]:
        node = node[int(key)] if key.isdigit() else node[key]
    last = parts[-1]
    node[int(last) if last.isdigit() else last] = value


@st.composite
def invalid_fields(draw):
    field, values = draw(st.sampled_from(INVALID))
    return field, draw(values)


@FAST
@given(invalid_fields())
def test_any_invalid_field_is_refused_with_its_name(tmp_path_factory, case):
    field, value = case
    data = scenario_to_dict(imptune.paper_scenario())
    set_path(data, field, value)
    path = tmp_path_factory.mktemp("bad") / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert field in message, message
    assert "Traceback" not in message


def box():
    """Random boxes: 1 to 4 dimensions, widths from 1e-3 to 1e4, anywhere on the line."""
    return (
        st.integers(1, 4)
        .flatmap(
            lambda d: st.lists(
                st.tuples(st.floats(-1e3, 1e3), st.floats(1e-3, 1e4)), min_size=d, max_size=d
            )
        )
        .map(lambda pairs: [(lo, lo + w) for lo, w in pairs])
    )


def tilted_bowl(X):
    """A smooth objective whose minimum usually lies outside the box (pushes to the walls)."""
    return np.sum((X - 2e3) ** 2, axis=1) + np.sum(X, axis=1)


OPTIMIZERS = available_optimizers()
SMALL = settings(max_examples=12, deadline=None)


@pytest.mark.parametrize("name", OPTIMIZERS)
@SMALL
@given(data=st.data(), seed=st.integers(0, 2**32 - 1))
def test_optimizers_stay_in_bounds_and_repeat_with_the_seed(name, data, seed):
    bounds = data.draw(box())
    lo, hi = np.array(bounds).T
    run = [
        minimize(tilted_bowl, bounds, name, seed=seed, max_evals=60, vectorized=True)
        for _ in range(2)
    ]
    a, b = run
    X = a.history.X
    assert X.shape[1] == len(bounds) and 0 < a.nfev <= 60
    assert np.all(X >= lo) and np.all(X <= hi)
    assert np.all(a.x >= lo) and np.all(a.x <= hi)
    assert a.fun == a.history.f.min() == tilted_bowl(a.x[None])[0]
    assert a.nfev == len(a.history.f)
    np.testing.assert_array_equal(a.history.X, b.history.X)
    np.testing.assert_array_equal(a.history.f, b.history.f)


@pytest.mark.parametrize("name", OPTIMIZERS)
@SMALL
@given(seed=st.integers(0, 2**32 - 1), data=st.data())
def test_ask_tell_contract(name, seed, data):
    """Any finite values told back: ask stays in the box, the best is the least told."""
    bounds = data.draw(box())
    lo, hi = np.array(bounds).T
    opt = make_optimizer(name, bounds, seed=seed)
    try:
        best, nfev, told = math.inf, 0, []
        for it in range(3):
            if opt.done:  # stopped by itself (e.g. all values equal): ask must refuse
                with pytest.raises(RuntimeError, match=mentions(type(opt).__name__, "stopped")):
                    opt.ask()
                break
            X = opt.ask()
            assert X.ndim == 2 and X.shape[1] == len(bounds) and X.shape[0] >= 1
            assert np.all(X >= lo) and np.all(X <= hi)
            assert opt.ask() is X  # asking again before telling gives the same batch
            f = np.array(
                data.draw(st.lists(st.floats(-1e6, 1e6), min_size=X.shape[0], max_size=X.shape[0]))
            )
            if X.shape[0] > 1:
                assume(not np.array_equal(X[::-1], X))
                with pytest.raises(ValueError):
                    opt.tell(X[::-1].copy(), f)  # not the batch that was asked
            opt.tell(X, f)
            nfev += X.shape[0]
            best = min(best, float(f.min()))
            told += [(x.copy(), fx) for x, fx in zip(X, f)]
            assert opt.nit == it + 1 and opt.nfev == nfev
            assert opt.best_f == best
            assert any(np.array_equal(opt.best_x, x) and fx == best for x, fx in told)
    finally:
        opt.close()


@pytest.mark.parametrize("seed", range(10))
def test_cmaes_searches_a_one_dimensional_box(seed):
    """cma itself fails in 1-D for some seeds; the wrapper's dummy coordinate does not."""
    res = minimize(lambda x: float((x[0] - 0.3) ** 2), [(0.0, 1.0)], "cmaes", seed=seed,
                   max_evals=200)  # fmt: skip
    assert res.history.X.shape[1] == 1
    assert abs(res.x[0] - 0.3) < 1e-3
