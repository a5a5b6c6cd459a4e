"""Contact-transient metrics on hand-made force traces and on the 1-DOF wall push.

The traces are built so that every figure is known by construction; the
wall push compares the impact peak and steady force with the closed-form
damped oscillator ``m y'' + (B + c) y' + (K + k) y = F`` (see test_one_dof).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import imptune
from imptune.scenario import ScenarioError, scenario_from_dict, scenario_to_dict, with_values
from imptune.sim.metrics import is_metric
from imptune.sim.transients import segment_transients, transient_metrics

from .messages import field
from .test_one_dof import FORCE, M_EFF, wall_push

DT = 1e-3
F = 50.0


def test_step_response_peak_overshoot_and_settling():
    t = np.arange(0.0, 1.0, DT)
    f = np.zeros_like(t)
    f[100:] = F
    f[120:140] = 1.2 * F  # the peak: 20 % over
    f[140:200] = 1.07 * F  # outside the 5 % band until t = 0.2 s
    m = segment_transients(t, f, F, DT, 1.0)
    assert m["impact_force_peak_n"] == pytest.approx(60.0)
    assert m["impact_overshoot_pct"] == pytest.approx(20.0)
    assert m["settling_time_s"] == pytest.approx(0.2 - 0.1)  # from the first touch
    assert m["contact_losses"] == 0
    assert m["chatter_events"] == 0
    assert m["steady_state_force_error_n"] == pytest.approx(0.0)


def test_releases_are_bounces_or_losses_by_their_length():
    t = np.arange(0.0, 1.0, DT)
    f = np.full_like(t, F)
    f[:10] = 0.0  # before the first touch: neither
    f[300:320] = 0.0  # 20 ms: a bounce
    f[500:600] = 0.0  # 100 ms: a loss
    f[990:] = 0.0  # lifted at the end: a loss
    m = segment_transients(t, f, F, DT, 1.0)
    assert (m["chatter_events"], m["contact_losses"]) == (1, 2)


def test_never_settling_and_steady_error():
    t = np.arange(0.0, 1.0, DT)
    f = F * (1.0 + 0.1 * np.sign(np.sin(40 * t)))
    f[0] = 0.0
    m = segment_transients(t, f, F, DT, 1.0)
    assert math.isnan(m["settling_time_s"])
    assert m["impact_force_peak_n"] == pytest.approx(55.0)
    assert m["steady_state_force_error_n"] == pytest.approx(5.0)
    g = np.full_like(t, 0.9 * F)
    assert segment_transients(t, g, F, DT, 1.0)["steady_state_force_error_n"] == pytest.approx(5)


def test_run_figures_are_the_worst_segment_and_per_segment():
    t = np.arange(0.0, 2.0, DT)
    seg = (t >= 1.0).astype(np.int64)
    f = np.full_like(t, F)
    f[1100:1150] = 1.3 * F
    f[300:310] = 0.0
    m = transient_metrics(t, f, seg, [F, F], [True, True], [1.0, 1.0], DT)
    assert m["impact_overshoot_pct_seg1"] == pytest.approx(0.0)
    assert m["impact_overshoot_pct_seg2"] == pytest.approx(30.0)
    assert m["impact_overshoot_pct"] == pytest.approx(30.0)
    assert m["chatter_events"] == 1 and m["chatter_events_seg2"] == 0
    # a free segment has no transient figures
    m = transient_metrics(t, f, seg, [F, 0.0], [True, False], [1.0, 1.0], DT)
    assert "settling_time_s_seg2" not in m


def test_wall_push_impact_peak_and_steady_force_match_the_oscillator():
    K, B, k, c = 300.0, 20.0, 1.0e4, 40.0
    r = imptune.simulate(with_values(wall_push(), {"task.segments[0].duration": 1.0}))
    wn = np.sqrt((K + k) / M_EFF)
    zeta = (B + c) / (2 * np.sqrt((K + k) * M_EFF))
    wd, sigma = wn * np.sqrt(1 - zeta**2), zeta * wn
    y_ss = FORCE / (K + k)
    tt = np.linspace(0, 1.0, 200001)
    y = y_ss * (1 - np.exp(-sigma * tt) * (np.cos(wd * tt) + sigma / wd * np.sin(wd * tt)))
    yd = y_ss * np.exp(-sigma * tt) * wn**2 / wd * np.sin(wd * tt)
    f = np.maximum(k * y + c * yd, 0.0)
    target = FORCE  # the segment's desired force; the plate takes k / (K + k) of it
    m = r.metrics
    assert m["impact_force_peak_n"] == pytest.approx(f.max(), rel=3e-3)
    assert m["impact_overshoot_pct"] == pytest.approx(100 * (f.max() - target) / target, abs=0.5)
    f_ss = k * FORCE / (K + k)
    assert m["steady_state_force_error_n"] == pytest.approx(target - f_ss, rel=1e-3)
    # settled: the oscillator's envelope within 5 % of the target for good
    outside = np.abs(f - target) > 0.05 * target
    expected = tt[np.flatnonzero(outside)[-1] + 1]
    assert m["settling_time_s"] == pytest.approx(expected, abs=3e-3)


def test_per_segment_names_are_metrics_for_limits():
    assert is_metric("settling_time_s_seg1")
    assert not is_metric("settling_time_s_seg0")
    assert not is_metric("rms_force_error_n_seg1")  # per segment: the transients only
    d = scenario_to_dict(imptune.paper_scenario())
    d["objective"]["constraints"] = [{"metric": "impact_overshoot_pct_seg2", "max": 10.0}]
    assert scenario_from_dict(d).objective.constraints[0].max == 10.0
    d["objective"]["constraints"] = [{"metric": "overshoot", "max": 10.0}]
    with pytest.raises(
        ScenarioError, match=field("objective.constraints[0].metric", "unknown", "'overshoot'")
    ):
        scenario_from_dict(d)
